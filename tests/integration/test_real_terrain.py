"""Measured terrain in the benchmarks: real elevation patches against exhaustive simulation
(real Ray actors, a real SQLite cache), and a dense map's collision representations."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

from designrl.apps.bench.real_terrain import bench_real
from designrl.apps.bench.simulator import DENSE_TOLERANCES, bench_dense_map
from designrl.config.loading import load_config

FAST = ["sim.control_steps=20", "sim.settle_steps=5", "logger=none"]


@pytest.mark.slow
def test_bench_real_measures_the_patches_beside_generated_courses_and_caches_them(
    tmp_path: Path,
) -> None:
    config = load_config(
        [
            *FAST,
            "evaluation=small",
            "evaluation.real_patches=1",
            f"evaluation.output_dir={tmp_path}",
            "ray.num_actors=2",
        ]
    )
    figures = bench_real(config)
    rows = figures["rows"]
    assert set(rows) == {"low", "mid", "high", "real_0.15m"}
    for row in rows.values():
        assert {"selector", "best_on_average", "random", "noise_floor"} <= set(row)
        assert 0 <= row["selector"]["overlap_top5"] <= 5
        assert row["selector_minus_best_on_average"]["courses"] == 1
    (patch,) = figures["patches"]["real_0.15m"]
    assert patch["patch"] == "jacksboro-nw" and patch["max_slope_deg"] > 0
    assert patch["best_m"] >= patch["selected_m"] and len(patch["selected"]) == 3
    assert Path(figures["plot"]).stat().st_size > 10_000
    written = json.loads((tmp_path / "real_terrain.json").read_text())
    assert written["rows"] == rows
    # 4 courses x 12 designs x 2 seed sets, and 2 training courses for best-on-average.
    assert figures["cost"]["simulated"] == (4 * 2 + 2) * 12
    again = bench_real(config)
    assert again["cost"]["simulated"] == 0 and again["rows"] == rows


def test_bench_sim_on_a_file_compares_each_representation_with_the_exact_boxes(
    tmp_path: Path,
) -> None:
    rng = np.random.default_rng(5)
    grid = np.round(rng.uniform(0.0, 0.03, size=(40, 100)), 4)  # 5 m x 2 m at 5 cm
    path = tmp_path / "rough.npy"
    np.save(path, grid)
    config = load_config([*FAST, f"terrain.file={path}", "terrain.width=2.0"])
    figures = bench_dense_map(config, trials=1)
    rows = figures["representations"]
    assert [r["merge_tolerance"] for r in rows[:-1]] == list(DENSE_TOLERANCES)
    exact = rows[0]
    # A box per cell, but for the few equal neighbours the 0.1 mm rounding made.
    assert 0.9 * figures["cells"] < exact["boxes"] <= figures["cells"]
    assert exact["surface_error_m"]["max"] < 1e-4
    assert exact["agreement_with_exact"]["mean_abs_diff_m"] == 0
    for row in rows[1:-1]:
        assert row["surface_error_m"]["max"] <= row["merge_tolerance"] + 1e-4
    boxes = [r["boxes"] for r in rows[:-1]]
    assert boxes == sorted(boxes, reverse=True) and boxes[-1] < boxes[0]
    assert rows[-1]["collision"] == "heightfield"
    assert all(r["trial_s_median"] > 0 and r["vs_generated"] > 0 for r in rows)
    assert figures["noise_exact_vs_itself"]["mean_abs_diff_m"] >= 0
