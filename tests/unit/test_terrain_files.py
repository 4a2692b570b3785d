"""Point clouds and elevation models in: each gridded map matches the known map it was made
from within a stated error, and what was done to it is reported."""

from __future__ import annotations

import dataclasses
from collections.abc import Callable
from pathlib import Path

import numpy as np
import pytest

from designrl.config.loading import load_config
from designrl.config.schema import CloudAlign, CloudStatistic, TerrainConfig
from designrl.errors import UsageError
from designrl.sim.terrain import HeightMap, generate_height_map, load_height_map
from tests.scans import _tilt, scan_of, write_geotiff, write_las, write_pcd, write_ply

pytestmark = pytest.mark.unit

# The stated error of a gridded scan (4 points per 5 cm cell, 4 mm sensor noise, 10 %
# dropouts, an occluded patch, a 4 deg tilt): mean |error| under 5 mm, and 99 % of the
# cells within 2 cm of the known height (block edges are where the rest are).
MEAN_ERROR = 0.005
WITHIN = 0.02
WITHIN_FRACTION = 0.99


@pytest.fixture(scope="module")
def known() -> tuple[TerrainConfig, HeightMap]:
    config = load_config(["terrain=high", "terrain.seed=2"]).terrain  # blocks on 2/3 of it
    return config, generate_height_map(config)


def _load(config: TerrainConfig, path: Path, **cloud: object) -> tuple[HeightMap, list[str]]:
    notes: list[str] = []
    settings = dataclasses.replace(config.cloud, **cloud)  # type: ignore[arg-type]
    terrain = dataclasses.replace(config, file=str(path), cloud=settings)
    return load_height_map(terrain, report=notes.append), notes


def _errors(found: HeightMap, known: HeightMap) -> np.ndarray:
    assert found.shape == known.shape and found.cell_size == known.cell_size
    assert found.origin == known.origin
    return np.asarray(np.abs(found.heights - known.heights))


WRITERS: dict[str, Callable[[np.ndarray, Path], Path]] = {
    "scan.ply": write_ply,
    "scan_ascii.ply": lambda p, f: write_ply(p, f, text=True),
    "scan.pcd": write_pcd,
    "scan.las": write_las,
    "scan.laz": write_las,
}


@pytest.mark.parametrize("name", list(WRITERS))
def test_a_tilted_noisy_scan_grids_to_its_height_map_in_every_format(
    known: tuple[TerrainConfig, HeightMap], tmp_path: Path, name: str
) -> None:
    config, height_map = known
    path = WRITERS[name](scan_of(height_map, seed=1), tmp_path / name)
    found, notes = _load(config, path)
    error = _errors(found, height_map)
    assert error.mean() < MEAN_ERROR, error.mean()
    assert np.mean(error <= WITHIN) >= WITHIN_FRACTION
    (note,) = notes
    assert "levelled by 4.0 deg" in note and "had no height (filled from the nearest)" in note
    assert "so the ground under the start is 0" in note


def test_without_levelling_the_tilt_is_left_in_the_map(
    known: tuple[TerrainConfig, HeightMap], tmp_path: Path
) -> None:
    config, height_map = known
    path = write_ply(scan_of(height_map, seed=1), tmp_path / "scan.ply")
    level, _ = _load(config, path)
    tilted, _ = _load(config, path, align=CloudAlign.none)
    # 4 deg about a diagonal axis is a ramp of 0.8 m over the course; levelled, only the
    # blocks stand up.
    assert np.ptp(tilted.heights) > 0.5
    assert np.ptp(level.heights) < height_map.max_height + WITHIN


def test_a_given_up_vector_levels_like_the_plane_fit(
    known: tuple[TerrainConfig, HeightMap], tmp_path: Path
) -> None:
    config, height_map = known
    path = write_ply(scan_of(height_map, seed=1), tmp_path / "scan.ply")
    up = (_tilt(4.0) @ np.array([0.0, 0.0, 1.0])).tolist()
    found, notes = _load(config, path, align=CloudAlign.up, up=up)
    assert _errors(found, height_map).mean() < MEAN_ERROR
    assert "levelled by 4.0 deg" in notes[0]


