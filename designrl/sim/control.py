"""The one shared controller that drives every design (the paper: "each design uses the same
controller"), behind a small interface that a learned policy can implement instead.

High level: steer toward the x-axis while heading along +x (lateral offset and yaw error give
one turn command). Mid level: turn that command into joint targets for whatever modules are
present. Legs walk an alternating gait from a phase oscillator and steer by stride length;
wheels drive and steer by differential speed; in a mixed design both run together, legs at
their gait and wheels at a surface speed matched to it, so neither drags the other. A
wheel-leg (a leg whose ankle carries a driven wheel) walks with the legs while its wheel
drives at their speed, so in stance the foot rolls forward as the leg sweeps back; it can
also roll with its leg held out to the side, or walk on a held wheel (``WHEEL_LEG_GAITS``).
Walking and driving at once goes farthest on average over flat, low and high courses
(``designrl bench wheel-leg``; docs/model.md has the table).
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Protocol

import numpy as np

from designrl.config.schema import ControllerConfig, LegConfig, WheelConfig
from designrl.sim.robot import ModuleLayout, wheel_leg_reach

# How the scripted controller drives a wheel-leg: ``roll`` (leg held out to the side, wheel
# driven), ``walk`` (with the legs' gait, wheel held still) or ``both`` (the gait, and the
# wheel driven at the legs' speed).
WHEEL_LEG_GAITS = ("roll", "walk", "both")
# A design whose two sides differ pushes harder on one and turns; the proportional heading
# control then holds it on a line beside the centre, up to a metre out (``designrl bench
# drift``). For such designs only, the lateral offset's integral also steers (rad of heading
# per metre-second), so the offset returns to zero; mirror-symmetric designs drive as before.
HEADING_INTEGRAL_GAIN = 0.3
INTEGRAL_LIMIT = 3.0  # m s: the integral's bound, so it does not wind up while turning
WHEEL_LEG_GAIT = "both"  # the farthest of the three on average: designrl bench wheel-leg


@dataclass(frozen=True)
class BodyMotion:
    """The body's tilt, height and velocity in its own heading frame."""

    roll: float
    pitch: float
    z: float
    forward_speed: float  # m/s along the heading
    lateral_speed: float  # m/s to the left of it
    yaw_rate: float  # rad/s, counter-clockwise


@dataclass(frozen=True)
class JointReadings:
    """Joint angles and rates aligned with ``RobotDescription.position_joints``, and wheel
    speeds aligned with ``velocity_joints``."""

    positions: np.ndarray
    velocities: np.ndarray
    wheel_speeds: np.ndarray


class Sensors(Protocol):
    """What a controller may read during a control step, beyond ``BodyState``. Each call
    reads the simulation as it is now; the scripted controller reads none of it, so it
    costs nothing unless a controller asks."""

    def body_motion(self) -> BodyMotion:
        """Tilt, height and velocity of the body."""

    def joints(self) -> JointReadings:
        """The robot's joint states."""

    def ground_heights(self, x: np.ndarray, y: np.ndarray) -> np.ndarray:
        """Ground height at world points (the course's floor outside the map)."""


@dataclass(frozen=True)
class BodyState:
    """What the controller observes each control step: time and the planar body pose, and
    (in a simulation) the sensors for anything more."""

    time: float
    x: float
    y: float
    yaw: float
    sensors: Sensors | None = None


@dataclass(frozen=True)
class JointCommands:
    """Targets aligned with ``RobotDescription.position_joints`` and ``velocity_joints``."""

    positions: list[float]
    velocities: list[float]


class ActuatorLimits:
    """Holds each control step's commands to the actuators' rated speeds: a position
    target moves at most ``position_steps`` (rad per control step) from the last one, a
    wheel's speed stays within ``velocity_limits``."""

    def __init__(
        self, position_steps: np.ndarray, velocity_limits: np.ndarray, start: JointCommands
    ) -> None:
        self._steps = position_steps
        self._speeds = velocity_limits
        self._targets = np.array(start.positions, dtype=float)

    def hold(self, commands: JointCommands) -> JointCommands:
        targets = np.array(commands.positions, dtype=float)
        if len(targets):
            targets = np.clip(targets, self._targets - self._steps, self._targets + self._steps)
            self._targets = targets
        speeds = np.clip(np.array(commands.velocities, dtype=float), -self._speeds, self._speeds)
        return JointCommands(targets.tolist(), speeds.tolist())


class Controller(Protocol):
    """What the simulator needs from a controller."""

    def reset(self, modules: Sequence[ModuleLayout]) -> None:
        """Prepare for a new trial of the design with these modules."""

    def nominal(self) -> JointCommands:
        """The standing pose held while a trial settles (wheels still)."""

    def standing_height(self) -> float:
        """Height of the body centre above the ground in the nominal pose."""

    def act(self, state: BodyState) -> JointCommands:
        """Joint targets for this control step."""


def wrap_angle(angle: float) -> float:
    return (angle + math.pi) % (2 * math.pi) - math.pi


