"""Landforms under generated courses: off by default and then exactly the old courses;
when on, each kind's ground has the relief and slope asked for, and the start is level."""

from __future__ import annotations

import numpy as np
import pytest

from designrl.config.loading import load_config
from designrl.config.schema import Landform, TerrainConfig
from designrl.errors import UsageError
from designrl.sim.landforms import landform_ground
from designrl.sim.terrain import generate_height_map


def _terrain(*overrides: str) -> TerrainConfig:
    return load_config(["terrain=random", *overrides]).terrain


def test_by_default_no_course_has_a_landform() -> None:
    config = _terrain().landform
    assert config.share == 0
    assert all(landform_ground(config, s, (40, 10), 0.1, (-1.0, -0.5)) is None for s in range(50))


def test_a_landform_lies_under_the_same_blocks() -> None:
    seed = 3
    plain = generate_height_map(
        _terrain(f"terrain.seed={seed}", "terrain.max_block_height=[0.1,0.1]")
    )
    config = _terrain(
        f"terrain.seed={seed}", "terrain.max_block_height=[0.1,0.1]", "terrain.landform.share=1"
    )
    shaped = generate_height_map(config)
    found = landform_ground(config.landform, seed, shaped.shape, shaped.cell_size, shaped.origin)
    assert found is not None
    ground, _ = found
    np.testing.assert_allclose(shaped.heights, plain.heights + ground, atol=1e-6)
    # Deterministic in the seed.
    assert np.array_equal(generate_height_map(config).heights, shaped.heights)


@pytest.mark.parametrize("kind", list(Landform))
def test_each_kind_has_the_relief_asked_for_and_a_level_start(kind: Landform) -> None:
    for seed in range(4):
        config = _terrain(
            f"terrain.seed={seed}",
            "terrain.landform.share=1",
            f"terrain.landform.kinds=[{kind.value}]",
            "terrain.landform.relief=[0.2,0.2]",
            "terrain.landform.max_slope_deg=10",
        )
        course = generate_height_map(config)
        found = landform_ground(
            config.landform, seed, course.shape, course.cell_size, course.origin
        )
        assert found is not None
        ground, name = found
        assert name == kind.value
        span = float(np.ptp(ground))
        if kind is Landform.rough:
            assert 0.02 < span <= 0.04 + 1e-6  # a tenth of the relief either way
        else:
            assert span == pytest.approx(0.2, rel=1e-3)
        if kind is not Landform.rough:  # rough ground is level at the start only on average
            assert abs(course.height_at(0.0, 0.0)) < 0.02
        if kind is Landform.ramp:
            slope = np.degrees(np.arctan(np.abs(np.diff(ground[:, 0])).max() / course.cell_size))
            assert 2.5 < slope <= 10.5
        if kind in (Landform.ramp, Landform.steps):
            # Across the course the ground is level: these run along x only.
            assert np.allclose(ground, ground[:, :1])


def test_a_share_picks_that_fraction_of_courses() -> None:
    config = _terrain("terrain.landform.share=0.3").landform
    found = [landform_ground(config, seed, (40, 10), 0.1, (-1.0, -0.5)) for seed in range(400)]
    assert 0.22 < np.mean([f is not None for f in found]) < 0.38
    kinds = {f[1] for f in found if f is not None}
    assert kinds == {k.value for k in Landform}


def test_no_kinds_with_a_share_is_refused() -> None:
    config = _terrain("terrain.landform.share=0.5", "terrain.landform.kinds=[]").landform
    with pytest.raises(UsageError, match=r"landform\.kinds"):
        for seed in range(20):
            landform_ground(config, seed, (40, 10), 0.1, (-1.0, -0.5))
