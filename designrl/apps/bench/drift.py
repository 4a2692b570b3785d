"""``designrl bench drift``: whether lopsided designs drive straight on flat ground.

With left and right chosen independently, a design may carry legs on one side and wheels on
the other; the two sides then push at different speeds and the body turns. The controller's
heading control steers it back toward the course's centre line. For the most lopsided
designs of the space (one module type down each whole side) and for the one-type designs
they are made of, this measures the distance, the lateral offset at the end of each trial
and the largest offset during it, and plots the paths.
"""

from __future__ import annotations

import dataclasses
import itertools
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
from tqdm import tqdm

from designrl.config.schema import AppConfig
from designrl.errors import UsageError
from designrl.evaluate.plots import save_drift_plot
from designrl.sim.design import LEFT_SIDE, RIGHT_SIDE, Design, DesignSpace, slot_sides
from designrl.sim.factory import make_design_space, make_simulator
from designrl.sim.simulator import Simulator
from designrl.sim.terrain import HeightMap, generate_height_map


def side_slots(config: AppConfig, space: DesignSpace) -> tuple[list[int], list[int]]:
    """The slots of the left and of the right side, front to back (refused for a space
    whose slots mount both sides at once)."""
    sides = slot_sides(space.slots, config.robot.chassis.mounts)
    left = [i for i, side in enumerate(sides) if side == LEFT_SIDE]
    right = [i for i, side in enumerate(sides) if side == RIGHT_SIDE]
    if not left or len(left) != len(right) or len(left) + len(right) != space.n_slots:
        raise UsageError(
            f"bench drift: design space {space.name!r} does not choose left and right "
            "independently (every slot one side's mounts); try design_space=asymmetric or "
            "design_space=wheel_leg_asymmetric"
        )
    return left, right


def lopsided_designs(config: AppConfig, space: DesignSpace) -> list[Design]:
    """One module type down the whole left side and another down the right, for every
    ordered pair of types, then each type on both sides (the references)."""
    left, right = side_slots(config, space)
    letters = [m for m in space.modules if m != space.empty_module]

    def design(a: str, b: str) -> Design:
        modules = [""] * space.n_slots
        for i in left:
            modules[i] = a
        for i in right:
            modules[i] = b
        return Design(tuple(modules))

    pairs = [design(a, b) for a, b in itertools.permutations(letters, 2)]
    return [*pairs, *(design(a, a) for a in letters)]


def bench_drift(config: AppConfig) -> dict[str, Any]:
    """Distance and lateral offsets per lopsided design on flat ground, with a path plot."""
    space = make_design_space(config)
    designs = lopsided_designs(config, space)
    trials = config.trials_per_design()
    # The configured course's size and floor with no blocks on it.
    flat = dataclasses.replace(config.terrain, name="flat", max_block_height=[0.0, 0.0])
    height_map = generate_height_map(flat)
    rows: dict[str, dict[str, float]] = {}
    paths: dict[str, list[tuple[float, float]]] = {}
    with make_simulator(config, space) as simulator:
        for design in tqdm(designs, desc="drift", unit="design", mininterval=1.0):
            distances, finals, peaks = [], [], []
            for trial in range(trials):
                trace = _trace(simulator, design, height_map, config.seed + trial)
                distances.append(trace.distance)
                finals.append(abs(trace.path[-1][1]))
                peaks.append(max(abs(y) for _, y in trace.path))
                paths.setdefault(str(design), trace.path)
            rows[str(design)] = {
                "distance": round(float(np.mean(distances)), 3),
                "final_offset": round(float(np.mean(finals)), 3),
                "largest_offset": round(float(np.max(peaks)), 3),
            }
    plot = (Path(config.evaluation.output_dir) / "drift_paths.png").resolve()
    save_drift_plot(paths, plot)
    return {
        "space": space.name,
        "terrain": "flat",
        "trials": trials,
        "designs": rows,
        "largest_offset": max(r["largest_offset"] for r in rows.values()),
        "plot": str(plot),
    }


@dataclass(frozen=True)
class _Trace:
    distance: float
    path: list[tuple[float, float]]  # the body's (x, y) after every control step


def _trace(simulator: Simulator, design: Design, height_map: HeightMap, seed: int) -> _Trace:
    path: list[tuple[float, float]] = []

    def record(body: int, step: int, distance: float) -> None:
        if step == 0:  # a new attempt (sim.on_failure=retry): its path alone counts
            path.clear()
        (x, y, _), _ = simulator.client.getBasePositionAndOrientation(body)
        path.append((x, y))

    result = simulator.simulate(design, height_map, 1, seed, record)
    return _Trace(result.mean, path or [(0.0, 0.0)])
