"""The ground truth of ``evaluate``: real PyBullet trials through the simulation cache (a
real SQLite file), and the evaluation's noise floor and paired comparisons."""

from __future__ import annotations

import dataclasses
import json
import math
import multiprocessing
from pathlib import Path

import numpy as np
import pytest

from designrl.apps.evaluation_run import class_presets
from designrl.config.loading import load_config
from designrl.config.schema import AppConfig
from designrl.errors import UsageError
from designrl.evaluate.comparison import BASELINES, CLASS_CONSTANT, NOISE_FLOOR, Evaluation
from designrl.evaluate.measures import course_knowledge
from designrl.evaluate.report import DESIGN_COLUMNS, designs_csv, json_summary
from designrl.rl.episodes import LocalPool
from designrl.rl.simulation_jobs import JobCounts, SimulationJob, simulate_jobs, truth_seed
from designrl.select.reference import reference_checkpoint
from designrl.select.selector import load_selector
from designrl.sim.cache import CacheKey, SimulationCache, simulator_key
from designrl.sim.design import DesignSpace
from designrl.sim.simulator import SimulationResult, Simulator, TrialResult
from designrl.sim.terrain import generate_height_map


def _result(design: str, distances: list[float]) -> SimulationResult:
    return SimulationResult(design, tuple(TrialResult(d, None, 1) for d in distances))


def test_the_first_trials_of_a_longer_run_are_the_shorter_run(
    simulator: Simulator, space: DesignSpace, app_config: AppConfig
) -> None:
    """What lets the cache answer 3 trials from a stored 5-trial run."""
    height_map = generate_height_map(dataclasses.replace(app_config.terrain, seed=3))
    design = space.parse("lwl")
    long = simulator.simulate(design, height_map, 4, seed=11)
    short = simulator.simulate(design, height_map, 2, seed=11)
    assert short.trials == long.trials[:2]


def _fast(*overrides: str) -> AppConfig:
    return load_config(["sim.control_steps=20", "sim.settle_steps=5", *overrides])


def test_jobs_are_simulated_once_then_answered_from_the_store(tmp_path: Path) -> None:
    config = _fast()
    terrain = dataclasses.replace(config.terrain, seed=5)
    height_map = generate_height_map(terrain)
    seed = truth_seed(0, terrain.seed, 0)
    jobs = [SimulationJob(terrain, height_map, d, seed) for d in ("lwl", "www", "lwl")]
    key = simulator_key(config)
    pool = LocalPool(config)
    try:
        with SimulationCache(tmp_path / "cache.sqlite") as cache:
            first_counts = JobCounts()
            first = simulate_jobs(pool, cache, key, jobs, 2, counts=first_counts)
            # The repeated job is simulated once and answers both places.
            assert (first_counts.simulated, first_counts.cached) == (2, 0)
            assert first[0] == first[2] and len(first[0].trials) == 2
            again_counts = JobCounts()
            again = simulate_jobs(pool, cache, key, jobs[:2], 1, counts=again_counts)
            assert (again_counts.simulated, again_counts.cached) == (0, 2)
            assert again[1].trials == first[1].trials[:1]
            # Another physics config is another key: simulated afresh.
            other = simulate_jobs(pool, cache, "other", jobs[:1], 1, counts=(c := JobCounts()))
            assert c.simulated == 1 and other[0].trials == first[0].trials[:1]
    finally:
        pool.close()