def test_a_cell_height_is_its_max_or_percentile(tmp_path: Path) -> None:
    """One cell of four points at 0, 1, 2 and 3 cm: max 3 cm, 50th percentile 1 cm."""
    xy = np.array([[x, y] for x in np.arange(0.0, 2.0, 0.05) for y in np.arange(0.0, 1.0, 0.05)])
    points = np.column_stack([xy + 0.01, np.zeros(len(xy))])
    spike = [[1.01 + 0.01 * k, 0.51, 0.01 * k] for k in range(4)]
    points = np.vstack([points, spike])
    path = write_ply(points, tmp_path / "cell.ply")
    config = dataclasses.replace(TerrainConfig(), x_start=-0.5)
    highest, _ = _load(config, path, align=CloudAlign.none, statistic=CloudStatistic.max)
    median, _ = _load(
        config, path, align=CloudAlign.none, statistic=CloudStatistic.percentile, percentile=50
    )
    assert highest.heights.max() == pytest.approx(0.03, abs=1e-6)
    assert median.heights.max() == pytest.approx(0.01, abs=1e-6)


def test_a_crop_keeps_its_window(known: tuple[TerrainConfig, HeightMap], tmp_path: Path) -> None:
    config, height_map = known
    path = write_ply(scan_of(height_map, seed=1), tmp_path / "scan.ply")
    found, _ = _load(config, path, crop=[0.0, 8.0, -5.0, 5.0])
    assert found.shape[0] == 160  # 8 m of 5 cm cells
    assert found.shape[1] == height_map.shape[1]


def test_a_geotiff_keeps_its_metric_pixel_size_and_fills_no_data(
    known: tuple[TerrainConfig, HeightMap], tmp_path: Path
) -> None:
    config, height_map = known
    grid = np.flipud(height_map.heights.T).astype(np.float64) + 312.5  # metres above sea
    grid[10:14, 100:104] = -9999.0
    path = write_geotiff(grid, tmp_path / "site.tif", pixel=0.05, nodata=-9999)
    found, notes = _load(dataclasses.replace(config, file_cell_size=0.5), path)
    assert found.cell_size == 0.05  # the file's, not terrain.file_cell_size
    error = _errors(found, height_map)
    assert np.mean(error < 1e-4) > 0.999  # float32 at 312 m: exact but for the filled patch
    assert "0.1 % of the cells had no height" in notes[0]
    assert "shifted by -312.500 m" in notes[0]


def test_a_geotiff_without_georeferencing_is_a_grid_at_the_configured_cell(
    tmp_path: Path,
) -> None:
    import tifffile

    path = tmp_path / "plain.tif"
    tifffile.imwrite(path, np.zeros((40, 200), dtype=np.float32))
    found, notes = _load(dataclasses.replace(TerrainConfig(), file_cell_size=0.1), path)
    assert found.cell_size == 0.1 and found.shape == (200, 40)
    assert "(from the file)" not in notes[0]


def test_too_many_holes_are_refused_not_filled(tmp_path: Path) -> None:
    grid = np.zeros((40, 200))
    grid[:, :120] = -9999.0
    path = write_geotiff(grid, tmp_path / "holes.tif", nodata=-9999)
    with pytest.raises(UsageError, match=r"60 % of the cells have no height"):
        _load(TerrainConfig(), path)
    _, notes = _load(dataclasses.replace(TerrainConfig(), file_max_holes=0.7), path)
    assert "60.0 % of the cells had no height" in notes[0]


