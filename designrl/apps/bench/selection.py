"""``designrl bench select``: selection latency for a new terrain against exhaustive
simulation of the same terrain."""

from __future__ import annotations

import statistics
import time
from typing import Any

import numpy as np
import torch

from designrl.apps.evaluation_run import held_out_courses
from designrl.config.schema import AppConfig, TerrainConfig
from designrl.evaluate.measures import regret
from designrl.rl.episodes import LocalPool
from designrl.rl.rollouts import PoolOnDemand, make_rollout_pool
from designrl.rl.simulation_jobs import SimulationJob, simulate_jobs, truth_seed
from designrl.rl.uncertainty import course_step, terminal_estimates
from designrl.select.reference import checkpoint_or_reference
from designrl.select.sampling import sampling_tree
from designrl.select.selector import TrainedSelector, check_compatible, load_selector
from designrl.select.verify import Candidate, verify
from designrl.sim.cache import NoCache, close_store, open_store, simulator_key
from designrl.sim.factory import make_design_space, make_simulator
from designrl.sim.terrain import HeightMap, generate_height_map, make_height_map, observation_grid


def bench_select(config: AppConfig, repeats: int = 200) -> dict[str, Any]:
    """Selection for one new terrain (M samples, one core) against simulating every valid
    design with the configured trials on the same terrain (one core); then ``select
    verify=K`` against exhaustive simulation over held-out courses (``verify_table``)."""
    torch.set_num_threads(1)
    source = checkpoint_or_reference(config)
    selector = load_selector(source, config.logger)
    space = make_design_space(config)
    check_compatible(selector, space, config.terrain.observation, config.controller)
    height_map = make_height_map(config.terrain)
    grid = observation_grid(height_map, config.terrain.observation)
    rng = np.random.default_rng(0)
    for _ in range(10):  # warm-up
        sampling_tree(selector.network, space, grid, config.samples, rng=rng)
    times = []
    for _ in range(repeats):
        start = time.perf_counter()
        sampling_tree(selector.network, space, grid, config.samples, rng=rng)
        times.append(time.perf_counter() - start)
    trials = config.trials_per_design()
    with make_simulator(config, space) as simulator:
        start = time.perf_counter()
        for design in space.valid_designs():
            simulator.simulate(design, height_map, trials, config.seed)
        exhaustive_s = time.perf_counter() - start
    select_ms = statistics.median(times) * 1000
    return {
        "checkpoint": selector.source,
        "terrain": f"{config.terrain.name} seed {config.terrain.seed}",
        "samples": config.samples,
        "select_ms_median": round(select_ms, 3),
        "select_ms_p90": round(float(np.percentile(times, 90)) * 1000, 3),
        "exhaustive_sim_s": round(exhaustive_s, 2),
        "designs_simulated": len(space.valid_designs()),
        "trials_per_design": trials,
        "speedup": round(exhaustive_s / (select_ms / 1000)),
        "targets": {"select_ms_median": 10, "speedup": 1000},
        # The exhaustive row's seconds are this measurement's when it ran the truth's
        # trials: simulating 1296 designs on one core again would cost another 11 minutes.
        "verify": verify_table(
            config, selector, exhaustive_s if trials == config.evaluation.truth_trials else None
        ),
    }


VERIFY_KS = (0, 1, 2, 3)