def test_an_evaluation_reports_the_noise_floor_and_paired_intervals_and_a_second_runs_no_simulation(
    tmp_path: Path,
) -> None:
    config = _fast(
        "evaluation=small",
        "evaluation.classes=[low,high]",
        "evaluation.truth_trials=2",
        "evaluation.train_terrains=1",
    )
    selector = load_selector(str(reference_checkpoint()), config.logger)
    space = DesignSpace.from_config(config.design_space)
    reports = []
    pool = LocalPool(config)
    try:
        for _ in range(2):
            with SimulationCache(tmp_path / "cache.sqlite") as cache:
                evaluation = Evaluation(
                    config.evaluation,
                    class_presets(config),
                    config.train.terrain,
                    selector,
                    space,
                    pool,
                    seed=0,
                    samples=50,
                    simulator_key=simulator_key(config),
                    store=cache,
                )
                reports.append(evaluation.run())
    finally:
        pool.close()
    first, second = reports
    designs = len(space.valid_designs())
    # Per class: Table 1 + 2 held-out courses, truth and replica; plus 1 training course.
    assert first.cost is not None and second.cost is not None
    assert first.cost.simulated == (2 * 3 * 2 + 1) * designs and first.cost.cached == 0
    assert second.cost.simulated == 0 and second.cost.cached == first.cost.simulated
    # The same numbers (compared as text: NaN, the MAE of rankers without estimates, is
    # not equal to itself).
    assert json.dumps(json_summary(second)["classes"]) == json.dumps(json_summary(first)["classes"])
    assert first.truth_trials == 2
    # Every design on every held-out course, estimate beside truth and replica.
    rows = {(r.terrain_class, r.index, r.design): r for r in first.designs}
    assert len(rows) == len(first.designs) == 2 * 2 * designs
    assert {i for _, i, _ in rows} == {1, 2}
    for row in rows.values():
        assert row.min <= row.mean <= row.max and row.replica_mean is not None
        assert row.std is not None and row.std > 0 and math.isfinite(row.estimate)
    # The rows are the material of the measures: the truth's best design per course
    # is the one the regret is measured against.
    for choice in first.choices:
        course = [
            r
            for r in first.designs
            if (r.terrain_class, r.index) == (choice.terrain_class, choice.index)
        ]
        best = max(course, key=lambda r: r.mean)
        assert (best.design, best.mean) == (choice.best, choice.best_m)
        assert next(r.mean for r in course if r.design == choice.selected) == choice.selected_m
    # The course knowledge is the interaction measure over those rows: recomputed here.
    for terrain_class, k in first.course_knowledge.items():
        course_rows = sorted(
            (r for r in first.designs if r.terrain_class == terrain_class),
            key=lambda r: (r.index, r.design),
        )
        table = {
            field: np.array([getattr(r, field) for r in course_rows]).reshape(2, designs)
            for field in ("estimate", "mean", "replica_mean")
        }
        assert (k.courses, k.designs) == (2, designs)
        assert k.network == pytest.approx(course_knowledge(table["estimate"], table["mean"]))
        assert k.replica == pytest.approx(course_knowledge(table["replica_mean"], table["mean"]))
    assert set(first.course_knowledge) == {"low", "high"}
    written = designs_csv(first).splitlines()
    assert written[0].split(",") == DESIGN_COLUMNS and len(written) == 1 + len(first.designs)
    for terrain_class in ("low", "high"):
        rankers = first.classes[terrain_class]
        assert set(rankers) == {"selector", NOISE_FLOOR, CLASS_CONSTANT, *BASELINES}
        # The replica is a real second seed set: it is not the truth itself.
        floor = first.per_course[terrain_class][NOISE_FLOOR]
        assert len(floor) == 2 and all(m.mae > 0 for m in floor)
        verdicts = {c.other: c for c in first.comparisons[terrain_class]}
        assert set(verdicts) == {*BASELINES, CLASS_CONSTANT, NOISE_FLOOR}
        for c in verdicts.values():
            assert c.low <= c.mean <= c.high and c.courses == 2
            expected = "better" if c.high < 0 else "worse" if c.low > 0 else "tie"
            assert c.verdict == expected


def test_the_store_can_be_turned_off() -> None:
    assert load_config(["evaluation.cache=false"]).evaluation.cache is False
    assert load_config(["evaluation.cache_path=/x/y.sqlite"]).evaluation.store_path() == Path(
        "/x/y.sqlite"
    )
    default = load_config([]).evaluation
    assert default.store_path() == Path("evaluation") / "simulation_cache.sqlite"


