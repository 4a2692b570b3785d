"""Exhaustive simulation: every design of a list on one terrain, ranked by mean distance."""

from __future__ import annotations

from collections.abc import Sequence

from tqdm import tqdm

from designrl.sim.design import Design
from designrl.sim.simulator import SimulationResult, Simulator
from designrl.sim.terrain import HeightMap


def rank_by_simulation(
    simulator: Simulator,
    designs: Sequence[Design],
    height_map: HeightMap,
    trials: int,
    seed: int,
    progress: bool = False,
) -> list[SimulationResult]:
    """Simulate each design (same trial seed for all, so they face the same perturbations)
    and return the results best first; ties keep the input order."""
    results = []
    bar = tqdm(designs, desc="simulating designs", unit="design", disable=not progress, leave=False)
    for design in bar:
        bar.set_postfix_str(str(design))
        results.append(simulator.simulate(design, height_map, trials, seed))
    return best_first(results)


def best_first(results: Sequence[SimulationResult]) -> list[SimulationResult]:
    """Results by mean distance, best first; ties keep their order."""
    return sorted(results, key=lambda r: -r.mean)
