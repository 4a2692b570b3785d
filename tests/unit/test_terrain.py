from __future__ import annotations

from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest
from PIL import Image

from designrl.config.schema import ObservationConfig, TerrainConfig
from designrl.errors import UsageError
from designrl.sim.terrain import (
    HeightMap,
    generate_height_map,
    height_map_to_boxes,
    load_height_map,
    observation_grid,
    poisson_disc,
)

HIGH = TerrainConfig(name="high", max_block_height=[0.12, 0.15])


def test_generation_is_deterministic_in_the_seed() -> None:
    a = generate_height_map(replace(HIGH, seed=4))
    b = generate_height_map(replace(HIGH, seed=4))
    c = generate_height_map(replace(HIGH, seed=5))
    assert np.array_equal(a.heights, b.heights)
    assert a.key() == b.key() != c.key()


@pytest.mark.parametrize("seed", range(5))
def test_generated_heights_respect_the_bounds_and_the_start_clearance(seed: int) -> None:
    config = replace(HIGH, seed=seed)
    height_map = generate_height_map(config)
    assert height_map.shape == (320, 80)
    assert height_map.heights.min() >= 0.0
    assert height_map.max_height <= 0.15 + 1e-6
    assert height_map.max_height >= 0.12 * config.block_height_fraction[0]
    for x, y in [(0, 0), (0.4, 0.3), (-0.4, -0.3)]:
        assert height_map.height_at(x, y) == 0.0
    assert (height_map.heights > 0).mean() > 0.1
    assert height_map.x_range == (-1.0, 15.0)


def test_flat_has_no_blocks() -> None:
    assert generate_height_map(TerrainConfig(max_block_height=[0.0, 0.0])).max_height == 0.0


def test_poisson_disc_keeps_the_minimum_distance() -> None:
    points = poisson_disc(np.random.default_rng(0), 5.0, 3.0, 0.4)
    assert len(points) > 20
    distances = np.linalg.norm(points[:, None] - points[None], axis=-1)
    np.fill_diagonal(distances, np.inf)
    assert distances.min() >= 0.4 - 1e-9
    assert points.min() >= 0 and points[:, 0].max() < 5.0 and points[:, 1].max() < 3.0


def test_boxes_reproduce_the_height_map_exactly() -> None:
    height_map = generate_height_map(replace(HIGH, seed=1))
    boxes, floor = height_map_to_boxes(height_map)
    assert floor == 0.0
    raster = np.zeros_like(height_map.heights)
    cell, (ox, oy) = height_map.cell_size, height_map.origin
    for box in boxes:
        i0 = round((box.x - box.size_x / 2 - ox) / cell)
        j0 = round((box.y - box.size_y / 2 - oy) / cell)
        i1, j1 = i0 + round(box.size_x / cell), j0 + round(box.size_y / cell)
        assert np.all(raster[i0:i1, j0:j1] == 0), "boxes overlap"
        raster[i0:i1, j0:j1] = box.z1
    assert np.array_equal(raster, height_map.heights)
    assert len(boxes) < (height_map.heights > 0).sum() / 10


def _raster(height_map: HeightMap) -> tuple[np.ndarray, int]:
    boxes, floor = height_map_to_boxes(height_map)
    raster = np.full_like(height_map.heights, floor)
    cell, (ox, oy) = height_map.cell_size, height_map.origin
    for box in boxes:
        i0 = round((box.x - box.size_x / 2 - ox) / cell)
        j0 = round((box.y - box.size_y / 2 - oy) / cell)
        i1, j1 = i0 + round(box.size_x / cell), j0 + round(box.size_y / cell)
        raster[i0:i1, j0:j1] = box.z1
    return raster, len(boxes)


def test_a_merge_tolerance_keeps_every_cell_within_it_with_fewer_boxes() -> None:
    rng = np.random.default_rng(0)
    heights = (np.cumsum(rng.normal(0, 0.002, (160, 40)), axis=0) + 0.05).astype(np.float32)
    exact = HeightMap(heights, 0.05, (-1.0, -1.0))
    merged = replace(exact, merge_tolerance=0.005)
    exact_raster, exact_boxes = _raster(exact)
    raster, boxes = _raster(merged)
    assert np.array_equal(exact_raster, heights)
    assert np.abs(raster - heights).max() <= 0.005 + 1e-6
    assert boxes < exact_boxes / 4
    assert merged.key() != exact.key()  # the simulator builds the merged geometry anew


