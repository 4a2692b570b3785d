"""Factories that turn the typed config into the objects a command needs."""

from __future__ import annotations

from designrl.config import AppConfig
from designrl.control import make_controller
from designrl.design import DesignSpace
from designrl.errors import UsageError
from designrl.sim import Evaluator


def make_design_space(config: AppConfig) -> DesignSpace:
    try:
        return DesignSpace.from_config(config.design_space)
    except ValueError as error:
        raise UsageError(str(error)) from None


def make_evaluator(config: AppConfig, space: DesignSpace) -> Evaluator:
    """An evaluator with its own PyBullet client and the configured shared controller."""
    try:
        controller = make_controller(config.controller, config.robot.leg, config.robot.wheel)
        return Evaluator(space, config.robot, config.sim, controller)
    except ValueError as error:
        raise UsageError(str(error)) from None
