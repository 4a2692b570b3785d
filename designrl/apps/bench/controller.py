"""``designrl bench controller``: the learned controller against the scripted gait, design by
design, on the held-out courses of ``evaluate`` (the same courses, trial seeds and trial
count, so the scripted side is ``evaluate``'s own ground truth, shared through the cache).

Per class and design: mean distance, spread over perturbed starts, and failures (flipped,
off course). Overall: the learned mean over the scripted, the worst design's ratio, the
physics trend (wheels best near flat, legs best on tall blocks) under each controller, and
how much the ranking changes between them (Spearman and top-1 agreement per course) beside
how much it changes between two seed sets of the scripted gait alone (the noise floor).
"""

from __future__ import annotations

import dataclasses
import json
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np
from tqdm import tqdm

from designrl.apps.evaluation_run import held_out_courses
from designrl.config.schema import AppConfig
from designrl.evaluate.measures import spearman
from designrl.evaluate.plots import save_controller_plot
from designrl.evaluate.report import write_text_atomically
from designrl.rl.rollouts import PoolOnDemand, make_rollout_pool
from designrl.rl.simulation_jobs import JobCounts, SimulationJob, simulate_jobs, truth_seed
from designrl.sim.cache import close_store, open_store, simulator_key
from designrl.sim.controllers import load_policy, policy_path
from designrl.sim.factory import make_design_space
from designrl.sim.policy_file import gait_constants
from designrl.sim.simulator import FAIL_FLIPPED, FAIL_OFF_COURSE, SimulationResult
from designrl.sim.terrain import generate_height_map

SCRIPTED, LEARNED, REPLICA = "scripted", "learned", "scripted_replica"
# A trial this close to the course's far edge reached it (the robot starts near x = 0, give
# or take its perturbed start): its distance is the course's, not its own.
END_TOLERANCE_M = 0.5


def _simulate(
    config: AppConfig, jobs: list[SimulationJob], label: str, counts: JobCounts
) -> list[SimulationResult]:
    settings = config.evaluation
    store = open_store(settings.cache, settings.store_path().resolve(), "evaluation.cache_path")
    pool = PoolOnDemand(lambda: make_rollout_pool(config)[0])
    bar = tqdm(total=len(jobs), desc=f"simulating ({label})", unit="eval", mininterval=1.0)
    try:
        return simulate_jobs(
            pool, store, simulator_key(config), jobs, settings.truth_trials, bar.update, counts
        )
    finally:
        bar.close()
        pool.close()
        close_store(store)


def _design_row(results: Sequence[SimulationResult], course_end: float) -> dict[str, float]:
    trials = [t for r in results for t in r.trials]
    reached = sum(t.distance >= course_end - END_TOLERANCE_M for t in trials)
    return {
        "mean": round(float(np.mean([r.mean for r in results])), 4),
        "spread": round(float(np.mean([np.std(r.distances) for r in results])), 4),
        "flipped": round(sum(t.failure == FAIL_FLIPPED for t in trials) / len(trials), 4),
        "off_course": round(sum(t.failure == FAIL_OFF_COURSE for t in trials) / len(trials), 4),
        "reached_end": round(reached / len(trials), 4),
    }


def _agreement(a: list[dict[str, float]], b: list[dict[str, float]]) -> dict[str, float]:
    """Per course: Spearman of the two rankings, and whether their best designs agree."""
    rhos = [spearman(list(x.values()), [y[d] for d in x]) for x, y in zip(a, b, strict=True)]
    tops = [
        max(x, key=x.__getitem__) == max(y, key=y.__getitem__) for x, y in zip(a, b, strict=True)
    ]
    return {
        "spearman": round(float(np.mean(rhos)), 3),
        "top1_agreement": round(float(np.mean(tops)), 3),
    }


def _modules(design: str, kind: str) -> int:
    return design.count(kind)


