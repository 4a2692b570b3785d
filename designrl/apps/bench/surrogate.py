"""``designrl bench surrogate``: the trained selector against a supervised surrogate fit on
as many simulations as the selector's training spent.

The surrogate (``designrl.select.surrogate``) is gradient-boosted trees on the corridor
profile of the same observation grid the network sees (``surrogate.model=trees``), or the
Q-network's own architecture regressed on the same table (``surrogate.model=network``).
Each of ``surrogate.seeds`` fits one on courses of its own from ``train.terrain``, with
every valid design simulated on each, ``surrogate.simulations`` simulations in all, at the
training's trials per simulation. Surrogate and selector are judged as ``evaluate``
judges the selector: on its held-out courses, against its ground truth, beside its noise
floor and class constant, paired by course. The evaluation runs first (from the simulation
cache when it holds the truth), and the surrogate's training simulations go through the
same cache, so a second run simulates nothing.
"""

from __future__ import annotations

import dataclasses
import json
import sys
import time
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

import numpy as np
from tqdm import tqdm

from designrl.apps.evaluation_run import class_presets, evaluate
from designrl.config.schema import AppConfig, LoggerName, SurrogateModel
from designrl.errors import UsageError
from designrl.evaluate.comparison import (
    CLASS_CONSTANT,
    NOISE_FLOOR,
    CourseMeasures,
    EvaluationReport,
    ranked_by,
)
from designrl.evaluate.measures import course_knowledge, paired_bootstrap, verdict
from designrl.evaluate.plots import plot_surrogate
from designrl.rl.rollouts import PoolOnDemand, make_rollout_pool
from designrl.rl.simulation_jobs import JobCounts, SimulationJob, simulate_jobs, truth_seed
from designrl.runtime.files import atomic_write
from designrl.runtime.tracking import MlflowTracker
from designrl.select.reference import checkpoint_or_reference
from designrl.select.surrogate import CourseSurrogate, NetworkSurrogate
from designrl.sim.cache import ResultStore, close_store, open_store, simulator_key
from designrl.sim.design import DesignSpace
from designrl.sim.factory import make_design_space
from designrl.sim.terrain import generate_height_map, observation_grid

MEASURES = ("regret_top1", "overlap_top5", "course_knowledge")
Surrogate = CourseSurrogate | NetworkSurrogate
# Rankers of the evaluation shown beside the surrogate.
COMPARED = ("selector", CLASS_CONSTANT, NOISE_FLOOR)


def surrogate_course_seed(run_seed: int, surrogate_seed: int, index: int) -> int:
    """Training course ``index`` of surrogate ``surrogate_seed``: a stream of its own, apart
    from training's (``course_seed``) and the held-out courses (``test_seed``)."""
    sequence = np.random.SeedSequence([run_seed, 2**31 + 13, surrogate_seed, index])
    return int(sequence.generate_state(1)[0])


def bench_surrogate(config: AppConfig) -> dict[str, Any]:
    """Evaluate the selector, fit one surrogate per seed, judge both on the same courses."""
    settings = config.surrogate
    space = make_design_space(config)
    designs = [str(d) for d in space.valid_designs()]
    courses = settings.simulations // len(designs)
    if courses < 2:
        raise UsageError(
            f"surrogate.simulations={settings.simulations}: needs at least two courses of "
            f"{len(designs)} valid designs, {2 * len(designs)} simulations"
        )
    if not settings.seeds or len(set(settings.seeds)) != len(settings.seeds):
        raise UsageError(f"surrogate.seeds={settings.seeds}: give one or more distinct seeds")
    folder = Path(settings.output_dir).resolve()
    report, evaluation_folder, _ = evaluate(
        dataclasses.replace(config, evaluation=dataclasses.replace(config.evaluation, gifs=False))
    )
    held_out = _held_out(config, report)
    trials = config.trials_per_design()
    started = time.perf_counter()
    counts = JobCounts()
    store = open_store(
        config.evaluation.cache, config.evaluation.store_path().resolve(), "evaluation.cache_path"
    )
    # One actor pool for every seed's courses, started only if the cache lacks a result.
    pool = PoolOnDemand(lambda: make_rollout_pool(config)[0])
    try:
        fitted = {
            seed: _fit(config, seed, courses, space, trials, (pool, store, counts))
            for seed in settings.seeds
        }
    finally:
        pool.close()
        close_store(store)
    training = {
        "courses_per_seed": courses,
        "simulations_per_seed": courses * len(designs),
        "trials_per_simulation": trials,
        "simulated": counts.simulated,
        "cached": counts.cached,
        "trials_simulated": counts.trials_simulated,
        "wall_s": round(time.perf_counter() - started, 1),
    }
    figures = _figures(config, report, held_out, fitted, designs)
    figures |= {
        "model": str(config.surrogate.model),
        "checkpoint": checkpoint_or_reference(config),
        "evaluation": str(evaluation_folder),
        "training": training,
    }
    folder.mkdir(parents=True, exist_ok=True)
    plot = folder / "surrogate.png"
    plot_surrogate(figures["by_class"], plot)
    figures["plot"] = str(plot)
    with atomic_write(folder / "surrogate.json") as temporary:
        temporary.write_text(json.dumps(figures, indent=2) + "\n")
    _log(config, figures, plot)
    return figures


