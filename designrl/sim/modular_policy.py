"""The learned shared controller: one modular policy for every design, its parameters shared
per module type (every leg the leg's, every wheel the wheel's, a wheel-leg's wheel too).

It is the scripted controller's gait (``ScriptedController``: the phase oscillator, the
heading control, the differential wheels) with learned reflexes on top. Each module's
correction is computed from its own joint state, the body's tilt and velocity, its gait
phase, the turn command, and the ground ahead of its mount; four learned scales stretch the
gait's frequency, stride, lift and wheel speed. All of it is zero at the start, so an
untrained policy drives exactly as the scripted controller does and evolution starts from a
gait that already works (a policy learned from nothing must first learn to stand; see the
README's controller section for the measurement).

Every lateral quantity is signed by the module's side, so the reflexes are mirror-symmetric:
a left leg on a left-leaning body does what a right leg does on a right-leaning one at the
same gait phase. (The gait itself runs the two sides half a cycle apart, as the scripted
gait does.) Without sensors (outside a simulation) the reflexes are silent and only the
scaled gait drives.
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from designrl.config.schema import ControllerConfig, LegConfig, WheelConfig
from designrl.sim.control import BodyState, JointCommands, ScriptedController
from designrl.sim.robot import ModuleLayout

# Ahead of each mount along the heading (m): where the module feels the ground.
GROUND_AHEAD = (0.0, 0.15, 0.3)
LEG_FEATURES = 16 + len(GROUND_AHEAD)
WHEEL_FEATURES = 9 + len(GROUND_AHEAD)
LEG_OUTPUTS = 3  # hip, shoulder, knee corrections
WHEEL_OUTPUTS = 1  # wheel speed factor
# The gait constants the policy may stretch, each by a factor exp(s), s in [-1, 1].
SCALED_GAIT = ("gait_frequency", "stride_amplitude", "lift_height", "wheel_speed")
# Largest joint correction (rad) and wheel speed change (fraction).
JOINT_CORRECTION = 0.5
WHEEL_CORRECTION = 0.5


@dataclass(frozen=True)
class PolicyShape:
    """The parameter layout: linear reflexes (``hidden`` 0) or one tanh hidden layer."""

    hidden: int = 0

    def blocks(self) -> dict[str, tuple[int, int]]:
        """Name to matrix shape, in the order the flat parameter vector holds them."""
        h = self.hidden
        if h == 0:
            layers = {
                "leg": (LEG_OUTPUTS, LEG_FEATURES),
                "wheel": (WHEEL_OUTPUTS, WHEEL_FEATURES),
            }
        else:
            layers = {
                "leg_in": (h, LEG_FEATURES),
                "leg_out": (LEG_OUTPUTS, h),
                "wheel_in": (h, WHEEL_FEATURES),
                "wheel_out": (WHEEL_OUTPUTS, h),
            }
        return {**layers, "gait_scales": (1, len(SCALED_GAIT))}

    @property
    def size(self) -> int:
        return sum(rows * columns for rows, columns in self.blocks().values())

    def unpack(self, parameters: np.ndarray) -> dict[str, np.ndarray]:
        if parameters.shape != (self.size,):
            raise ValueError(
                f"{parameters.shape[0] if parameters.ndim == 1 else parameters.shape} "
                f"parameters; a policy with hidden={self.hidden} has {self.size}"
            )
        blocks, at = {}, 0
        for name, (rows, columns) in self.blocks().items():
            blocks[name] = parameters[at : at + rows * columns].reshape(rows, columns)
            at += rows * columns
        return blocks

    def initial(self, seed: int) -> np.ndarray:
        """Parameters of a policy that drives exactly as the scripted controller: every
        output layer zero (a hidden layer's input weights random, so it has gradients)."""
        parameters = np.zeros(self.size)
        if self.hidden:
            rng = np.random.default_rng(seed)
            blocks = self.unpack(parameters)  # views into ``parameters``
            for name in ("leg_in", "wheel_in"):
                block = blocks[name]
                block[:] = rng.normal(0.0, 1.0 / math.sqrt(block.shape[1]), size=block.shape)
        return parameters


def _layer(blocks: dict[str, np.ndarray], kind: str, features: np.ndarray) -> np.ndarray:
    """Pre-squash outputs of one module type's reflexes for rows of features."""
    if kind in blocks:
        return np.asarray(features @ blocks[kind].T)
    return np.asarray(np.tanh(features @ blocks[f"{kind}_in"].T) @ blocks[f"{kind}_out"].T)


class ModularPolicy:
    """A ``Controller``: the scripted gait plus learned per-module-type reflexes."""

    def __init__(
        self,
        base: ControllerConfig,
        leg: LegConfig,
        wheel: WheelConfig,
        shape: PolicyShape,
        parameters: np.ndarray,
    ) -> None:
        self.shape = shape
        self._blocks = shape.unpack(np.asarray(parameters, dtype=float))
        scales = np.exp(np.clip(self._blocks["gait_scales"][0], -1.0, 1.0))
        gait = dataclasses.replace(
            base,
            **{
                key: getattr(base, key) * float(s)
                for key, s in zip(SCALED_GAIT, scales, strict=True)
            },
        )
        self._gait = ScriptedController(gait, leg, wheel)
        self._leg = leg
        self._modules: list[ModuleLayout] = []

    def reset(self, modules: Sequence[ModuleLayout]) -> None:
        self._gait.reset(modules)
        self._modules = list(modules)
        legs = [m for m in modules if m.kind == "leg"]
        # Every driven wheel takes the wheel's reflexes, a wheel-leg's included; a wheel-leg's
        # joints follow the gait (its ankle keeps the axle level whatever it does).
        wheels = [m for m in modules if m.velocity_joints]
        # Where each leg's joints start in the position command list.
        leg_slots, at = [], 0
        for module in modules:
            if module.kind == "leg":
                leg_slots.append(at)
            at += len(module.position_joints)
        # The gait's phases cover every walking module; the reflexes take the legs'.
        walking = [m.kind for m in self._gait.walking_modules()]
        self._leg_phase_rows = np.array(
            [i for i, kind in enumerate(walking) if kind == "leg"], dtype=int
        )
        self._leg_slots = np.array(leg_slots, dtype=int)
        self._leg_side = np.array([m.side for m in legs], dtype=float)
        self._wheel_side = np.array([m.side for m in wheels], dtype=float)
        self._leg_mounts = np.array([(m.x, m.y) for m in legs], dtype=float).reshape(-1, 2)
        self._wheel_mounts = np.array([(m.x, m.y) for m in wheels], dtype=float).reshape(-1, 2)

    def nominal(self) -> JointCommands:
        return self._gait.nominal()

    def standing_height(self) -> float:
        return self._gait.standing_height()

    def _ground(self, state: BodyState, mounts: np.ndarray, foot_level: float) -> np.ndarray:
        """Ground ahead of each mount, above the feet's level (rows: mounts), scaled."""
        assert state.sensors is not None
        cos_yaw, sin_yaw = math.cos(state.yaw), math.sin(state.yaw)
        ahead = np.array(GROUND_AHEAD)
        mx = state.x + cos_yaw * mounts[:, :1] - sin_yaw * mounts[:, 1:]
        my = state.y + sin_yaw * mounts[:, :1] + cos_yaw * mounts[:, 1:]
        heights = state.sensors.ground_heights(mx + cos_yaw * ahead, my + sin_yaw * ahead)
        return np.clip(4.0 * (heights - foot_level), -2.0, 2.0)

    def act(self, state: BodyState) -> JointCommands:
        commands = self._gait.act(state)
        if state.sensors is None or not self._modules:
            return commands
        motion = state.sensors.body_motion()
        joints = state.sensors.joints()
        turn = self._gait.turn_command(state)
        foot_level = motion.z - self._gait.standing_height()
        positions = np.array(commands.positions)
        velocities = np.array(commands.velocities)
        body = (motion.pitch, motion.forward_speed)
        signed = np.array((turn, motion.roll, motion.lateral_speed, motion.yaw_rate))
        if len(self._leg_slots):
            side = self._leg_side[:, None]
            phases = np.array(self._gait.leg_phases(state.time))[self._leg_phase_rows]
            phase = 2 * math.pi * phases[:, None]
            slots = self._leg_slots[:, None] + np.arange(3)
            angles, rates = joints.positions[slots], 0.1 * joints.velocities[slots]
            features = np.hstack(
                [
                    np.sin(phase),
                    np.cos(phase),
                    side * signed,
                    np.broadcast_to(body, (len(side), 2)),
                    self._leg_mounts[:, :1] / 0.2,
                    side * angles[:, :1],
                    angles[:, 1:],
                    side * rates[:, :1],
                    rates[:, 1:],
                    self._ground(state, self._leg_mounts, foot_level),
                    np.ones((len(side), 1)),
                ]
            )
            correction = JOINT_CORRECTION * np.tanh(_layer(self._blocks, "leg", features))
            correction[:, :1] *= side  # a hip's yaw mirrors with its side
            targets = positions[slots] + correction
            limit = self._leg.hip_limit
            targets[:, 0] = np.clip(targets[:, 0], -limit, limit)
            positions[slots] = targets
        if len(self._wheel_side):
            side = self._wheel_side[:, None]
            features = np.hstack(
                [
                    side * signed,
                    np.broadcast_to(body, (len(side), 2)),
                    self._wheel_mounts[:, :1] / 0.2,
                    joints.wheel_speeds[:, None] / 20.0,
                    self._ground(state, self._wheel_mounts, foot_level),
                    np.ones((len(side), 1)),
                ]
            )
            factor = 1.0 + WHEEL_CORRECTION * np.tanh(_layer(self._blocks, "wheel", features))
            velocities = velocities * factor[:, 0]
        return JointCommands(positions.tolist(), velocities.tolist())
