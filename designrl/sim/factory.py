"""Factories that turn the typed config into the simulator's objects."""

from __future__ import annotations

from dataclasses import dataclass
from typing import Protocol

from designrl.config.schema import (
    ControllerConfig,
    DesignSpaceConfig,
    RobotConfig,
    SimConfig,
)
from designrl.errors import UsageError
from designrl.sim.controllers import load_policy, make_controller
from designrl.sim.design import DesignSpace
from designrl.sim.policy_file import PolicyFile
from designrl.sim.simulator import Simulator, pybullet


class SimulatorSections(Protocol):
    """The config sections a simulator is built from (``AppConfig`` has them all)."""

    @property
    def design_space(self) -> DesignSpaceConfig: ...

    @property
    def robot(self) -> RobotConfig: ...

    @property
    def sim(self) -> SimConfig: ...

    @property
    def controller(self) -> ControllerConfig: ...


@dataclass(frozen=True)
class SimulatorSettings:
    """Just what a rollout worker needs to build its simulator: sent to every actor, with
    a learned controller's policy read here (an actor on another node may not have the
    file)."""

    design_space: DesignSpaceConfig
    robot: RobotConfig
    sim: SimConfig
    controller: ControllerConfig
    policy: PolicyFile | None = None

    @classmethod
    def of(cls, config: SimulatorSections) -> SimulatorSettings:
        controller = config.controller
        policy = load_policy(controller) if controller.name == "learned" else None
        if controller.factory:
            # Built here once, so a plug-in that fails does so in one line, not in every
            # actor (an actor whose constructor fails is dead for good).
            make_controller(controller, config.robot.leg, config.robot.wheel)
        return cls(config.design_space, config.robot, config.sim, controller, policy)


def make_design_space(config: SimulatorSections) -> DesignSpace:
    try:
        return DesignSpace.from_config(config.design_space)
    except ValueError as error:
        raise UsageError(str(error)) from None


def make_simulator(config: SimulatorSections, space: DesignSpace, gui: bool = False) -> Simulator:
    """A simulator with its own PyBullet client (headless, or PyBullet's window with
    ``gui``) and the configured shared controller."""
    try:
        policy = config.policy if isinstance(config, SimulatorSettings) else None
        controller = make_controller(
            config.controller, config.robot.leg, config.robot.wheel, policy
        )
        mode = pybullet.GUI if gui else pybullet.DIRECT
        return Simulator(space, config.robot, config.sim, controller, connection_mode=mode)
    except ValueError as error:
        raise UsageError(str(error)) from None
