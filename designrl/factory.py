"""Factories that turn the typed config into the objects a command needs."""

from __future__ import annotations

from designrl.config import AppConfig
from designrl.control import make_controller
from designrl.design import DesignSpace
from designrl.errors import UsageError
from designrl.sim import Evaluator, pybullet


def make_design_space(config: AppConfig) -> DesignSpace:
    try:
        return DesignSpace.from_config(config.design_space)
    except ValueError as error:
        raise UsageError(str(error)) from None


def make_evaluator(config: AppConfig, space: DesignSpace, gui: bool = False) -> Evaluator:
    """An evaluator with its own PyBullet client (headless, or PyBullet's window with
    ``gui``) and the configured shared controller."""
    try:
        controller = make_controller(config.controller, config.robot.leg, config.robot.wheel)
        mode = pybullet.GUI if gui else pybullet.DIRECT
        return Evaluator(space, config.robot, config.sim, controller, connection_mode=mode)
    except ValueError as error:
        raise UsageError(str(error)) from None