# A held-out course: its grid and its truth (design -> mean distance), by class, in the
# evaluation's course order.
HeldOut = Mapping[str, list[tuple[np.ndarray, dict[str, float]]]]


def _held_out(config: AppConfig, report: EvaluationReport) -> HeldOut:
    """The evaluation's held-out courses with its truth, gridded as the surrogates' training
    courses are (``train.terrain.observation``: a surrogate reads the grid it was fit on)."""
    presets = class_presets(config)
    truth: dict[tuple[str, int], dict[str, float]] = {}
    seeds: dict[tuple[str, int], int] = {}
    for row in report.designs:
        truth.setdefault((row.terrain_class, row.index), {})[row.design] = row.mean
        seeds[(row.terrain_class, row.index)] = row.seed
    held: dict[str, list[tuple[np.ndarray, dict[str, float]]]] = {}
    for (terrain_class, index), means in sorted(truth.items(), key=lambda kv: kv[0][1]):
        terrain = dataclasses.replace(presets[terrain_class], seed=seeds[(terrain_class, index)])
        grid = observation_grid(generate_height_map(terrain), config.train.terrain.observation)
        held.setdefault(terrain_class, []).append((grid, means))
    return held


def _fit(
    config: AppConfig,
    seed: int,
    courses: int,
    space: DesignSpace,
    trials: int,
    simulation: tuple[PoolOnDemand, ResultStore, JobCounts],
) -> Surrogate:
    """Simulate every design on ``courses`` training courses of its own (on the pool,
    through the store), then fit."""
    pool, store, counts = simulation
    designs = [str(d) for d in space.valid_designs()]
    jobs, grids = [], []
    for index in range(courses):
        terrain = dataclasses.replace(
            config.train.terrain, seed=surrogate_course_seed(config.seed, seed, index)
        )
        height_map = generate_height_map(terrain)
        grids.append(observation_grid(height_map, terrain.observation))
        trial_seed = truth_seed(config.seed, terrain.seed, 0)
        jobs += [SimulationJob(terrain, height_map, d, trial_seed) for d in designs]
    bar = tqdm(
        total=len(jobs), desc=f"surrogate {seed}: training courses", unit="sim", mininterval=1.0
    )
    try:
        results = simulate_jobs(
            pool, store, simulator_key(config), jobs, trials, bar.update, counts
        )
    finally:
        bar.close()
    means = np.array([r.mean for r in results]).reshape(courses, len(designs))
    if config.surrogate.model is SurrogateModel.network:
        return NetworkSurrogate.fit(grids, means, designs, space.modules, config.dqn, seed)
    observation = config.train.terrain.observation
    return CourseSurrogate.fit(grids, means, designs, space.modules, observation, seed)


