"""The four-module spaces end to end, and ``bench search`` on real actors: a quick training
run on the 1296-design space, selection, evaluation and the explorer from it, its refusal in
another space, and the search benchmark's table, repeated from the cache."""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from tests.system.servers import events, explorer, run_designrl, select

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


def _valid(design: str) -> bool:
    """Every side's front and back ports hold a module (letters: left front to back, right)."""
    return len(design) == 6 and all(design[i] != "n" for i in (0, 2, 3, 5))


@pytest.fixture(scope="module")
def quick_run(tmp_path_factory: pytest.TempPathFactory) -> tuple[Path, Path]:
    """A folder and the checkpoint of ``train experiment=quick`` on the 1296-design space."""
    folder = tmp_path_factory.mktemp("large")
    trained = run_designrl(folder, "train", "experiment=quick", LARGE, "logger=none")
    assert trained.returncode == 0, trained.stderr[-3000:]
    return folder, next((folder / "checkpoints").glob("*/checkpoint.pt"))


def test_a_quick_run_on_the_1296_design_space_selects_valid_designs(
    quick_run: tuple[Path, Path],
) -> None:
    tmp_path, checkpoint = quick_run
    selected = run_designrl(
        tmp_path, "select", f"checkpoint={checkpoint}", LARGE, "terrain=high", "output=json"
    )
    assert selected.returncode == 0, selected.stderr[-3000:]
    answer = json.loads(selected.stdout)
    designs = [row["design"] for row in answer["designs"]]
    assert designs and all(_valid(d) for d in designs)
    assert 0 <= answer["invalid_samples"] < 100
    refused = run_designrl(tmp_path, "select", f"checkpoint={checkpoint}", "terrain=high")
    assert refused.returncode == 2
    (line,) = refused.stderr.strip().splitlines()
    assert "'wheel_leg_asymmetric'" in line and "not 'symmetric'" in line


@pytest.mark.long  # 4 x 1296 simulations: about 4 minutes on 2 cores
def test_evaluate_on_the_1296_design_space_simulates_every_valid_design(
    quick_run: tuple[Path, Path],
) -> None:
    tmp_path, checkpoint = quick_run
    result = run_designrl(
        tmp_path,
        "evaluate",
        f"checkpoint={checkpoint}",
        LARGE,
        "evaluation=small",
        "evaluation.classes=[low]",
        "evaluation.terrains_per_class=1",
        "evaluation.noise_floor=false",
        "sim.control_steps=10",
        "logger=none",
    )
    assert result.returncode == 0, result.stderr[-3000:]
    summary = json.loads(next((tmp_path / "evaluation").rglob("evaluation.json")).read_text())
    low = summary["classes"]["low"]
    assert 0 <= low["overlap_top5"] <= 5 and low["regret_top1"] >= 0
    assert set(low["baselines"]) == {"best_on_average", "hand_rule", "random"}
    # Each course's truth covers the whole space: every valid design, once.
    jobs = summary["simulation"]["simulated"] + summary["simulation"]["cached"]
    assert jobs >= 1296 and jobs % 1296 == 0, summary["simulation"]


def test_the_explorer_ranks_and_drives_designs_of_the_1296_design_space(
    quick_run: tuple[Path, Path],
) -> None:
    tmp_path, checkpoint = quick_run
    with explorer(tmp_path, f"checkpoint={checkpoint}", LARGE, "explore.speed=4") as app:
        view = select(app, 0.1)
        ranked = [d["design"] for d in view["designs"]]
        assert ranked and all(_valid(d) for d in ranked)
        estimates = [d["estimate"] for d in view["designs"]]
        assert estimates == sorted(estimates, reverse=True)
        for event in events(app):
            if event["job"] == view["live_job"] and event.get("image"):
                assert event["design"] == ranked[0]
                break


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
