"""``designrl bench sim``: seconds per trial and the simulator's cost over bare PyBullet."""

from __future__ import annotations

import statistics
import time
from collections.abc import Sequence
from typing import Any

import numpy as np

from designrl.config.schema import AppConfig, Collision
from designrl.sim.control import BodyState, Controller, JointCommands
from designrl.sim.factory import make_design_space, make_simulator
from designrl.sim.robot import ModuleLayout
from designrl.sim.simulator import Simulator
from designrl.sim.terrain import HeightMap, make_height_map

SIM_DESIGNS = ("lll", "lwl", "wll", "www", "wnw", "lnw")


class _Recorder:
    """Wraps a controller and keeps the commands it gave, for the bare replay."""

    def __init__(self, inner: Controller) -> None:
        self.inner = inner
        self.commands: list[JointCommands] = []

    def reset(self, modules: Sequence[ModuleLayout]) -> None:
        self.inner.reset(modules)

    def nominal(self) -> JointCommands:
        return self.inner.nominal()

    def standing_height(self) -> float:
        return float(self.inner.standing_height())

    def act(self, state: BodyState) -> JointCommands:
        command = self.inner.act(state)
        self.commands.append(command)
        return command


def _bare_replay(
    simulator: Simulator, design_text: str, commands: list[JointCommands], seed: int
) -> float:
    """The physical limit: same robot, terrain, start state and commands, no controller,
    no state reads or checks; seconds for one trial."""
    space = simulator.space
    robot = simulator.load_robot(space.parse(design_text))
    client, sim = simulator.client, simulator.sim
    rng = np.random.default_rng(seed)
    start = time.perf_counter()
    simulator._reset(robot, rng)
    for command in commands:
        simulator.apply_commands(robot, command)
        for _ in range(sim.physics_substeps):
            client.stepSimulation()
    return time.perf_counter() - start


def _edge_error(simulator: Simulator, height_map: HeightMap) -> float:
    """Largest gap (m) between the collision surface and the height map at cell centres next
    to a height change: where boxes and a heightfield differ."""
    heights = height_map.heights
    edges = np.zeros_like(heights, dtype=bool)
    edges[1:, :] |= heights[1:, :] != heights[:-1, :]
    edges[:-1, :] |= heights[1:, :] != heights[:-1, :]
    ii, jj = np.nonzero(edges)
    if ii.size == 0:
        return 0.0
    pick = np.random.default_rng(0).choice(ii.size, size=min(2000, ii.size), replace=False)
    cell, (ox, oy) = height_map.cell_size, height_map.origin
    xs = ox + (ii[pick] + 0.5) * cell
    ys = oy + (jj[pick] + 0.5) * cell
    hits = simulator.client.rayTestBatch(
        [(x, y, 2.0) for x, y in zip(xs, ys, strict=True)],
        [(x, y, -2.0) for x, y in zip(xs, ys, strict=True)],
    )
    # Rays that hit the robot, not the ground, are left out.
    terrain = set(simulator.terrain_bodies)
    on_ground = np.array([h[0] in terrain for h in hits])
    measured = np.array([h[3][2] for h in hits])
    truth = heights[ii[pick], jj[pick]]
    return float(np.max(np.abs(measured - truth)[on_ground]))


def _time_collision_mode(config: AppConfig, mode: Collision, repeats: int) -> dict[str, Any]:
    config.sim.collision = mode
    space = make_design_space(config)
    height_map = make_height_map(config.terrain)
    trial_s: list[float] = []
    bare_s: list[float] = []
    with make_simulator(config, space) as simulator:
        recorder = _Recorder(simulator.controller)
        simulator.controller = recorder
        build_start = time.perf_counter()
        simulator.set_terrain(height_map)
        build_s = time.perf_counter() - build_start
        for design_text in SIM_DESIGNS:
            design = space.parse(design_text)
            simulator.simulate(design, height_map, 1, 0)  # load the robot; warm caches
            for repeat in range(repeats):
                recorder.commands = []
                start = time.perf_counter()
                simulator.simulate(design, height_map, 1, repeat)
                trial_s.append(time.perf_counter() - start)
                bare_s.append(_bare_replay(simulator, design_text, recorder.commands, repeat))
        edge_error = _edge_error(simulator, height_map)
    ratios = [t / b for t, b in zip(trial_s, bare_s, strict=True)]
    return {
        "trial_s_median": round(statistics.median(trial_s), 4),
        "bare_s_median": round(statistics.median(bare_s), 4),
        "overhead_ratio": round(statistics.median(ratios), 4),
        "terrain_build_s": round(build_s, 4),
        "edge_error_m": round(edge_error, 4),
    }


def bench_sim(config: AppConfig, repeats: int = 5) -> dict[str, Any]:
    """Seconds per 150-step trial and the simulator's cost over bare PyBullet stepping.

    One process, one core. Trials of several designs on the configured terrain (``mid`` by
    default); the ratio is the median of per-trial ratios against an exact replay of the
    same commands from the same start.
    """
    boxes = _time_collision_mode(config, Collision.boxes, repeats)
    heightfield = _time_collision_mode(config, Collision.heightfield, max(2, repeats // 2))
    return {
        "terrain": f"{config.terrain.name} seed {config.terrain.seed}",
        "designs": list(SIM_DESIGNS),
        "trials_per_design": repeats,
        "control_steps": config.sim.control_steps,
        "physics_steps_per_trial": (config.sim.control_steps + config.sim.settle_steps)
        * config.sim.physics_substeps,
        "trial_s_median": boxes["trial_s_median"],
        "overhead_ratio": boxes["overhead_ratio"],
        "targets": {"trial_s_median": 0.25, "overhead_ratio": 1.10},
        "collision": {"boxes": boxes, "heightfield": heightfield},
    }