def _writer(path: str, worker: int, rounds: int) -> None:
    with SimulationCache(Path(path)) as cache:
        for i in range(rounds):
            cache.put_many(
                [
                    (CacheKey("sim", f"course{i}", f"w{worker}d{j}", 0), _result("x", [float(j)]))
                    for j in range(5)
                ]
            )


def test_two_processes_write_one_store_at_once(tmp_path: Path) -> None:
    path = tmp_path / "cache.sqlite"
    SimulationCache(path).close()
    context = multiprocessing.get_context("spawn")
    writers = [context.Process(target=_writer, args=(str(path), w, 60)) for w in (0, 1)]
    for p in writers:
        p.start()
    for p in writers:
        p.join(timeout=120)
    assert [p.exitcode for p in writers] == [0, 0]
    with SimulationCache(path) as cache:
        assert len(cache) == 2 * 60 * 5
        assert cache.get(CacheKey("sim", "course59", "w1d4", 0), 1) == _result("w1d4", [4.0])


def test_bench_truth_and_the_verify_table_on_real_actors(tmp_path: Path) -> None:
    """Both benchmarks on one tiny set of courses; the second reads the first's results from
    the cache, so its truth and replica are the very simulations bench truth ran."""
    from designrl.apps.bench.selection import verify_table
    from designrl.apps.bench.truth import bench_truth

    config = _fast(
        "evaluation.classes=[high]",
        "evaluation.terrains_per_class=2",
        "evaluation.truth_trials=3",
        f"evaluation.output_dir={tmp_path}",
        "ray.num_actors=2",
    )
    figures = bench_truth(config)
    high = figures["classes"]["high"]
    assert high["courses"] == 2 and high["simulated"] == 2 * 2 * 12 and high["cached"] == 0
    assert list(high["by_trials"]) == ["1", "3"]
    for agreement in high["by_trials"].values():
        assert 0 <= agreement["regret_top1"] <= agreement["regret_top1_worst"] <= 1
        assert 0 <= agreement["overlap_top5"] <= 5
        assert 0 <= agreement["reachable_regret_top1"] <= 1
    # At the largest count, ranking by all the replica's trials is the self-agreement.
    full = high["by_trials"]["3"]
    assert full["reachable_regret_top1"] == full["regret_top1"]
    assert full["reachable_overlap_top5"] == full["overlap_top5"]
    assert figures["trials_tried"] == [1, 3]
    table = verify_table(config, load_selector(str(reference_checkpoint()), config.logger))
    assert set(table["regret_top1"]["high"]) == {
        "verify=0",
        "verify=1",
        "verify=2",
        "verify=3",
        "exhaustive",
    }
    assert table["trials_per_course"]["exhaustive"] == 12 * 3
    assert table["cost_vs_exhaustive"]["verify=3"] == 0.25
    seconds = table["seconds_per_course"]
    assert seconds["verify=0"] == 0 and 0 < seconds["verify=1"] < seconds["exhaustive"]
    assert table["seconds_measured_on"].endswith("the first course of high only")
    # Exhaustive simulation with the replica seed set, judged by the truth, is bench
    # truth's own self-regret at the same trial count.
    assert table["regret_top1"]["high"]["exhaustive"] == pytest.approx(
        high["by_trials"]["3"]["regret_top1"], abs=1e-5
    )
    # Given bench select's own exhaustive timing, the table takes it instead of timing one.
    timed = verify_table(
        config, load_selector(str(reference_checkpoint()), config.logger), exhaustive_s=9.5
    )
    assert timed["seconds_per_course"]["exhaustive"] == 9.5
    assert timed["seconds_measured_on"].endswith("the latency measurement's terrain")
    assert timed["regret_top1"] == table["regret_top1"]


