"""The four-module spaces end to end, and ``bench search`` on real actors: a quick training
run on the 1296-design space, selection from it, its refusal in another space, and the
search benchmark's table, repeated from the cache."""

from __future__ import annotations

import json
from pathlib import Path

from tests.system.servers import run_designrl

LARGE = "design_space=wheel_leg_asymmetric"
SEARCH = [
    "bench",
    "search",
    "evaluation.classes=[low]",
    "search.courses_per_class=1",
    "search.repeats=2",
    "search.trials=1",
    "search.budgets=[2,12]",
    "search.verify=[3]",
    "search.samples=[10,100]",
    "search.best_known_courses_per_class=1",
    "search.best_known_budget=6",
    "sim.control_steps=20",
    "ray.num_actors=1",
]


def test_a_quick_run_on_the_1296_design_space_selects_valid_designs(tmp_path: Path) -> None:
    trained = run_designrl(tmp_path, "train", "experiment=quick", LARGE, "logger=none")
    assert trained.returncode == 0, trained.stderr[-3000:]
    checkpoint = next((tmp_path / "checkpoints").glob("*/checkpoint.pt"))
    selected = run_designrl(
        tmp_path, "select", f"checkpoint={checkpoint}", LARGE, "terrain=high", "output=json"
    )
    assert selected.returncode == 0, selected.stderr[-3000:]
    answer = json.loads(selected.stdout)
    designs = [row["design"] for row in answer["designs"]]
    assert designs and all(len(d) == 6 for d in designs)
    # Valid only: every side's front and back ports hold a module.
    assert all(d[0] != "n" and d[2] != "n" and d[3] != "n" and d[5] != "n" for d in designs)
    assert 0 <= answer["invalid_samples"] < 100
    refused = run_designrl(tmp_path, "select", f"checkpoint={checkpoint}", "terrain=high")
    assert refused.returncode == 2
    (line,) = refused.stderr.strip().splitlines()
    assert "'wheel_leg_asymmetric'" in line and "not 'symmetric'" in line


def test_bench_search_prints_its_table_and_repeats_it_from_the_cache(tmp_path: Path) -> None:
    first = run_designrl(tmp_path, *SEARCH)
    assert first.returncode == 0, first.stderr[-3000:]
    figures = json.loads(first.stdout)
    assert figures["designs"] == 12
    # Two exhaustive tables, then at least the 6 designs of the best-known search.
    assert 2 * 12 + 6 <= figures["simulated"] <= 2 * 12 + 6 + 3
    low = figures["regret_percent"]["low"]
    assert set(low) == {
        "selector",
        "sampling_tree_M10",
        "sampling_tree_M100",
        "selector+verify",
        "exhaustive",
        "random",
        "tpe",
    }
    # A budget of the whole space is exhaustive search, whatever the search.
    assert low["random"]["12"] == low["tpe"]["12"] == low["exhaustive"]["12"]
    # Regret is never negative against a table the picks come from (it may pass 100 % on
    # courses this short, where a pick's mean can be negative).
    assert all(r >= 0.0 for curve in low.values() for r in curve.values())
    assert Path(figures["plot"]).stat().st_size > 10_000
    known = figures["best_known"]["regret_percent"]["low"]
    assert set(known) == {"selector", "sampling_tree_M10", "sampling_tree_M100"}
    assert all(r >= 0.0 for r in known.values())  # the best known includes the picks
    again = run_designrl(tmp_path, *SEARCH)
    assert again.returncode == 0, again.stderr[-3000:]
    repeated = json.loads(again.stdout)
    assert repeated["simulated"] == 0 and repeated["cached"] == figures["simulated"]
    assert repeated["regret_percent"] == figures["regret_percent"]


def test_bench_search_refuses_a_zero_budget(tmp_path: Path) -> None:
    refused = run_designrl(tmp_path, "bench", "search", "search.budgets=[0,10]")
    assert refused.returncode == 2
    (line,) = refused.stderr.strip().splitlines()
    assert "search.budgets" in line
