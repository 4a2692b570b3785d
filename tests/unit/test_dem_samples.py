"""Real elevation patches: cut from matplotlib's sample DEMs, detrended, resampled and
scaled onto a course."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from designrl.config.loading import load_config
from designrl.sim.dem_samples import PATCHES, SOURCES, detrend, main, patch_course, read_window
from designrl.sim.terrain import load_height_map


@settings(max_examples=50, deadline=None)
@given(
    a=st.floats(-5, 5),
    b=st.floats(-5, 5),
    c=st.floats(-1000, 1000),
    cell=st.tuples(st.floats(0.1, 100), st.floats(0.1, 100)),
)
def test_detrend_removes_any_plane_and_keeps_what_is_not_one(
    a: float, b: float, c: float, cell: tuple[float, float]
) -> None:
    rng = np.random.default_rng(0)
    bumps = rng.normal(size=(12, 5))
    bumps = detrend(bumps, cell)  # a residual: no plane left in it
    i, j = np.meshgrid(np.arange(12) * cell[0], np.arange(5) * cell[1], indexing="ij")
    tilted = bumps + a * i + b * j + c
    np.testing.assert_allclose(detrend(tilted, cell), bumps, atol=1e-6 * (1 + abs(c)))


def test_every_patch_is_a_course_of_the_configured_size_with_the_relief_asked_for() -> None:
    terrain = load_config([]).terrain
    for patch in PATCHES:
        course, about = patch_course(patch, terrain, 0.2)
        assert course.shape == (320, 80)
        assert course.cell_size == terrain.cell_size
        assert course.x_range[0] == terrain.x_start
        spread = np.percentile(course.heights, 99) - np.percentile(course.heights, 1)
        assert spread == pytest.approx(0.2, rel=1e-3)
        # Measured maps are shifted so the ground under the start is 0.
        assert abs(course.height_at(0.0, 0.0)) < 0.02
        assert 0 < about["max_slope_deg"] < 45
        assert about["window_m"] > 1000  # a real landscape, scaled down to a course


def test_twice_the_relief_is_twice_the_heights_and_steeper() -> None:
    terrain = load_config([]).terrain
    low, about_low = patch_course(PATCHES[0], terrain, 0.1)
    high, about_high = patch_course(PATCHES[0], terrain, 0.2)
    np.testing.assert_allclose(high.heights, 2 * low.heights, atol=1e-6)
    assert about_high["max_slope_deg"] > about_low["max_slope_deg"]


def test_windows_are_real_elevations_inside_their_grids() -> None:
    for patch in PATCHES:
        window, cell, path = read_window(patch)
        assert window.shape == (patch.cols, patch.rows)
        assert path.name == SOURCES[patch.source].file
        assert np.ptp(window) > 10  # metres of relief: terrain, not a constant
        assert 50 < cell[0] < 5000 and 50 < cell[1] < 5000
    for relief in (0.0, float("nan"), 3.0):
        with pytest.raises(ValueError, match="relief"):
            patch_course(PATCHES[0], load_config([]).terrain, relief)


def test_the_module_writes_a_patch_terrain_file_reads(tmp_path: Path) -> None:
    out = tmp_path / "patch.npy"
    assert main(["jacksboro-c", "0.3", str(out)]) == 0
    course = load_height_map(load_config([f"terrain.file={out}"]).terrain)
    expected, _ = patch_course(PATCHES[2], load_config([]).terrain, 0.3)
    np.testing.assert_allclose(course.heights, expected.heights, atol=1e-6)
    for bad in (["jacksboro-c", "nan", str(out)], ["nowhere", "0.3", str(out)], []):
        out.unlink(missing_ok=True)
        assert main(bad) == 2
        assert not out.exists()