@pytest.mark.slow
def test_bench_curve_trains_snapshots_and_evaluates_each_against_one_cached_truth(
    tmp_path: Path,
) -> None:
    """Two variants, one seed, two budgets: four evaluations of real snapshots, the three
    after the first answered whole from the cache."""
    from designrl.apps.bench.curve import bench_curve

    overrides = [
        "experiment=quick",
        "logger=none",
        "evaluation=small",
        "evaluation.classes=[high]",
        "evaluation.train_terrains=0",
        f"evaluation.output_dir={tmp_path / 'evaluation'}",
        "train.calibration_terrains=0",
        "curve.seeds=[3]",
        "curve.episodes=[20,40]",
        "curve.run=[default,uniform]",
        # A variant on another observation grid is evaluated on its own grid.
        "+curve.variants.uniform=['replay=uniform','train.terrain.observation.shape=[25,10]']",
        f"curve.output_dir={tmp_path / 'curves'}",
        "ray.num_actors=2",
    ]
    config = load_config(overrides)
    figures = bench_curve(config, overrides)
    assert figures["budgets"] == [20, 40] and set(figures["curve"]) == {"default", "uniform"}
    for by_budget in figures["curve"].values():
        for entry in by_budget.values():
            assert 0 <= entry["regret_top1"]["mean"] <= 1
            assert entry["regret_top1"]["std"] == 0  # one seed: no spread
            assert len(entry["overlap_top5"]["seeds"]) == 1
            # evaluate's course knowledge, the network's, on a correlation's scale.
            assert -1 <= entry["course_knowledge"]["mean"] <= 1
            assert set(entry["course_knowledge"]["by_class"]) == {"high"}
    assert figures["noise_floor"] is not None
    assert -1 <= figures["noise_floor"]["course_knowledge"] <= 1
    for run in figures["runs"]:
        folder = tmp_path / "curves" / run["variant"] / "seed3"
        assert sorted(p.name for p in folder.rglob("snapshot_*.pt")) == [
            "snapshot_000020.pt",
            "snapshot_000040.pt",
        ]
    assert (tmp_path / "curves" / "quality_curves.png").stat().st_size > 10_000
    written = json.loads((tmp_path / "curves" / "curve.json").read_text())
    assert written["complete"] and written["curve"] == figures["curve"]
    # The snapshot at 20 episodes differs from the one at 40: they are the network then.
    from designrl.rl.checkpoint import load_checkpoint

    folder = tmp_path / "curves" / "default" / "seed3"
    early, late = (load_checkpoint(p) for p in sorted(folder.rglob("snapshot_*.pt")))
    assert (early["episodes"], late["episodes"]) == (20, 40)
    coarse = load_checkpoint(next((tmp_path / "curves" / "uniform").rglob("snapshot_*.pt")))
    assert coarse["observation"]["shape"] == [25, 10]
    assert any(not (early["network"][k] == late["network"][k]).all() for k in early["network"])
    # Run again, it trains nothing: every finished run is reused and the figures repeat.
    again = bench_curve(config, overrides)
    assert all(run["reused"] for run in again["runs"])
    assert [r["run_id"] for r in again["runs"]] == [r["run_id"] for r in figures["runs"]]
    assert again["curve"] == figures["curve"]
    # A variant redefined under the same name is refused, not mixed with the old runs.
    changed = [
        *overrides[:-3],
        "+curve.variants.uniform=['replay=uniform','train.terrain.observation.shape=[25,10]',"
        "'dqn.lr=0.01']",
    ]
    changed += overrides[-2:]
    with pytest.raises(UsageError, match=r"another configuration \(differs in dqn.lr\)"):
        bench_curve(load_config(changed), changed)


