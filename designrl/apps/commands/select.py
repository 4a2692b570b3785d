"""``designrl select``: ranked designs for a terrain from a trained network, each with its
estimate and the estimate's standard deviation; ``verify=K`` simulates the K most hopeful
and ranks them first by simulated mean."""

from __future__ import annotations

import json
import time
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np

from designrl.apps.commands.common import load_terrain
from designrl.apps.commands.route import select_route
from designrl.apps.output import terrain_summary
from designrl.config.loading import load_config
from designrl.config.schema import AppConfig, Output, SelectMode
from designrl.errors import UsageError
from designrl.rl.episodes import EpisodePool, LocalPool
from designrl.rl.rollouts import PoolOnDemand, make_rollout_pool
from designrl.rl.simulation_jobs import JobCounts
from designrl.rl.uncertainty import course_step, terminal_estimates
from designrl.select.reference import checkpoint_or_reference
from designrl.select.sampling import rank_by_estimate, sampling_tree
from designrl.select.selector import TrainedSelector, check_compatible, load_selector
from designrl.select.verify import Candidate, Verified, verify
from designrl.sim.cache import close_store, open_store, simulator_key
from designrl.sim.factory import make_design_space
from designrl.sim.simulator import SimulationResult
from designrl.sim.terrain import HeightMap, observation_grid

MAX_SAMPLES = 100_000
# Verification runs in this process up to this many trials; beyond, on the actor pool
# (starting Ray costs a few seconds, about what a core simulates in 40 trials).
IN_PROCESS_TRIALS = 48


@dataclass(frozen=True)
class Row:
    """One line of the answer."""

    design: str
    estimate: float
    std: float | None
    count: int
    simulated: SimulationResult | None = None


def _verify(
    config: AppConfig,
    candidates: list[Candidate],
    height_map: HeightMap,
    counts: JobCounts,
) -> list[Verified]:
    trials = config.evaluation.truth_trials
    store = open_store(
        config.evaluation.cache, config.evaluation.store_path().resolve(), "evaluation.cache_path"
    )
    pool: EpisodePool = (
        LocalPool(config)
        if config.verify * trials <= IN_PROCESS_TRIALS
        else PoolOnDemand(lambda: make_rollout_pool(config, config.verify)[0])
    )
    try:
        return verify(
            candidates,
            config.verify,
            pool,
            store,
            simulator_key(config),
            config.terrain,
            height_map,
            trials,
            config.seed,
            ship_map=bool(config.terrain.file),
            counts=counts,
        )
    finally:
        pool.close()
        close_store(store)


def _rows(
    config: AppConfig, selector: TrainedSelector, height_map: HeightMap
) -> tuple[list[Row], int, dict[str, Any] | None]:
    """The answer's rows, the invalid samples, and what verification cost (None without)."""
    space = selector.space
    grid = observation_grid(height_map, config.terrain.observation)
    if config.mode is SelectMode.sample:
        ranked, invalid = sampling_tree(
            selector.network, space, grid, config.samples, rng=np.random.default_rng(config.seed)
        )
    else:
        ranked, invalid = rank_by_estimate(selector.network, space, grid), 0
    both = {str(d): pair for d, pair in terminal_estimates(selector.network, space, grid).items()}
    step = course_step(grid)
    rows = [
        Row(str(r.design), r.estimate, selector.std(both[str(r.design)][1], step), r.count)
        for r in ranked
    ]
    if not config.verify:
        return rows[: config.k], invalid, None
    # Every valid design can be verified, sampled or not: its estimate is its terminal Q.
    by_name = {row.design: row for row in rows}
    for design in space.valid_designs():
        name = str(design)
        if name not in by_name:
            mean, spread = both[name]
            by_name[name] = Row(name, mean, selector.std(spread, step), 0)
    candidates = [Candidate(r.design, r.estimate, r.std) for r in by_name.values()]
    counts = JobCounts()
    started = time.perf_counter()
    verified = _verify(config, candidates, height_map, counts)
    seconds = time.perf_counter() - started
    first = [
        Row(
            v.candidate.design,
            v.candidate.estimate,
            v.candidate.std,
            by_name[v.candidate.design].count,
            v.simulated,
        )
        for v in verified
    ]
    done = {row.design for row in first}
    rest = [row for row in rows if row.design not in done]
    cost = {
        "k": config.verify,
        "trials": config.evaluation.truth_trials,
        "simulated": counts.simulated,
        "cached": counts.cached,
        "seconds": round(seconds, 2),
    }
    return (first + rest)[: max(config.k, config.verify)], invalid, cost


