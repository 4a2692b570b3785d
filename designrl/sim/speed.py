"""How fast this machine runs physics right now: trials of a fixed design on a fixed course,
each replayed with the same commands and no controller (bare PyBullet). Timings taken on
machines, or at moments, of different speed compare only beside it: on the same code this
machine's bare PyBullet trial took 0.126 s one session and 0.273 s the next."""

from __future__ import annotations

import statistics
import time
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from designrl.config.schema import DesignSpaceConfig, SlotConfig, TerrainConfig
from designrl.sim.control import BodyState, Controller, JointCommands
from designrl.sim.design import DesignSpace
from designrl.sim.factory import SimulatorSections, make_simulator
from designrl.sim.robot import ModuleLayout
from designrl.sim.simulator import Simulator
from designrl.sim.terrain import HeightMap, generate_height_map

# The paper's space, its all-legs design and the default course: the same workload
# whatever space or course the measured run uses.
SPEED_DESIGN = "lll"
PAPER_SPACE = DesignSpaceConfig(
    slots=[
        SlotConfig(name, [f"{name}_left", f"{name}_right"]) for name in ("front", "middle", "back")
    ]
)


class CommandRecorder:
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


def bare_replay_seconds(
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


def timed_trials(
    simulator: Simulator,
    recorder: CommandRecorder,
    design_text: str,
    height_map: HeightMap,
    repeats: int,
) -> tuple[list[float], list[float]]:
    """One warm-up trial (the course built, the robot loaded), then ``repeats`` timed trials
    of the design, each replayed bare: (trial seconds, bare PyBullet seconds). ``recorder``
    is the simulator's controller."""
    design = simulator.space.parse(design_text)
    simulator.simulate(design, height_map, 1, 0)
    trial_s: list[float] = []
    bare_s: list[float] = []
    for repeat in range(repeats):
        recorder.commands = []
        start = time.perf_counter()
        simulator.simulate(design, height_map, 1, repeat)
        trial_s.append(time.perf_counter() - start)
        bare_s.append(bare_replay_seconds(simulator, design_text, recorder.commands, repeat))
    return trial_s, bare_s


@dataclass(frozen=True)
class MachineSpeed:
    """Median seconds of one trial of ``SPEED_DESIGN`` on the default course, through the
    simulator (``trial_s``) and bare PyBullet (``bare_pybullet_s``), over ``repeats``."""

    trial_s: float
    bare_pybullet_s: float
    repeats: int


def measure_machine_speed(config: SimulatorSections, repeats: int = 3) -> MachineSpeed:
    """About ``2 x repeats + 1`` trials in this process (2 s at 0.3 s a trial), under the
    physics and controller settings of ``config``."""
    space = DesignSpace.from_config(PAPER_SPACE)
    height_map = generate_height_map(TerrainConfig())
    with make_simulator(config, space) as simulator:
        recorder = CommandRecorder(simulator.controller)
        simulator.controller = recorder
        trial_s, bare_s = timed_trials(simulator, recorder, SPEED_DESIGN, height_map, repeats)
    return MachineSpeed(
        round(statistics.median(trial_s), 4), round(statistics.median(bare_s), 4), repeats
    )
