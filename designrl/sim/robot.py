"""Design -> URDF text for the modular kit, and the joint layout the controller drives.

Collision geometry is primitives only (boxes, cylinders, spheres), so nothing needs meshes.
Output is deterministic: the same design and robot config always give the same bytes, which
is what lets ``urdf/`` be checked against the generator in a test.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path

from designrl.config.schema import LegConfig, RobotConfig, WheelConfig
from designrl.sim.design import Design, DesignSpace

# A wheel's drive joint is named <mount> + this; the simulator drives it by speed.
DRIVE_SUFFIX = "_wheel_drive"
# The edge of the cube that stands for a wheel-leg's ankle actuator (m), as wide as the
# wheel module's arm.
WHEEL_LEG_ACTUATOR = 0.05


@dataclass(frozen=True)
class ModuleLayout:
    """One module on one mount, as the controller sees it.

    Attributes:
        mount: chassis mount name.
        kind: ``leg``, ``wheel`` or ``wheel_leg``.
        side: +1 on the left (y > 0), -1 on the right.
        yaw: outward direction of the mount (rad from +x).
        x: mount position along the body (m), used to order legs front to back.
        joints: joint names, proximal first (leg: hip, shoulder, knee; wheel: pitch, drive;
            wheel_leg: hip, shoulder, knee, ankle, drive).
        y: mount position across the body (m; left positive).
    """

    mount: str
    kind: str
    side: int
    yaw: float
    x: float
    joints: tuple[str, ...]
    y: float = 0.0

    @property
    def position_joints(self) -> tuple[str, ...]:
        """Joints held at a target angle (every joint but a wheel drive)."""
        return tuple(n for n in self.joints if not n.endswith(DRIVE_SUFFIX))

    @property
    def velocity_joints(self) -> tuple[str, ...]:
        """The wheel drive, driven at a target speed (none on a leg)."""
        return tuple(n for n in self.joints if n.endswith(DRIVE_SUFFIX))


@dataclass(frozen=True)
class RobotDescription:
    """Everything needed to load and drive one design."""

    design: Design
    urdf: str
    modules: tuple[ModuleLayout, ...]

    @property
    def joint_names(self) -> tuple[str, ...]:
        return tuple(name for module in self.modules for name in module.joints)

    @property
    def position_joints(self) -> tuple[str, ...]:
        """Joints held at a target angle, in module order (every joint but wheel drives)."""
        return tuple(n for module in self.modules for n in module.position_joints)

    @property
    def velocity_joints(self) -> tuple[str, ...]:
        """Wheel drives, driven at a target speed, in module order."""
        return tuple(n for module in self.modules for n in module.velocity_joints)


def _f(value: float) -> str:
    """Fixed formatting keeps the URDF byte-identical across runs and platforms."""
    text = f"{value:.6f}".rstrip("0").rstrip(".")
    return "0" if text in ("-0", "") else text


def _vec(*values: float) -> str:
    return " ".join(_f(v) for v in values)


def _box_inertia(mass: float, sx: float, sy: float, sz: float) -> tuple[float, float, float]:
    return (
        mass * (sy * sy + sz * sz) / 12,
        mass * (sx * sx + sz * sz) / 12,
        mass * (sx * sx + sy * sy) / 12,
    )


def _link(
    name: str,
    mass: float,
    inertia: tuple[float, float, float],
    shapes: list[tuple[str, str, str]],
    com: tuple[float, float, float] = (0.0, 0.0, 0.0),
) -> str:
    """A link with one inertial block and (geometry, origin xyz, origin rpy) shapes."""
    lines = [f'  <link name="{name}">']
    lines.append("    <inertial>")
    lines.append(f'      <origin xyz="{_vec(*com)}" rpy="0 0 0"/>')
    lines.append(f'      <mass value="{_f(mass)}"/>')
    ixx, iyy, izz = inertia
    lines.append(
        f'      <inertia ixx="{_f(ixx)}" ixy="0" ixz="0" iyy="{_f(iyy)}" iyz="0" izz="{_f(izz)}"/>'
    )
    lines.append("    </inertial>")
    for tag in ("visual", "collision"):
        for geometry, xyz, rpy in shapes:
            lines.append(f"    <{tag}>")
            lines.append(f'      <origin xyz="{xyz}" rpy="{rpy}"/>')
            lines.append(f"      <geometry>{geometry}</geometry>")
            lines.append(f"    </{tag}>")
    lines.append("  </link>")
    return "\n".join(lines)


def _joint(
    name: str,
    kind: str,
    parent: str,
    child: str,
    xyz: str,
    rpy: str = "0 0 0",
    axis: str = "0 0 1",
    limit: tuple[float, float, float, float] | None = None,
) -> str:
    lines = [f'  <joint name="{name}" type="{kind}">']
    lines.append(f'    <parent link="{parent}"/>')
    lines.append(f'    <child link="{child}"/>')
    lines.append(f'    <origin xyz="{xyz}" rpy="{rpy}"/>')
    if kind != "fixed":
        lines.append(f'    <axis xyz="{axis}"/>')
    if limit is not None:
        lower, upper, effort, velocity = limit
        lines.append(
            f'    <limit lower="{_f(lower)}" upper="{_f(upper)}" effort="{_f(effort)}" '
            f'velocity="{_f(velocity)}"/>'
        )
    lines.append("  </joint>")
    return "\n".join(lines)


def _leg(
    mount: str, x: float, y: float, yaw: float, leg: LegConfig, foot: bool = True
) -> tuple[list[str], tuple[str, ...]]:
    """Hip yaw at the mount, shoulder pitch after the hip actuator, knee pitch after the femur,
    and a spherical foot at the tibia's end (unless ``foot`` is false: a wheel-leg's ankle).

    Pitch axes are +y of the leg frame (x outward), so positive angles turn the link down.
    """
    w = leg.link_width
    hip, femur, tibia = f"{mount}_hip", f"{mount}_femur", f"{mount}_tibia"
    parts = [
        _joint(
            f"{mount}_hip_yaw",
            "revolute",
            "chassis",
            hip,
            _vec(x, y, 0),
            _vec(0, 0, yaw),
            "0 0 1",
            (-leg.hip_limit, leg.hip_limit, leg.hip_effort, leg.max_velocity),
        ),
        _link(
            hip,
            leg.hip_mass,
            _box_inertia(leg.hip_mass, leg.hip_offset, 0.07, w),
            [
                (
                    f'<box size="{_vec(leg.hip_offset, 0.07, w)}"/>',
                    _vec(leg.hip_offset / 2, 0, 0),
                    "0 0 0",
                )
            ],
            (leg.hip_offset / 2, 0, 0),
        ),
        _joint(
            f"{mount}_shoulder",
            "revolute",
            hip,
            femur,
            _vec(leg.hip_offset, 0, 0),
            "0 0 0",
            "0 1 0",
            (-leg.shoulder_limit, leg.shoulder_limit, leg.shoulder_effort, leg.max_velocity),
        ),
        _link(
            femur,
            leg.femur_mass,
            _box_inertia(leg.femur_mass, leg.femur_length, w, w),
            [
                (
                    f'<box size="{_vec(leg.femur_length, w, w)}"/>',
                    _vec(leg.femur_length / 2, 0, 0),
                    "0 0 0",
                )
            ],
            (leg.femur_length / 2, 0, 0),
        ),
        _joint(
            f"{mount}_knee",
            "revolute",
            femur,
            tibia,
            _vec(leg.femur_length, 0, 0),
            "0 0 0",
            "0 1 0",
            (-leg.knee_limit, leg.knee_limit, leg.knee_effort, leg.max_velocity),
        ),
        _link(
            tibia,
            leg.tibia_mass,
            _box_inertia(leg.tibia_mass, leg.tibia_length, w * 0.6, w * 0.6),
            [
                (
                    f'<box size="{_vec(leg.tibia_length - leg.foot_radius, w * 0.6, w * 0.6)}"/>',
                    _vec((leg.tibia_length - leg.foot_radius) / 2, 0, 0),
                    "0 0 0",
                ),
                *(
                    [
                        (
                            f'<sphere radius="{_f(leg.foot_radius)}"/>',
                            _vec(leg.tibia_length, 0, 0),
                            "0 0 0",
                        )
                    ]
                    if foot
                    else []
                ),
            ],
            (leg.tibia_length / 2, 0, 0),
        ),
    ]
    joints = (f"{mount}_hip_yaw", f"{mount}_shoulder", f"{mount}_knee")
    return parts, joints


def _wheel_leg(
    mount: str, x: float, y: float, yaw: float, side: int, leg: LegConfig, wheel: WheelConfig
) -> tuple[list[str], tuple[str, ...]]:
    """The leg's hip, femur and tibia, then the wheel module's pitch actuator as an ankle at
    the tibia's end, carrying the kit's wheel beside it.

    The ankle pitches about the leg's pitch axis, so holding it at minus the tibia's pitch
    keeps the axle level and pointing along the leg, outward; the wheel then rolls across
    the leg, the direction a foot sweeps in stance. Positive drive speed rolls toward +x
    when the leg points straight out to its side.
    """
    parts, joints = _leg(mount, x, y, yaw, leg, foot=False)
    tibia, ankle, disc = f"{mount}_tibia", f"{mount}_ankle", f"{mount}_wheel"
    actuator = WHEEL_LEG_ACTUATOR
    parts += [
        _joint(
            f"{mount}_ankle",
            "revolute",
            tibia,
            ankle,
            _vec(leg.tibia_length, 0, 0),
            "0 0 0",
            "0 1 0",
            (-leg.knee_limit, leg.knee_limit, wheel.pitch_effort, leg.max_velocity),
        ),
        _link(
            ankle,
            wheel.arm_mass,
            _box_inertia(wheel.arm_mass, actuator, actuator, actuator),
            [(f'<box size="{_vec(actuator, actuator, actuator)}"/>', "0 0 0", "0 0 0")],
        ),
        # Yaw -pi/2 turns the wheel frame's y (its axle, the axis the wheel's anisotropic
        # friction is set along) onto the leg's outward x.
        _joint(
            f"{mount}_wheel_drive",
            "continuous",
            ankle,
            disc,
            _vec(wheel_leg_reach(wheel), 0, 0),
            _vec(0, 0, -math.pi / 2),
            _vec(0, side, 0),
            (0.0, 0.0, wheel.drive_effort, wheel.drive_max_velocity),
        ),
        _wheel_disc(disc, wheel),
    ]
    return parts, (*joints, f"{mount}_ankle", f"{mount}_wheel_drive")


def wheel_leg_reach(wheel: WheelConfig) -> float:
    """How far outward of its ankle a wheel-leg's wheel centre sits (m): beside the
    actuator, with a few millimetres to spare."""
    return WHEEL_LEG_ACTUATOR / 2 + wheel.wheel_width / 2 + 0.005


def _wheel_disc(name: str, wheel: WheelConfig) -> str:
    """The kit's wheel, its axle along the link's y (the drive axis, and the axis its
    anisotropic friction is set along)."""
    r, width = wheel.wheel_radius, wheel.wheel_width
    izz = wheel.wheel_mass * r * r / 2
    ixx = wheel.wheel_mass * (3 * r * r + width * width) / 12
    # URDF cylinders run along z; roll pi/2 turns the axle onto y.
    return _link(
        name,
        wheel.wheel_mass,
        (ixx, izz, ixx),
        [(f'<cylinder radius="{_f(r)}" length="{_f(width)}"/>', "0 0 0", _vec(math.pi / 2, 0, 0))],
    )


def _wheel(
    mount: str, x: float, y: float, yaw: float, side: int, wheel: WheelConfig
) -> tuple[list[str], tuple[str, ...]]:
    """Pitch joint (axis: body y) just outside the mount holding a downward arm; the wheel
    drive at the arm's end, axle along body y, so positive drive speed rolls toward +x."""
    arm, disc = f"{mount}_wheel_arm", f"{mount}_wheel"
    px = x + wheel.mount_offset * math.cos(yaw)
    py = y + wheel.mount_offset * math.sin(yaw)
    parts = [
        _joint(
            f"{mount}_wheel_pitch",
            "revolute",
            "chassis",
            arm,
            _vec(px, py, 0),
            "0 0 0",
            "0 1 0",
            (-wheel.pitch_limit, wheel.pitch_limit, wheel.pitch_effort, 9.0),
        ),
        _link(
            arm,
            wheel.arm_mass,
            _box_inertia(wheel.arm_mass, 0.05, 0.05, wheel.arm_length),
            [
                (
                    f'<box size="{_vec(0.05, 0.05, wheel.arm_length)}"/>',
                    _vec(0, 0, -wheel.arm_length / 2),
                    "0 0 0",
                )
            ],
            (0, 0, -wheel.arm_length / 2),
        ),
        _joint(
            f"{mount}_wheel_drive",
            "continuous",
            arm,
            disc,
            _vec(0, side * wheel.lateral_offset, -wheel.arm_length),
            "0 0 0",
            "0 1 0",
            (0.0, 0.0, wheel.drive_effort, wheel.drive_max_velocity),
        ),
        _wheel_disc(disc, wheel),
    ]
    return parts, (f"{mount}_wheel_pitch", f"{mount}_wheel_drive")


