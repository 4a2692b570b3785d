"""``designrl bench truth``: how many trials a ground truth needs. The simulator against
itself: on the held-out courses of ``designrl evaluate`` (the same courses and the same two
trial-seed sets, so the results warm its cache), every valid design is simulated with
``evaluation.truth_trials`` trials in each seed set; for every candidate count T up to that,
the first T trials of one set rank the designs and the first T of the other judge them.
Beside each T, the same judge scores the ranking by all of the other set's trials: near what
a selector that knew every design's mean would score against a T-trial truth, so it shows
how low any selector's regret can go when measured against that truth.

A trial draws its perturbations from one generator in order, so the first T trials of a
longer run are exactly a T-trial run: one simulation answers every candidate.
"""

from __future__ import annotations

import time
from typing import Any

import numpy as np
from tqdm import tqdm

from designrl.apps.evaluation_run import held_out_courses
from designrl.config.schema import AppConfig, TerrainConfig
from designrl.evaluate.comparison import TOP
from designrl.evaluate.measures import overlap, regret, top_k
from designrl.rl.rollouts import make_rollout_pool
from designrl.rl.simulation_jobs import JobCounts, SimulationJob, simulate_jobs, truth_seed
from designrl.sim.cache import close_store, open_store, simulator_key
from designrl.sim.factory import make_design_space
from designrl.sim.simulator import SimulationResult
from designrl.sim.terrain import generate_height_map

CANDIDATES = (1, 3, 5, 10, 15, 20, 30, 50)
TARGET_REGRET = 0.01


def self_agreement(
    truth: list[dict[str, SimulationResult]],
    replica: list[dict[str, SimulationResult]],
    trials: int,
) -> dict[str, float]:
    """Mean top-1 regret and top-5 overlap of the replica's first ``trials`` trials judged by
    the truth's first ``trials``, over courses; the worst course's regret; and, as
    ``reachable_*``, the same judge's regret and overlap of the replica ranked by all its
    trials (at the largest count these are the self-agreement itself)."""
    regrets, overlaps, reachable, reachable_overlaps = [], [], [], []
    for a, b in zip(truth, replica, strict=True):
        judge = {d: float(np.mean(r.distances[:trials])) for d, r in a.items()}
        ranking = top_k({d: float(np.mean(r.distances[:trials])) for d, r in b.items()}, len(b))
        judge_top = top_k(judge, TOP)
        regrets.append(regret(judge, ranking[0]))
        overlaps.append(overlap(ranking[:TOP], judge_top))
        best_known = top_k({d: float(np.mean(r.distances)) for d, r in b.items()}, TOP)
        reachable.append(regret(judge, best_known[0]))
        reachable_overlaps.append(overlap(best_known, judge_top))
    return {
        "regret_top1": round(float(np.mean(regrets)), 5),
        "regret_top1_worst": round(float(np.max(regrets)), 5),
        "overlap_top5": round(float(np.mean(overlaps)), 3),
        "reachable_regret_top1": round(float(np.mean(reachable)), 5),
        "reachable_overlap_top5": round(float(np.mean(reachable_overlaps)), 3),
    }


def bench_truth(config: AppConfig) -> dict[str, Any]:
    """Self-regret and self-overlap of the simulator for each candidate trial count, per
    class, and what the default evaluation would cost at each on this machine."""
    cfg = config.evaluation
    most = cfg.truth_trials
    candidates = [t for t in CANDIDATES if t < most] + [most]
    space = make_design_space(config)
    designs = [str(d) for d in space.valid_designs()]
    courses: dict[str, list[TerrainConfig]] = {c: [] for c in cfg.classes}
    for terrain_class, terrain in held_out_courses(config, cfg.terrains_per_class):
        courses[terrain_class].append(terrain)
    store = open_store(cfg.cache, cfg.store_path().resolve(), "evaluation.cache_path")
    key = simulator_key(config)
    pool, _ = make_rollout_pool(config)
    figures: dict[str, Any] = {"classes": {}}
    try:
        for terrain_class, terrains in courses.items():
            maps = [generate_height_map(t) for t in terrains]
            jobs = [
                SimulationJob(t, m, d, truth_seed(config.seed, t.seed, seed_set))
                for seed_set in (0, 1)
                for t, m in zip(terrains, maps, strict=True)
                for d in designs
            ]
            counts = JobCounts()
            bar = tqdm(total=len(jobs), desc=f"{terrain_class}: simulating", unit="design")
            started = time.perf_counter()
            results = simulate_jobs(pool, store, key, jobs, most, bar.update, counts)
            wall = time.perf_counter() - started
            bar.close()
            n, half = len(designs), len(jobs) // 2
            truth = [dict(zip(designs, results[i : i + n], strict=True)) for i in range(0, half, n)]
            replica = [
                dict(zip(designs, results[half + i : half + i + n], strict=True))
                for i in range(0, half, n)
            ]
            figures["classes"][terrain_class] = {
                "courses": len(terrains),
                "by_trials": {str(t): self_agreement(truth, replica, t) for t in candidates},
                "simulated": counts.simulated,
                "cached": counts.cached,
                "actor_seconds_per_trial": (
                    round(counts.sim_seconds / counts.trials_simulated, 4)
                    if counts.trials_simulated
                    else None
                ),
                "wall_seconds": round(wall, 1),
            }
    finally:
        pool.close()
        close_store(store)
    per_class = figures["classes"]
    meets = [
        t
        for t in candidates
        if all(per_class[c]["by_trials"][str(t)]["regret_top1"] <= TARGET_REGRET for c in per_class)
    ]
    figures["smallest_trials_meeting_target"] = meets[0] if meets else None
    figures["target_regret_top1"] = TARGET_REGRET
    figures["trials_tried"] = candidates
    figures["designs"] = len(designs)
    figures["seed"] = config.seed
    return figures