def _figures(
    config: AppConfig,
    report: EvaluationReport,
    held_out: HeldOut,
    fitted: Mapping[int, Surrogate],
    designs: Sequence[str],
) -> dict[str, Any]:
    """Per class and over classes: each ranker's measures, the surrogate's per seed (mean
    and spread), and the surrogate against each ranker, paired by course."""
    rng = np.random.default_rng(config.seed)
    by_class: dict[str, dict[str, Any]] = {}
    comparisons: dict[str, dict[str, Any]] = {}
    for terrain_class, courses in held_out.items():
        truth = np.array([[means[d] for d in designs] for _, means in courses])
        per_seed: dict[str, list[float]] = {m: [] for m in MEASURES}
        regrets = []
        for surrogate in fitted.values():
            estimates = [surrogate.estimates(grid) for grid, _ in courses]
            rows = [ranked_by(e, means) for e, (_, means) in zip(estimates, courses, strict=True)]
            regrets.append([r.regret_top1 for r in rows])
            per_seed["regret_top1"].append(float(np.mean(regrets[-1])))
            per_seed["overlap_top5"].append(float(np.mean([r.overlap_top5 for r in rows])))
            table = np.array([[e[d] for d in designs] for e in estimates])
            per_seed["course_knowledge"].append(course_knowledge(table, truth))
        entry: dict[str, Any] = {
            "surrogate": {
                m: {"mean": float(np.mean(v)), "std": float(np.std(v)), "seeds": v}
                for m, v in per_seed.items()
            }
        }
        rankers = report.classes[terrain_class]
        knowledge = report.course_knowledge.get(terrain_class)
        for name in COMPARED:
            if name not in rankers:
                continue
            entry[name] = {
                "regret_top1": rankers[name].measure("regret_top1").mean,
                "overlap_top5": rankers[name].measure("overlap_top5").mean,
            }
        if knowledge is not None:
            entry["selector"]["course_knowledge"] = knowledge.network
            if NOISE_FLOOR in entry and knowledge.replica is not None:
                entry[NOISE_FLOOR]["course_knowledge"] = knowledge.replica
        by_class[terrain_class] = entry
        # Per course, the surrogates' mean regret against each ranker's, paired by course.
        mine = np.mean(np.array(regrets), axis=0)
        comparisons[terrain_class] = {
            name: _paired(mine, report.per_course[terrain_class][name], config, rng)
            for name in COMPARED
            if name in report.per_course[terrain_class]
        }
    return {
        "seeds": list(fitted),
        "by_class": by_class,
        "mean": _over_classes(by_class),
        "comparisons": comparisons,
    }


def _paired(
    mine: np.ndarray,
    theirs: Sequence[CourseMeasures],
    config: AppConfig,
    rng: np.random.Generator,
) -> dict[str, Any]:
    """The surrogate's regret minus another ranker's (per cent), with its interval."""
    other = np.array([m.regret_top1 for m in theirs])
    mean, low, high = paired_bootstrap((mine - other) * 100, config.evaluation.bootstrap, rng)
    return {
        "mean": mean,
        "low": low,
        "high": high,
        "courses": len(other),
        "verdict": verdict(low, high),
    }


def _over_classes(by_class: Mapping[str, Mapping[str, Any]]) -> dict[str, dict[str, float]]:
    """Each ranker's measures averaged over the classes (the surrogate's over its seeds'
    class means)."""
    out: dict[str, dict[str, float]] = {}
    for name in ("surrogate", *COMPARED):
        entries = [e[name] for e in by_class.values() if name in e]
        if len(entries) != len(by_class):
            continue
        out[name] = {}
        for measure in MEASURES:
            values = [
                e[measure]["mean"] if name == "surrogate" else e.get(measure) for e in entries
            ]
            if all(v is not None for v in values):
                out[name][measure] = float(np.mean(values))
        if name == "surrogate":
            seeds = np.mean([e["regret_top1"]["seeds"] for e in entries], axis=0)
            # The spread over seeds of each seed's mean over classes.
            out[name]["regret_top1_std"] = float(np.std(seeds))
    return out


def _log(config: AppConfig, figures: Mapping[str, Any], plot: Path) -> None:
    """The figures as an MLflow run of their own: ``surrogate/<class>/<ranker>/<measure>``."""
    if config.logger.name is not LoggerName.mlflow:
        return
    name = f"surrogate__{time.strftime('%Y%m%d-%H%M%S')}"
    params = {
        "simulations": str(config.surrogate.simulations),
        "model": str(config.surrogate.model),
        "seeds": str(config.surrogate.seeds),
        "checkpoint": str(figures["checkpoint"]),
    }
    tracker = MlflowTracker.start(config.logger, name, params=params, tags={"kind": "surrogate"})
    metrics: dict[str, float] = {}
    for terrain_class, entry in figures["by_class"].items():
        for ranker, values in entry.items():
            for measure, value in values.items():
                number = value["mean"] if isinstance(value, dict) else value
                metrics[f"surrogate/{terrain_class}/{ranker}/{measure}"] = float(number)
        for other, paired in figures["comparisons"][terrain_class].items():
            metrics[f"surrogate/{terrain_class}/minus_{other}/regret_top1"] = paired["mean"]
    tracker.log_metrics(metrics, step=0)
    tracker.log_artifact(plot, "surrogate")
    tracker.finish("FINISHED")
    print(f"bench surrogate: MLflow run {tracker.run_id}", file=sys.stderr)