def describe_robot(design: Design, space: DesignSpace, config: RobotConfig) -> RobotDescription:
    """The URDF text and joint layout of one design."""
    chassis = config.chassis
    kinds = space.mount_kinds(design)
    unknown = sorted(set(kinds) - set(chassis.mounts))
    if unknown:
        raise ValueError(f"design space names mounts {unknown} that robot.chassis lacks")
    sx, sy, sz = chassis.size
    parts = [
        f'<?xml version="1.0"?>\n<robot name="designrl_{design}">',
        _link(
            "chassis",
            chassis.mass,
            _box_inertia(chassis.mass, sx, sy, sz),
            [(f'<box size="{_vec(sx, sy, sz)}"/>', "0 0 0", "0 0 0")],
        ),
    ]
    modules: list[ModuleLayout] = []
    # Mounts in config order so the joint order (and the URDF bytes) never depend on dict hashing.
    for mount, spec in chassis.mounts.items():
        kind = kinds.get(mount)
        if kind is None:
            continue
        yaw = math.radians(spec.yaw_deg)
        side = 1 if spec.y > 0 else -1
        if kind == "leg":
            text, joints = _leg(mount, spec.x, spec.y, yaw, config.leg)
        elif kind == "wheel_leg":
            text, joints = _wheel_leg(mount, spec.x, spec.y, yaw, side, config.leg, config.wheel)
        else:
            text, joints = _wheel(mount, spec.x, spec.y, yaw, side, config.wheel)
        parts.extend(text)
        modules.append(ModuleLayout(mount, kind, side, yaw, spec.x, joints, spec.y))
    parts.append("</robot>\n")
    return RobotDescription(design, "\n".join(parts), tuple(modules))


def write_urdfs(space: DesignSpace, config: RobotConfig, directory: Path) -> list[Path]:
    """Write the URDF of every valid design into ``directory`` (the only place written)."""
    directory.mkdir(parents=True, exist_ok=True)
    paths = []
    for design in space.valid_designs():
        path = directory / f"{design}.urdf"
        path.write_text(describe_robot(design, space, config).urdf)
        paths.append(path)
    return paths