def leg_ik(reach: float, depth: float, femur: float, tibia: float) -> tuple[float, float]:
    """Shoulder and knee pitch (positive = down) that put the foot ``reach`` out from the
    shoulder and ``depth`` below it, knee above the shoulder-foot line (spider posture)."""
    cos_knee = (reach * reach + depth * depth - femur * femur - tibia * tibia) / (2 * femur * tibia)
    knee = math.acos(max(-1.0, min(1.0, cos_knee)))
    shoulder = math.atan2(depth, reach) - math.atan2(
        tibia * math.sin(knee), femur + tibia * math.cos(knee)
    )
    return shoulder, knee


@dataclass(frozen=True)
class _Leg:
    side: int
    phase_offset: float
    neutral_yaw: float


def rolling_yaw(module: ModuleLayout, hip_limit: float) -> float:
    """The hip yaw that points a leg straight out to its side, where a wheel on its ankle
    rolls along the body (as near as the hip's limit allows)."""
    return max(-hip_limit, min(hip_limit, wrap_angle(module.side * math.pi / 2 - module.yaw)))


def is_lopsided(modules: Sequence[ModuleLayout]) -> bool:
    """Whether the two sides carry different modules (or the same at other places)."""

    def side(sign: int) -> list[tuple[str, float]]:
        return sorted((m.kind, round(m.x, 6)) for m in modules if m.side == sign)

    return side(1) != side(-1)


