"""Designs whose two sides differ drive straight: the heading control's integral brings a
lopsided design back to the centre line, and designs whose sides match never use it."""

from __future__ import annotations

from pathlib import Path

import pytest

from designrl.apps.bench.drift import bench_drift, lopsided_designs
from designrl.config.loading import load_config
from designrl.errors import UsageError
from designrl.sim.control import is_lopsided
from designrl.sim.factory import make_design_space
from designrl.sim.robot import describe_robot


def test_lopsided_designs_end_near_the_centre_line(tmp_path: Path) -> None:
    config = load_config(
        ["design_space=asymmetric", "trials=1", f"evaluation.output_dir={tmp_path}"]
    )
    figures = bench_drift(config)
    assert set(figures["designs"]) == {"lllwww", "wwwlll", "llllll", "wwwwww"}
    for design, row in figures["designs"].items():
        assert row["final_offset"] < 0.35, (design, row)
        assert row["distance"] > 5.0, (design, row)
    assert Path(figures["plot"]).stat().st_size > 10_000


def test_only_designs_whose_sides_differ_are_lopsided() -> None:
    config = load_config(["design_space=wheel_leg_asymmetric"])
    space = make_design_space(config)
    layout = {str(d): describe_robot(d, space, config.robot).modules for d in space.valid_designs()}
    lopsided = {d for d, modules in layout.items() if is_lopsided(modules)}
    # Left letters first, right letters second: a design is lopsided when the halves differ.
    assert lopsided == {d for d in layout if d[:3] != d[3:]}
    assert {str(d) for d in lopsided_designs(config, space)} >= {"lllhhh", "hhhwww", "wwwlll"}
    symmetric = load_config([])
    symmetric_space = make_design_space(symmetric)
    assert not any(
        is_lopsided(describe_robot(d, symmetric_space, symmetric.robot).modules)
        for d in symmetric_space.valid_designs()
    )


def test_drift_needs_a_space_with_independent_sides() -> None:
    with pytest.raises(UsageError, match="does not choose left and right independently"):
        bench_drift(load_config([]))