def _design_json(row: Row) -> dict[str, Any]:
    entry: dict[str, Any] = {
        "design": row.design,
        "estimate": round(row.estimate, 4),
        "std": round(row.std, 4) if row.std is not None else None,
        "count": row.count,
    }
    if row.simulated is not None:
        d = row.simulated.distances
        entry["simulated"] = {
            "mean": round(row.simulated.mean, 4),
            "min": round(min(d), 4),
            "max": round(max(d), 4),
            "trials": len(d),
        }
    return entry


def run(overrides: Sequence[str]) -> int:
    config = load_config(overrides)
    if not 1 <= config.samples <= MAX_SAMPLES:
        raise UsageError(f"samples={config.samples}: must be between 1 and {MAX_SAMPLES}")
    space = make_design_space(config)
    valid = len(space.valid_designs())
    if not 1 <= config.k <= valid:
        raise UsageError(
            f"k={config.k}: must be between 1 and {valid}, the number of valid designs"
        )
    if not 0 <= config.verify <= valid:
        raise UsageError(
            f"verify={config.verify}: must be between 0 and {valid}, the number of valid designs"
        )
    selector = load_selector(checkpoint_or_reference(config), config.logger)
    check_compatible(selector, space, config.terrain.observation, config.controller)
    if config.route:
        return select_route(config, selector)
    height_map = load_terrain(config.terrain)
    rows, invalid, cost = _rows(config, selector, height_map)
    sampled = config.mode is SelectMode.sample
    summary = terrain_summary(config.terrain, height_map)
    if config.output is Output.json:
        print(
            json.dumps(
                {
                    "terrain": summary.to_json(),
                    "mode": str(config.mode),
                    "samples": config.samples if sampled else None,
                    "invalid_samples": invalid,
                    "designs": [_design_json(row) for row in rows],
                    "verify": cost,
                }
            )
        )
        return 0
    print(
        f"designs for {summary.label} (tallest block {summary.max_height_m:.3f} m), "
        f"{config.mode} mode, from {selector.source}"
    )
    print(
        f"{'rank':>4}  {'design':<8}{'estimate m':>11}{'± std':>7}  {'sampled':>7}"
        f"  {'simulated m (min-max)':>22}"
    )
    for rank, row in enumerate(rows, start=1):
        count = f"{row.count}/{config.samples}" if sampled else "-"
        std = f"{row.std:.2f}" if row.std is not None else "-"
        simulated = "-"
        if row.simulated is not None:
            d = row.simulated.distances
            simulated = f"{row.simulated.mean:.2f} ({min(d):.2f}-{max(d):.2f})"
        print(
            f"{rank:>4}  {row.design:<8}{row.estimate:>11.2f}{std:>7}  {count:>7}  {simulated:>22}"
        )
    if sampled:
        print(f"  {invalid} of {config.samples} samples were invalid designs (not listed)")
    if cost is not None:
        print(
            f"  verified {cost['k']} designs with {cost['trials']} trials each: "
            f"{cost['simulated']} simulated, {cost['cached']} from the cache, {cost['seconds']} s"
        )
    if selector.uncertainty is None:
        print("  this checkpoint has no calibrated uncertainty: std is not known")
    return 0