class ScriptedController:
    """Heading controller + phase-oscillator gait + differential wheels (see module docstring)."""

    def __init__(
        self,
        config: ControllerConfig,
        leg: LegConfig,
        wheel: WheelConfig,
        wheel_leg_gait: str = WHEEL_LEG_GAIT,
    ) -> None:
        if not 0.0 < config.duty_factor < 1.0:
            raise ValueError(f"controller.duty_factor={config.duty_factor} must be in (0, 1)")
        if wheel_leg_gait not in WHEEL_LEG_GAITS:
            raise ValueError(f"wheel_leg_gait={wheel_leg_gait!r}; allowed: {WHEEL_LEG_GAITS}")
        self._config = config
        self._leg = leg
        self._wheel = wheel
        self._wheel_leg_gait = wheel_leg_gait
        self._legs: list[_Leg] = []
        self._walkers: list[ModuleLayout] = []
        self._modules: list[ModuleLayout] = []
        self._rolling_yaw: dict[str, float] = {}
        self._lopsided = False
        self._offset_integral = 0.0
        self._last_time: float | None = None
        self._wheel_speed = config.wheel_speed
        self._stance = leg_ik(
            config.stance_radius, config.stance_depth, leg.femur_length, leg.tibia_length
        )
        self._wheel_leg_stance = self._wheel_leg_pose(0.0)

    def _walks(self, module: ModuleLayout) -> bool:
        return module.kind == "leg" or (
            module.kind == "wheel_leg" and self._wheel_leg_gait != "roll"
        )

    def _drives(self, module: ModuleLayout) -> bool:
        return module.kind == "wheel" or (
            module.kind == "wheel_leg" and self._wheel_leg_gait != "walk"
        )

    def _wheel_leg_pose(self, lift: float) -> tuple[float, float, float]:
        """Shoulder, knee and ankle of a wheel-leg: the wheel's centre where a foot would be
        and its bottom at the feet's depth, the ankle holding the axle level."""
        config, leg = self._config, self._leg
        shoulder, knee = leg_ik(
            config.stance_radius - wheel_leg_reach(self._wheel),
            config.stance_depth + leg.foot_radius - self._wheel.wheel_radius - lift,
            leg.femur_length,
            leg.tibia_length,
        )
        return shoulder, knee, -(shoulder + knee)

    def reset(self, modules: Sequence[ModuleLayout]) -> None:
        self._modules = list(modules)
        # Along each side legs alternate in phase front to back, and the two sides are in
        # antiphase: a tripod gait for six legs, a trot for four, whatever the mounts used.
        count = {1: 0, -1: 0}
        legs = []
        for module in sorted((m for m in modules if self._walks(m)), key=lambda m: -m.x):
            k = count[module.side]
            count[module.side] += 1
            offset = 0.5 * ((k + (0 if module.side > 0 else 1)) % 2)
            # Splay turns front and back legs toward the side so their stride runs along x.
            neutral = self._config.leg_splay * wrap_angle(module.side * math.pi / 2 - module.yaw)
            legs.append((module.mount, _Leg(module.side, offset, neutral)))
        by_mount = dict(legs)
        self._walkers = [m for m in self._modules if self._walks(m)]
        self._legs = [by_mount[m.mount] for m in self._walkers]
        self._rolling_yaw = {
            m.mount: rolling_yaw(m, self._leg.hip_limit)
            for m in self._modules
            if m.kind == "wheel_leg"
        }
        self._lopsided = is_lopsided(self._modules)
        self._offset_integral = 0.0
        self._last_time = None
        config = self._config
        self._wheel_speed = config.wheel_speed
        if self._legs:
            # The legs' stance speed: foot sweep per stance over the stance time.
            foot_radius = self._leg.hip_offset + config.stance_radius
            stance_time = config.duty_factor / config.gait_frequency
            leg_speed = 2 * config.stride_amplitude * foot_radius / stance_time
            self._wheel_speed = min(config.wheel_speed, leg_speed / self._wheel.wheel_radius)

    def walking_modules(self) -> list[ModuleLayout]:
        """The modules that walk the gait, in module order (``leg_phases`` is aligned)."""
        return list(self._walkers)

    def nominal(self) -> JointCommands:
        shoulder, knee = self._stance
        positions: list[float] = []
        velocities: list[float] = []
        legs = iter(self._legs)
        for module in self._modules:
            if module.kind == "leg":
                positions.extend((next(legs).neutral_yaw, shoulder, knee))
            elif module.kind == "wheel_leg":
                if self._walks(module):
                    hip = next(legs).neutral_yaw
                else:
                    hip = self._rolling_yaw[module.mount]
                positions.extend((hip, *self._wheel_leg_stance))
                velocities.append(0.0)
            else:
                positions.append(0.0)
                velocities.append(0.0)
        return JointCommands(positions, velocities)

    def standing_height(self) -> float:
        heights = []
        if any(m.kind in ("leg", "wheel_leg") for m in self._modules):
            # A wheel-leg's wheel stands where a foot's bottom would.
            heights.append(self._config.stance_depth + self._leg.foot_radius)
        if any(m.kind == "wheel" for m in self._modules):
            heights.append(self._wheel.arm_length + self._wheel.wheel_radius)
        return max(heights, default=0.1)

    def leg_phases(self, time: float) -> list[float]:
        """Each walking module's gait phase in [0, 1) at ``time``, in module order; a leg is
        in stance while its phase is below the duty factor."""
        cycle = time * self._config.gait_frequency
        return [(cycle + leg.phase_offset) % 1.0 for leg in self._legs]

    def turn_command(self, state: BodyState) -> float:
        """High level: -1 (hard right) .. +1 (hard left) to head along +x toward y = 0."""
        config = self._config
        offset = -config.lateral_gain * state.y - HEADING_INTEGRAL_GAIN * self._offset_integral
        desired = max(-config.max_heading, min(config.max_heading, offset))
        error = wrap_angle(desired - state.yaw)
        return max(-1.0, min(1.0, config.yaw_gain * error))

    def _stride(self, gait: _Leg, phase: float, turn: float) -> tuple[float, float]:
        """A walking module's hip yaw and foot lift (0..1) at its gait phase."""
        config, leg = self._config, self._leg
        duty = config.duty_factor
        if phase < duty:  # stance: foot sweeps from front to back on the ground
            sweep = 1.0 - 2.0 * phase / duty
            lift = 0.0
        else:  # swing: foot lifts and returns to the front
            s = (phase - duty) / (1.0 - duty)
            sweep = -1.0 + 2.0 * s
            lift = math.sin(math.pi * s)
        # A side strides longer to turn toward the other side.
        amplitude = config.stride_amplitude * max(
            0.0, 1.0 + gait.side * (-config.stride_turn_gain) * turn
        )
        # Positive hip yaw moves a left foot backward and a right foot forward.
        hip = gait.neutral_yaw - gait.side * amplitude * sweep
        return max(-leg.hip_limit, min(leg.hip_limit, hip)), lift

    def _integrate_offset(self, state: BodyState) -> None:
        if self._lopsided and self._last_time is not None:
            step = state.time - self._last_time
            self._offset_integral = max(
                -INTEGRAL_LIMIT, min(INTEGRAL_LIMIT, self._offset_integral + state.y * step)
            )
        self._last_time = state.time

    def act(self, state: BodyState) -> JointCommands:
        config, leg = self._config, self._leg
        self._integrate_offset(state)
        turn = self.turn_command(state)
        positions: list[float] = []
        velocities: list[float] = []
        legs = iter(zip(self._legs, self.leg_phases(state.time), strict=True))
        for module in self._modules:
            if self._drives(module):
                velocities.append(
                    self._wheel_speed * (1.0 - module.side * config.wheel_turn_gain * turn)
                )
            elif module.kind == "wheel_leg":
                velocities.append(0.0)  # walking on a held wheel
            if module.kind == "wheel":
                positions.append(0.0)
                continue
            if not self._walks(module):  # a rolling wheel-leg
                positions.extend((self._rolling_yaw[module.mount], *self._wheel_leg_stance))
                continue
            hip, lift = self._stride(*next(legs), turn)
            if module.kind == "wheel_leg":
                positions.extend((hip, *self._wheel_leg_pose(lift * config.lift_height)))
                continue
            shoulder, knee = leg_ik(
                config.stance_radius,
                config.stance_depth - lift * config.lift_height,
                leg.femur_length,
                leg.tibia_length,
            )
            positions.extend((hip, shoulder, knee))
        # A turn speeds the outer wheels up: past their rated speed, all wheels slow by one
        # factor, which keeps the turn's curvature (the actuator limits would clip only the
        # outer side and steer less).
        fastest = max((abs(v) for v in velocities), default=0.0)
        rated = self._wheel.drive_max_velocity
        if fastest > rated:
            velocities = [v * rated / fastest for v in velocities]
        return JointCommands(positions, velocities)