def test_headers_claiming_more_than_the_file_holds_are_refused_before_reading(
    tmp_path: Path,
) -> None:
    """Found by fuzzing: a LAS header's count of variable-length records (4 billion) had
    laspy allocate until the machine ran out of memory; a PCD ``SIZE`` of 10^8 bytes had
    pypcd4 allocate 60 GB. Both are checked against the file's size first."""
    import struct

    points = np.random.default_rng(0).random((600, 3))
    las = bytearray(write_las(points, tmp_path / "a.las").read_bytes())
    struct.pack_into("<I", las, 100, 4_127_711_002)
    (tmp_path / "bomb.las").write_bytes(las)
    with pytest.raises(UsageError, match=r"claims 4,127,711,002 records .* more than the"):
        _load(TerrainConfig(), tmp_path / "bomb.las")
    pcd = (
        write_pcd(points, tmp_path / "a.pcd")
        .read_bytes()
        .replace(b"SIZE 4 4 4", b"SIZE 4 99999999 4")
    )
    (tmp_path / "bomb.pcd").write_bytes(pcd)
    with pytest.raises(UsageError, match=r"SIZE \[4, 99999999, 4\] / COUNT \[1, 1, 1\]"):
        _load(TerrainConfig(), tmp_path / "bomb.pcd")
    points_claim = (
        write_pcd(points, tmp_path / "b.pcd")
        .read_bytes()
        .replace(b"POINTS 600", b"POINTS 99999999")
    )
    (tmp_path / "claim.pcd").write_bytes(points_claim)
    with pytest.raises(UsageError, match=r"claims 99,999,999 points, more than the file holds"):
        _load(TerrainConfig(), tmp_path / "claim.pcd")


def test_a_laz_whose_decoder_aborts_is_refused_and_this_process_lives() -> None:
    """Found by fuzzing: these last bytes of a LAZ chunk table make lazrs ask for 51 GB and
    abort the process that runs it. It runs in a child, so here it is one refusal."""
    import tempfile

    from tests.fuzz_strategies import measured_file

    data = measured_file(".laz")
    assert len(data) == 3023  # the seed file the crash was found from
    hostile = data[:3016] + b"\xc0\x86\xe1E\xf9>$\xdf\x93%\xdd\x90\x03"
    with tempfile.TemporaryDirectory() as folder:
        path = Path(folder) / "abort.laz"
        path.write_bytes(hostile)
        with pytest.raises(UsageError, match=r"not a readable LAZ point cloud \(the decoder died"):
            _load(TerrainConfig(), path)


def test_more_claims_and_extremes_are_refused_in_one_line(tmp_path: Path) -> None:
    """From a review: a PLY header's vertex count, a map of nothing but no-data even when
    every hole is allowed, coordinates whose span overflows, a GeoTIFF pixel of 1 nm."""
    ply = b"ply\nformat ascii 1.0\nelement vertex 10000000\nproperty float x\n"
    ply += b"property float y\nproperty float z\nend_header\n0 0 0\n"
    (tmp_path / "claim.ply").write_bytes(ply)
    with pytest.raises(UsageError, match=r"claims 10,000,000 vertex rows, more than the"):
        _load(TerrainConfig(), tmp_path / "claim.ply")
    empty = write_geotiff(np.full((40, 200), -9999.0), tmp_path / "none.tif", nodata=-9999)
    with pytest.raises(UsageError, match=r"100 % of the cells have no height"):
        _load(dataclasses.replace(TerrainConfig(), file_max_holes=1.0), empty)
    points = np.random.default_rng(0).random((500, 3))
    points[0, 0], points[1, 0] = 1.7e308, -1.7e308
    with pytest.raises(UsageError, match=r"coordinates too large to grid"):
        _load(TerrainConfig(), write_ply(points, tmp_path / "far.ply"), align=CloudAlign.none)
    tiny = write_geotiff(np.zeros((40, 200)), tmp_path / "tiny.tif", pixel=1e-9)
    with pytest.raises(UsageError, match=r"square pixels of 0.001 to 10 m are read"):
        _load(TerrainConfig(), tiny)


def test_a_crop_works_on_a_scan_with_a_far_outlier(
    known: tuple[TerrainConfig, HeightMap], tmp_path: Path
) -> None:
    """A stray return 50 km away would make the whole scan too big to grid; cropped, the
    scan is what is gridded."""
    config, height_map = known
    points = scan_of(height_map, seed=1)
    points = np.vstack([points, [[50_000.0, 0.0, 1.3]]])
    path = write_ply(points, tmp_path / "stray.ply")
    with pytest.raises(UsageError, match=r"use larger cells or terrain.cloud.crop"):
        _load(config, path, align=CloudAlign.none)
    found, _ = _load(config, path, align=CloudAlign.none, crop=[-5.0, 20.0, -5.0, 5.0])
    assert found.shape[0] >= 300