def test_observation_grid_is_fixed_size_and_keeps_thin_tall_blocks() -> None:
    heights = np.zeros((320, 80), dtype=np.float32)
    heights[100, 40] = 0.15  # one 5 cm cell
    height_map = HeightMap(heights, 0.05, (-1.0, -2.0))
    grid = observation_grid(height_map, ObservationConfig())
    assert grid.shape == (50, 20)
    assert grid.max() == pytest.approx(0.15)
    assert (grid > 0).sum() == 1


def test_observation_grid_finer_than_the_map_samples_under_each_cell() -> None:
    heights = np.zeros((4, 4), dtype=np.float32)
    heights[2:, :] = 0.1
    height_map = HeightMap(heights, 1.0, (0.0, 0.0))
    grid = observation_grid(height_map, ObservationConfig([8, 2], [0.0, 4.0], [0.0, 4.0]))
    assert grid[:4].max() == 0 and np.all(grid[4:] == pytest.approx(0.1))


def _grid() -> np.ndarray:
    grid = np.zeros((20, 60))
    grid[5:10, 30:40] = 0.1
    return grid


def _expected(grid: np.ndarray) -> np.ndarray:
    return np.flipud(grid).T


@pytest.mark.parametrize("suffix", [".npy", ".txt", ".csv", ".png"])
def test_each_file_format_loads_with_rows_as_y_and_columns_as_x(
    tmp_path: Path, suffix: str
) -> None:
    grid = _grid()
    path = tmp_path / f"terrain{suffix}"
    scale = 1.0
    if suffix == ".npy":
        np.save(path, grid)
    elif suffix == ".txt":
        np.savetxt(path, grid)
    elif suffix == ".csv":
        np.savetxt(path, grid, delimiter=",")
    else:
        Image.fromarray((grid / 0.1 * 255).astype(np.uint8), mode="L").save(path)
        scale = 0.1
    config = TerrainConfig(file=str(path), file_cell_size=0.1, file_height_scale=scale)
    height_map = load_height_map(config)
    assert height_map.shape == (60, 20)
    assert height_map.cell_size == 0.1
    np.testing.assert_allclose(height_map.heights, _expected(grid), atol=1e-6)
    # Column 35 (x = -1 + 3.55 m), top rows 5..9 are y in (0, 0.5].
    assert height_map.height_at(2.55, 0.45) == pytest.approx(0.1)
    assert height_map.height_at(2.55, -0.45) == 0.0


def _write(path: Path, content: bytes | str) -> Path:
    if isinstance(content, bytes):
        path.write_bytes(content)
    else:
        path.write_text(content)
    return path


@pytest.mark.parametrize(
    ("name", "make", "fragment"),
    [
        ("missing.npy", None, "no such file"),
        ("terrain.dem", "x", "unknown format"),
        ("nan.npy", lambda p: np.save(p, np.full((4, 4), np.nan)), "non-finite"),
        ("inf.txt", "0 0\ninf 0\n", "non-finite"),
        ("row.npy", lambda p: np.save(p, np.zeros(10)), "is not a 2-D grid"),
        ("cube.npy", lambda p: np.save(p, np.zeros((3, 3, 3))), "is not a 2-D grid"),
        ("tiny.npy", lambda p: np.save(p, np.zeros((1, 5))), "at least 2 x 2"),
        ("empty.txt", "", "2-D grid"),
        ("words.csv", "a,b\nc,d\n", "not a numeric grid"),
        ("ragged.txt", "0 0 0\n0 0\n", "not a numeric grid"),
        ("huge.npy", lambda p: np.save(p, np.full((4, 4), 100.0)), "heights up to 100"),
        (
            "object.npy",
            lambda p: np.save(p, np.array([{"a": 1}] * 4, dtype=object)),
            "not a plain numeric",
        ),
        ("broken.png", b"\x89PNG\r\n\x1a\nbroken", "not a readable PNG"),
        ("binary.txt", b"\xff\xfe\x00\x01" * 20, "not a"),
    ],
)
def test_bad_terrain_files_are_refused_with_the_reason(
    tmp_path: Path, name: str, make: object, fragment: str
) -> None:
    path = tmp_path / name
    if callable(make):
        make(path)
    elif isinstance(make, str | bytes):
        _write(path, make)
    with pytest.raises(UsageError) as error:
        load_height_map(TerrainConfig(file=str(path)))
    assert fragment in str(error.value)
    assert "\n" not in str(error.value)


def test_a_course_that_misses_the_start_is_refused(tmp_path: Path) -> None:
    path = tmp_path / "t.npy"
    np.save(path, np.zeros((10, 10)))
    with pytest.raises(UsageError, match="does not contain the start"):
        load_height_map(TerrainConfig(file=str(path), x_start=1.0))
