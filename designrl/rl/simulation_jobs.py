"""(course, design, seed) simulations on an episode pool, answered from a result store where
it holds them: the one way ``evaluate``, ``select verify`` and the benchmarks simulate many
designs, so a result simulated once is never simulated again.

Trial seeds of a ground truth come from ``truth_seed``: one seed per (course, seed set),
shared by every design on that course (they face the same perturbed starts), and
independent between seed sets (the simulator measured against itself).
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import dataclass

import numpy as np

from designrl.config.schema import TerrainConfig
from designrl.rl.episodes import EpisodeKind, EpisodePool, EpisodeRequest
from designrl.sim.cache import CacheKey, ResultStore
from designrl.sim.simulator import SimulationResult
from designrl.sim.terrain import HeightMap


def truth_seed(run_seed: int, course_seed: int, seed_set: int) -> int:
    """Trial seed of seed set ``seed_set`` (0: the truth, 1: its independent replica) on the
    course with seed ``course_seed``."""
    return int(
        np.random.SeedSequence([run_seed, 2**31 + 11, course_seed, seed_set]).generate_state(1)[0]
    )


@dataclass(frozen=True)
class SimulationJob:
    """Simulate ``design`` on a course with trial seed ``seed``.

    ``terrain`` rebuilds a generated course on the actor; ``height_map`` is the course
    itself (its key names it in the store) and is shipped only when ``ship_map`` is set (a
    file's map, which an actor on another machine cannot read)."""

    terrain: TerrainConfig
    height_map: HeightMap
    design: str
    seed: int
    ship_map: bool = False


@dataclass
class JobCounts:
    """How the jobs of one call were answered."""

    cached: int = 0
    simulated: int = 0
    trials_simulated: int = 0
    sim_seconds: float = 0.0


def simulate_jobs(
    pool: EpisodePool,
    store: ResultStore,
    simulator: str,
    jobs: Sequence[SimulationJob],
    trials: int,
    progress: Callable[[int], None] | None = None,
    counts: JobCounts | None = None,
) -> list[SimulationResult]:
    """Every job's ``trials`` trials, in job order: from the store when it holds them, else
    simulated on the pool and stored as they arrive. ``simulator`` is
    ``designrl.sim.cache.simulator_key`` of the config the pool's actors were built from."""
    counts = counts if counts is not None else JobCounts()
    keys = [CacheKey(simulator, job.height_map.key(), job.design, job.seed) for job in jobs]
    results: dict[int, SimulationResult] = {}
    # A job repeated in the list (same key) is simulated once.
    first_of: dict[CacheKey, int] = {}
    waiting: dict[int, list[int]] = {}
    for index, (job, key) in enumerate(zip(jobs, keys, strict=True)):
        cached = store.get(key, trials)
        if cached is not None:
            results[index] = cached
            counts.cached += 1
            if progress:
                progress(1)
            continue
        if key in first_of:
            waiting[first_of[key]].append(index)
            continue
        first_of[key] = index
        waiting[index] = []
        pool.submit(
            EpisodeRequest(
                index,
                job.design,
                job.terrain,
                trials,
                job.seed,
                EpisodeKind.EVALUATION,
                height_map=job.height_map if job.ship_map else None,
            )
        )
    while len(results) < len(jobs):
        arrived = pool.wait(timeout=30)
        stored = []
        for episode in arrived:
            result = episode.simulation()
            stored.append((keys[episode.episode_id], result))
            counts.simulated += 1
            counts.trials_simulated += len(result.trials)
            counts.sim_seconds += episode.sim_seconds
            for index in (episode.episode_id, *waiting[episode.episode_id]):
                results[index] = result
                if progress:
                    progress(1)
        store.put_many(stored)
    return [results[i] for i in range(len(jobs))]