def bench_controller(config: AppConfig) -> dict[str, Any]:
    """The scripted-vs-learned table (see the module docstring), as JSON, with a plot in
    ``evaluation.output_dir``."""
    learned_controller = dataclasses.replace(config.controller, name="learned")
    policy = load_policy(learned_controller)  # refused in one line before anything runs
    scripted = dataclasses.replace(
        config, controller=dataclasses.replace(config.controller, name="scripted", checkpoint=None)
    )
    learned = dataclasses.replace(config, controller=learned_controller)
    space = make_design_space(config)
    designs = [str(d) for d in space.valid_designs()]
    settings = config.evaluation
    courses = held_out_courses(config, settings.terrains_per_class)
    maps = [generate_height_map(terrain) for _, terrain in courses]
    # How far a trial can go: to the map's far edge, where the simulator ends a trial.
    course_end = min(height_map.x_range[1] for height_map in maps)

    def jobs(seed_set: int) -> list[SimulationJob]:
        return [
            SimulationJob(
                terrain, height_map, design, truth_seed(config.seed, terrain.seed, seed_set)
            )
            for (_, terrain), height_map in zip(courses, maps, strict=True)
            for design in designs
        ]

    counts = {name: JobCounts() for name in (SCRIPTED, LEARNED)}
    # Both seed sets of the scripted gait on one pool (its truth and its replica).
    both = _simulate(scripted, jobs(0) + jobs(1), SCRIPTED, counts[SCRIPTED])
    results = {
        SCRIPTED: both[: len(both) // 2],
        REPLICA: both[len(both) // 2 :],
        LEARNED: _simulate(learned, jobs(0), LEARNED, counts[LEARNED]),
    }
    n = len(designs)
    # Per controller, per course: design -> mean distance.
    means = {
        name: [
            {d: r.mean for d, r in zip(designs, rs[i * n : (i + 1) * n], strict=True)}
            for i in range(len(courses))
        ]
        for name, rs in results.items()
    }
    table: dict[str, dict[str, dict[str, Any]]] = {}
    agreement: dict[str, dict[str, dict[str, float]]] = {}
    trend: dict[str, dict[str, str]] = {SCRIPTED: {}, LEARNED: {}}
    for terrain_class in settings.classes:
        rows = [i for i, (c, _) in enumerate(courses) if c == terrain_class]
        table[terrain_class] = {}
        for j, design in enumerate(designs):
            table[terrain_class][design] = {
                name: _design_row([results[name][i * n + j] for i in rows], course_end)
                for name in (SCRIPTED, LEARNED)
            }
            row = table[terrain_class][design]
            row["ratio"] = round(row[LEARNED]["mean"] / max(row[SCRIPTED]["mean"], 1e-9), 3)
        for name in (SCRIPTED, LEARNED):
            best = max(designs, key=lambda d: table[terrain_class][d][name]["mean"])
            trend[name][terrain_class] = best
        agreement[terrain_class] = {
            "learned_vs_scripted": _agreement(
                [means[SCRIPTED][i] for i in rows], [means[LEARNED][i] for i in rows]
            ),
            "noise_floor": _agreement(
                [means[SCRIPTED][i] for i in rows], [means[REPLICA][i] for i in rows]
            ),
        }
    grand = {
        name: float(np.mean([table[c][d][name]["mean"] for c in settings.classes for d in designs]))
        for name in (SCRIPTED, LEARNED)
    }
    per_design = {
        d: float(np.mean([table[c][d][LEARNED]["mean"] for c in settings.classes]))
        / max(float(np.mean([table[c][d][SCRIPTED]["mean"] for c in settings.classes])), 1e-9)
        for d in designs
    }
    worst = min(per_design, key=per_design.__getitem__)
    low, high = settings.classes[0], settings.classes[-1]

    def trend_kept(name: str) -> bool:
        near_flat, tall = trend[name][low], trend[name][high]
        return _modules(near_flat, "w") > _modules(near_flat, "l") and _modules(
            tall, "l"
        ) > _modules(tall, "w")

    output = Path(settings.output_dir)
    output.mkdir(parents=True, exist_ok=True)
    plot = output / "controller_comparison.png"
    save_controller_plot(table, designs, plot, course_end)
    figures = {
        "policy": {
            "path": str(policy_path(learned_controller)),
            "sha256": policy.sha256,
            "provenance": policy.provenance,
        },
        # The policy corrects the gait in its file; compared with this config's gait.
        "gait_matches_config": gait_constants(policy.base) == gait_constants(config.controller),
        "courses_per_class": settings.terrains_per_class,
        "trials": settings.truth_trials,
        "mean_distance": {k: round(v, 4) for k, v in grand.items()},
        "ratio": round(grand[LEARNED] / max(grand[SCRIPTED], 1e-9), 3),
        "target_ratio": 1.1,
        "per_design_ratio": {d: round(r, 3) for d, r in per_design.items()},
        "worst_design": {
            "design": worst,
            "ratio": round(per_design[worst], 3),
            "target_at_least": 0.95,
        },
        "best_design": trend,
        "trend_kept": {name: trend_kept(name) for name in (SCRIPTED, LEARNED)},
        # Trials that reached the course's far edge: there the distance saturates, and the
        # designs that reach it tie whatever their speed.
        "course_end_m": course_end,
        "reached_end": {
            name: {
                c: round(float(np.mean([table[c][d][name]["reached_end"] for d in designs])), 4)
                for c in settings.classes
            }
            for name in (SCRIPTED, LEARNED)
        },
        "ranking_change": agreement,
        "table": table,
        "simulated": {k: dataclasses.asdict(v) for k, v in counts.items()},
        "plot": str(plot),
    }
    write_text_atomically(output / "controller_comparison.json", json.dumps(figures, indent=2))
    return figures