def verify_table(
    config: AppConfig, selector: TrainedSelector, exhaustive_s: float | None = None
) -> dict[str, Any]:
    """Regret and cost of ``verify=K`` for K in ``VERIFY_KS`` and of exhaustive simulation,
    over ``evaluation.terrains_per_class`` held-out courses per class of ``evaluate``.

    The judge is the ground truth (seed set 0, ``evaluation.truth_trials`` trials); the
    verifying simulations use the independent seed set 1, so exhaustive simulation's regret
    is the noise floor rather than 0 by construction. Both come through the simulation
    cache (``designrl bench truth`` and ``evaluate`` fill it). Seconds are measured apart:
    ``select verify=K`` in one process with no cache, on the first course of each class,
    exhaustive simulation on the first course of the first class only, or ``exhaustive_s``
    when given (one core simulating every valid design with the truth's trials elsewhere).
    """
    cfg = config.evaluation
    trials = cfg.truth_trials
    space = selector.space
    valid = [str(d) for d in space.valid_designs()]
    store = open_store(cfg.cache, cfg.store_path().resolve(), "evaluation.cache_path")
    key = simulator_key(config)
    pool = PoolOnDemand(lambda: make_rollout_pool(config)[0])
    ks = [*VERIFY_KS, len(valid)]
    table: dict[str, Any] = {}
    seconds: dict[int, list[float]] = {k: [] for k in ks}
    if exhaustive_s is not None:
        seconds[len(valid)].append(exhaustive_s)
    try:
        courses = held_out_courses(config, cfg.terrains_per_class)
        for terrain_class in cfg.classes:
            regrets: dict[int, list[float]] = {k: [] for k in ks}
            of_class = [terrain for name, terrain in courses if name == terrain_class]
            for index, terrain in enumerate(of_class, start=1):
                height_map = generate_height_map(terrain)
                grid = observation_grid(height_map, terrain.observation)
                both = terminal_estimates(selector.network, space, grid)
                step = course_step(grid)
                candidates = [
                    Candidate(str(d), mean, selector.std(spread, step))
                    for d, (mean, spread) in both.items()
                    if space.is_valid(d)
                ]
                truth_jobs = [
                    SimulationJob(terrain, height_map, d, truth_seed(config.seed, terrain.seed, 0))
                    for d in valid
                ]
                judged = simulate_jobs(pool, store, key, truth_jobs, trials)
                truth = {d: r.mean for d, r in zip(valid, judged, strict=True)}
                for k in ks:
                    if k == 0:
                        chosen = max(candidates, key=lambda c: c.estimate).design
                    else:
                        verified = verify(
                            candidates,
                            k,
                            pool,
                            store,
                            key,
                            terrain,
                            height_map,
                            trials,
                            config.seed,
                            seed_set=1,
                        )
                        chosen = verified[0].candidate.design
                    regrets[k].append(regret(truth, chosen))
                if index == 1:
                    for k in ks:
                        # Exhaustive simulation costs the same on every course of a
                        # space (9 core-minutes at 1296 designs): timed once.
                        if k == len(valid) and seconds[k]:
                            continue
                        seconds[k].append(
                            _verify_seconds(config, candidates, k, terrain, height_map)
                        )
            table[terrain_class] = {
                ("exhaustive" if k == len(valid) else f"verify={k}"): round(
                    float(np.mean(regrets[k])), 5
                )
                for k in ks
            }
    finally:
        pool.close()
        close_store(store)
    rows = {("exhaustive" if k == len(valid) else f"verify={k}"): k for k in ks}
    mean_regret = {name: round(float(np.mean([table[c][name] for c in table])), 5) for name in rows}
    return {
        "courses_per_class": cfg.terrains_per_class,
        "truth_trials": trials,
        "regret_top1": table,
        "regret_top1_mean": mean_regret,
        "trials_per_course": {name: k * trials for name, k in rows.items()},
        "seconds_per_course": {
            name: round(float(np.mean(seconds[k])), 2) for name, k in rows.items()
        },
        "seconds_measured_on": (
            "verify=K: the first course of each class; exhaustive: "
            + (
                f"the first course of {cfg.classes[0]} only"
                if exhaustive_s is None
                else "the latency measurement's terrain"
            )
        ),
        "cost_vs_exhaustive": {name: round(k / len(valid), 3) for name, k in rows.items()},
        "uncertainty": selector.uncertainty is not None,
        "targets": {
            "verify=3 regret above exhaustive (noise floor), points": 0.5,
            "verify=3 cost vs exhaustive": 0.3,
        },
    }


def _verify_seconds(
    config: AppConfig,
    candidates: list[Candidate],
    k: int,
    terrain: TerrainConfig,
    height_map: HeightMap,
) -> float:
    """Wall seconds of verifying ``k`` designs in this process with no cache."""
    if k == 0:
        return 0.0
    pool = LocalPool(config)
    try:
        start = time.perf_counter()
        verify(
            candidates,
            k,
            pool,
            NoCache(),
            "",
            terrain,
            height_map,
            config.evaluation.truth_trials,
            config.seed,
        )
        return time.perf_counter() - start
    finally:
        pool.close()
