"""The docs' plug-in example, tested: a controller that holds its standing pose and never
moves (so every design goes about 0 m). ``controller.name=still
controller.factory=tests.plugins.still_controller:make_still``."""

from __future__ import annotations

from collections.abc import Sequence

from designrl.config.schema import ControllerConfig, LegConfig, WheelConfig
from designrl.sim.control import BodyState, Controller, JointCommands, ScriptedController
from designrl.sim.robot import ModuleLayout


class StandStill:
    """Holds the scripted gait's nominal pose; ``options.crouch`` lowers it (rad)."""

    def __init__(self, config: ControllerConfig, leg: LegConfig, wheel: WheelConfig) -> None:
        self._pose = ScriptedController(config, leg, wheel)
        self._crouch = config.options.get("crouch", 0.0)

    def reset(self, modules: Sequence[ModuleLayout]) -> None:
        self._pose.reset(modules)

    def nominal(self) -> JointCommands:
        return self._pose.nominal()

    def standing_height(self) -> float:
        return self._pose.standing_height()

    def act(self, state: BodyState) -> JointCommands:
        pose = self.nominal()
        return JointCommands([p + self._crouch for p in pose.positions], pose.velocities)


def make_still(config: ControllerConfig, leg: LegConfig, wheel: WheelConfig) -> Controller:
    return StandStill(config, leg, wheel)