def test_bench_surrogate_fits_on_its_own_courses_and_is_judged_beside_the_selector(
    tmp_path: Path,
) -> None:
    """Real actors and PyBullet: the evaluation, two surrogates on courses of their own, the
    figures paired by course, an MLflow run; run again, everything comes from the cache."""
    from mlflow.tracking import MlflowClient

    from designrl.apps.bench.surrogate import bench_surrogate

    store = f"sqlite:///{tmp_path / 'mlflow.db'}"
    overrides = (
        "evaluation=small",
        "evaluation.classes=[low,high]",
        "evaluation.truth_trials=2",
        "evaluation.train_terrains=0",
        f"evaluation.output_dir={tmp_path / 'evaluation'}",
        f"evaluation.cache_path={tmp_path / 'cache.sqlite'}",
        "surrogate.simulations=300",  # 25 courses of 12 designs
        "surrogate.seeds=[0,1]",
        f"surrogate.output_dir={tmp_path / 'surrogate'}",
        "trials=1",
        f"logger.tracking_uri={store}",
        "ray.num_actors=2",
    )
    config = _fast(*overrides)
    figures = bench_surrogate(config)
    assert figures["training"]["courses_per_seed"] == 25
    assert figures["training"]["simulated"] == 2 * 300 and figures["training"]["cached"] == 0
    assert figures["training"]["trials_per_simulation"] == 1
    for terrain_class in ("low", "high"):
        entry = figures["by_class"][terrain_class]
        assert set(entry) == {"surrogate", "selector", CLASS_CONSTANT, NOISE_FLOOR}
        mine = entry["surrogate"]
        assert len(mine["regret_top1"]["seeds"]) == 2
        assert all(0 <= r <= 1 for r in mine["regret_top1"]["seeds"])
        assert all(0 <= o <= 5 for o in mine["overlap_top5"]["seeds"])
        assert all(-1 <= k <= 1 for k in mine["course_knowledge"]["seeds"])
        # Two surrogates on different courses are different models.
        assert mine["course_knowledge"]["seeds"][0] != mine["course_knowledge"]["seeds"][1]
        for paired in figures["comparisons"][terrain_class].values():
            assert paired["low"] <= paired["mean"] <= paired["high"] and paired["courses"] == 2
            expected = "better" if paired["high"] < 0 else "worse" if paired["low"] > 0 else "tie"
            assert paired["verdict"] == expected
    # The selector's figures are the evaluation's own.
    written = json.loads(next((tmp_path / "evaluation").rglob("evaluation.json")).read_text())
    for terrain_class in ("low", "high"):
        selector = written["classes"][terrain_class]["regret_top1"]
        assert figures["by_class"][terrain_class]["selector"]["regret_top1"] == pytest.approx(
            selector
        )
    assert (tmp_path / "surrogate" / "surrogate.png").stat().st_size > 10_000
    assert (
        json.loads((tmp_path / "surrogate" / "surrogate.json").read_text())["mean"]
        == (figures["mean"])
    )
    client = MlflowClient(tracking_uri=store)
    runs = client.search_runs(
        [e.experiment_id for e in client.search_experiments()], "tags.kind = 'surrogate'"
    )
    assert len(runs) == 1
    logged = runs[0].data.metrics
    assert logged["surrogate/high/surrogate/regret_top1"] == pytest.approx(
        figures["by_class"]["high"]["surrogate"]["regret_top1"]["mean"]
    )
    # Again: the truth and the surrogates' courses come from the cache, the figures repeat.
    again = bench_surrogate(config)
    assert again["training"]["simulated"] == 0 and again["training"]["cached"] == 2 * 300
    assert again["by_class"] == figures["by_class"]
    # The network on the same courses, seen on a coarser grid than the selector's: nothing
    # simulated (the maps are the same), the held-out courses gridded as its training's.
    network = bench_surrogate(
        _fast(*overrides, "surrogate.model=network", "train.terrain.observation.shape=[25,10]")
    )
    assert network["model"] == "network" and figures["model"] == "trees"
    assert network["training"]["simulated"] == 0
    assert network["by_class"]["low"]["surrogate"] != figures["by_class"]["low"]["surrogate"]
    assert network["by_class"]["low"]["selector"] == figures["by_class"]["low"]["selector"]
