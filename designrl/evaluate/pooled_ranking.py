"""Exhaustive simulation on the rollout pool: every design of a list on one course, spread
over the actors (so ``designrl rank`` uses every core, or a cluster), ranked by mean distance.
The same answer as ``designrl.sim.exhaustive.rank_by_simulation`` in one process: a result
depends only on (design, course, trial seed)."""

from __future__ import annotations

from collections.abc import Sequence

from tqdm import tqdm

from designrl.config.schema import TerrainConfig
from designrl.rl.episodes import EpisodeKind, EpisodePool, EpisodeRequest
from designrl.sim.exhaustive import best_first
from designrl.sim.simulator import SimulationResult, TrialResult
from designrl.sim.terrain import HeightMap


def rank_on_pool(
    pool: EpisodePool,
    designs: Sequence[str],
    terrain: TerrainConfig,
    trials: int,
    seed: int,
    height_map: HeightMap | None = None,
    progress: bool = False,
) -> list[SimulationResult]:
    """Simulate each design on ``terrain`` (the same trial seed for all, so they face the
    same perturbations) and return the results best first; ties keep the input order.
    ``height_map`` ships a course that the actors cannot rebuild from ``terrain`` (a file)."""
    for index, design in enumerate(designs):
        pool.submit(
            EpisodeRequest(
                index, design, terrain, trials, seed, EpisodeKind.EVALUATION, height_map=height_map
            )
        )
    found: dict[int, SimulationResult] = {}
    bar = tqdm(
        total=len(designs),
        desc="simulating designs",
        unit="design",
        leave=False,
        disable=not progress,
    )
    with bar:
        while len(found) < len(designs):
            for result in pool.wait(timeout=30):
                found[result.episode_id] = SimulationResult(
                    result.design,
                    tuple(
                        TrialResult(distance, failure)
                        for distance, failure in zip(result.distances, result.failures, strict=True)
                    ),
                )
                bar.update()
    return best_first([found[i] for i in range(len(designs))])
