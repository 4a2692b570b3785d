"""Typed configuration for every component (registered with Hydra in ``config.store``).

The YAML files in ``conf/`` hold the values; these dataclasses are their schema. An unknown
key, a wrong type or an option outside its enum fails while the config is composed; the
allowed range of every number is declared here with its field (``bounded``), and the rules
that tie fields together in ``cross_field_problems``; ``config.validation`` checks both
before any simulator, Ray or MLflow starts. Below the command line only these plain objects
are passed around.
"""

from __future__ import annotations

import itertools
import math
import numbers
from collections.abc import Callable
from dataclasses import dataclass, field
from enum import StrEnum
from pathlib import Path
from typing import Any

MAX_SEED = 2**63 - 1  # numpy's SeedSequence and torch.manual_seed take any of these
# The largest height grid a course may have (generated or read from a file): 4096 x 4096.
MAX_TERRAIN_CELLS = 4096 * 4096
# The most blocks a generated course may hold: Poisson-disc sampling places about one per
# square of the minimum distance, at roughly 0.1-0.5 ms each, so 100,000 take seconds; a
# 1000 m course at 5 cm spacing passed validation and took hours and gigabytes.
MAX_COURSE_BLOCKS = 100_000
BOUNDS = "bounds"


@dataclass(frozen=True)
class Bounds:
    """What a number may be, or each number of a list, and how long the list must be.

    ``ordered`` makes a list an increasing sequence (``[low, high]`` with low <= high;
    ``strict``: low < high).
    """

    ge: float | None = None
    gt: float | None = None
    le: float | None = None
    lt: float | None = None
    length: int | None = None
    ordered: bool = False
    strict: bool = False

    def describe(self) -> str:
        """``between 1 and 1000``, ``at least 1``, ``positive``, ..."""
        low = _text(self.ge) if self.ge is not None else None
        if self.gt is not None:
            low = f"{_text(self.gt)} (excluded)"
        high = _text(self.le) if self.le is not None else None
        if self.lt is not None:
            high = f"{_text(self.lt)} (excluded)"
        if low is not None and high is not None:
            return f"between {low} and {high}"
        if self.gt == 0:
            return "positive"
        if self.ge is not None:
            return f"at least {low}"
        if self.gt is not None:
            return f"above {_text(self.gt)}"
        if self.le is not None:
            return f"at most {high}"
        if self.lt is not None:
            return f"below {_text(self.lt)}"
        return "a finite number"

    def allows(self, value: float) -> bool:
        # Compared as given: an int of 400 digits has no float (OverflowError), but compares
        # with the bounds exactly.
        if isinstance(value, float) and not math.isfinite(value):
            return False
        return not (
            (self.ge is not None and value < self.ge)
            or (self.gt is not None and value <= self.gt)
            or (self.le is not None and value > self.le)
            or (self.lt is not None and value >= self.lt)
        )

    def problem(self, value: Any) -> str | None:
        """Why ``value`` is not allowed (None when it is); None itself is the type's business."""
        if value is None or isinstance(value, bool):
            return None
        if isinstance(value, list):
            if self.length is not None and len(value) != self.length:
                return f"expected {self.length} values"
            if not all(isinstance(v, numbers.Real) for v in value):
                return "each value must be a number"
            if any(not self.allows(v) for v in value):
                return f"each value must be {self.describe()}"
            pairs = list(itertools.pairwise(value))
            if self.ordered and any(b < a or (self.strict and b == a) for a, b in pairs):
                relation = "<" if self.strict else "<="
                if len(value) == 2:
                    return f"expected [low, high] with low {relation} high"
                return (
                    "expected "
                    + ("strictly increasing" if self.strict else "increasing")
                    + " values"
                )
            return None
        if isinstance(value, int | float) and not self.allows(value):
            return f"must be {self.describe()}"
        return None


def _text(number: float) -> str:
    """1 for 1.0, 0.05 for 0.05, 1000000000 for 10**9: as people write the bound."""
    if isinstance(number, int) or (float(number).is_integer() and abs(number) < 1e15):
        return str(int(number))
    return f"{number:g}"


def bounded(default: Any, **bounds: Any) -> Any:
    """A numeric field with its allowed range, e.g. ``bounded(1, ge=1)``."""
    return field(default=default, metadata={BOUNDS: Bounds(**bounds)})


def bounded_list(factory: Callable[[], list[Any]], **bounds: Any) -> Any:
    """A list-of-numbers field with its allowed values, length and order."""
    return field(default_factory=factory, metadata={BOUNDS: Bounds(**bounds)})


# Options are enums, so OmegaConf refuses any other value while composing. Member names are
# the YAML values (OmegaConf matches a string to a member by name).
class Output(StrEnum):
    """How a command prints its result."""

    table = "table"
    json = "json"


class Exploration(StrEnum):
    """How training chooses a design to try: Boltzmann over the heads' mean Q, or Thompson
    sampling (one random head per episode, followed greedily; needs ``dqn.heads`` >= 2)."""

    boltzmann = "boltzmann"
    thompson = "thompson"


class CalibrationFit(StrEnum):
    """How the uncertainty model's floors are chosen on the calibration courses:
    ``coverage``, the smallest floor under which 68.3 % of the errors lie within 1 std (a
    Gaussian's share: the error is heavier-tailed, so a likelihood fit is too wide at 1
    std); ``likelihood``, Gaussian maximum likelihood (before session 27)."""

    coverage = "coverage"
    likelihood = "likelihood"


class TerminalLoss(StrEnum):
    """The loss of the last step, whose target is a completed design's reward (its mean
    distance over trials): ``huber`` like every step, or ``squared``, a direct regression on
    that mean (Huber's linear tails pull an estimate of noisy rewards toward their median)."""

    huber = "huber"
    squared = "squared"


class SurrogateModel(StrEnum):
    """``bench surrogate``: gradient-boosted trees on the corridor profile, or the
    Q-network's architecture regressed on the same table."""

    trees = "trees"
    network = "network"


class SelectMode(StrEnum):
    """``select``: the paper's sampling tree, or every valid design by its estimate."""

    sample = "sample"
    exhaustive = "exhaustive"


class RenderFormat(StrEnum):
    """``simulate render=...``: the recording's format."""

    gif = "gif"
    mp4 = "mp4"


class Gui(StrEnum):
    """``explore``: a local web app, or PyBullet's own window."""

    browser = "browser"
    pybullet = "pybullet"


class Collision(StrEnum):
    """Terrain collision geometry."""

    boxes = "boxes"
    heightfield = "heightfield"


class FailurePolicy(StrEnum):
    """What a failed trial scores."""

    score = "score"
    retry = "retry"


class LoggerName(StrEnum):
    """Experiment tracking backend."""

    mlflow = "mlflow"
    none = "none"


class CloudStatistic(StrEnum):
    """A point cloud's cell height: its highest point, or a percentile of its points."""

    max = "max"
    percentile = "percentile"


class Landform(StrEnum):
    """A ground shape under a generated course's blocks (``terrain.landform``)."""

    hills = "hills"
    ramp = "ramp"
    steps = "steps"
    rough = "rough"


class CloudAlign(StrEnum):
    """Levelling a point cloud before gridding: none, a fitted ground plane, or ``up``."""

    none = "none"
    plane = "plane"
    up = "up"


class Direction(StrEnum):
    """Whether a sweep's metric is better high or low."""

    maximize = "maximize"
    minimize = "minimize"


@dataclass
class SlotConfig:
    """One decision of the design MDP: a slot filled by one module on one or more mounts.

    Attributes:
        name: the slot's name, used in messages (``front``).
        mounts: chassis mounts that receive the chosen module (two for a mirrored pair).
    """

    name: str = "front"
    mounts: list[str] = field(default_factory=lambda: ["front_left", "front_right"])


@dataclass
class DesignSpaceConfig:
    """Which designs exist and which of them are valid.

    Attributes:
        name: label recorded with runs and checkpoints.
        modules: one letter per module type; the action space of the design MDP, in order.
        module_kinds: letter -> physical module kind (``leg``, ``wheel``, ``wheel_leg`` or
            ``none``).
        empty_module: the letter that leaves a slot deliberately unoccupied.
        slots: slots in the order they are filled (front to back).
        required: slots that must hold a module other than ``empty_module``.
    """

    name: str = "symmetric"
    modules: list[str] = field(default_factory=lambda: ["l", "w", "n"])
    module_kinds: dict[str, str] = field(
        default_factory=lambda: {"l": "leg", "w": "wheel", "n": "none"}
    )
    empty_module: str = "n"
    slots: list[SlotConfig] = field(default_factory=list)
    required: list[str] = field(default_factory=lambda: ["front", "back"])


@dataclass
class MountConfig:
    """A port on the chassis: position in the chassis frame and the outward direction.

    Attributes:
        x, y: mount position in the chassis frame (m; x forward, y left).
        yaw_deg: direction the mounted limb points, from +x (degrees).
    """

    x: float = bounded(0.0, ge=-5, le=5)
    y: float = bounded(0.0, ge=-5, le=5)
    yaw_deg: float = bounded(0.0, ge=-360, le=360)


@dataclass
class ChassisConfig:
    """The shared hexagonal body (HEBI-based hardware: 3.4 kg with battery).

    Attributes:
        size: collision box of the body, x, y, z (m).
        mass: body mass with battery (kg).
        mounts: mount name -> its position and direction (the design space's slots name them).
    """

    size: list[float] = bounded_list(lambda: [0.30, 0.35, 0.08], length=3, gt=0, le=10)
    mass: float = bounded(3.4, gt=0, le=1000)
    mounts: dict[str, MountConfig] = field(default_factory=dict)


@dataclass
class LegConfig:
    """Three-joint leg: hip yaw, shoulder pitch, knee pitch; lengths in metres, masses in kg.

    Attributes:
        hip_offset: length of the hip link, from the hip yaw joint to the shoulder (m).
        femur_length: shoulder-to-knee length (m).
        tibia_length: knee-to-foot length (m).
        link_width: width of the leg's links (m).
        foot_radius: radius of the spherical foot (m).
        hip_mass, femur_mass, tibia_mass: link masses (kg).
        foot_friction: lateral friction of the foot.
        hip_limit, shoulder_limit, knee_limit: joint limits, +- (rad).
        hip_effort, shoulder_effort, knee_effort: joint torque limits (N m).
        max_velocity: joint velocity limit (rad/s).
    """

    hip_offset: float = bounded(0.09, gt=0, le=10)
    femur_length: float = bounded(0.25, gt=0, le=10)
    tibia_length: float = bounded(0.30, gt=0, le=10)
    link_width: float = bounded(0.05, gt=0, le=10)
    foot_radius: float = bounded(0.025, gt=0, le=10)
    hip_mass: float = bounded(0.45, gt=0, le=100)
    femur_mass: float = bounded(0.45, gt=0, le=100)
    tibia_mass: float = bounded(0.2, gt=0, le=100)
    foot_friction: float = bounded(1.2, ge=0, le=10)
    hip_limit: float = bounded(1.2, gt=0, le=7)
    shoulder_limit: float = bounded(1.8, gt=0, le=7)
    knee_limit: float = bounded(2.6, gt=0, le=7)
    hip_effort: float = bounded(15.0, gt=0, le=10000)
    shoulder_effort: float = bounded(25.0, gt=0, le=10000)
    knee_effort: float = bounded(25.0, gt=0, le=10000)
    max_velocity: float = bounded(9.0, gt=0, le=10000)


@dataclass
class WheelConfig:
    """Two-joint wheel module: a pitch joint holding the wheel arm, and the wheel drive.

    Attributes:
        mount_offset: distance from the mount, outward, to the pitch joint (m).
        arm_length: length of the downward arm from the pitch joint to the axle (m).
        lateral_offset: sideways offset of the wheel from the arm (m).
        wheel_radius, wheel_width: wheel size (m).
        arm_mass, wheel_mass: masses (kg).
        friction: the wheel's friction coefficient (PyBullet's ``lateralFriction``).
        lateral_friction_ratio: friction along the axle as a fraction of ``friction``
            (PyBullet's anisotropic friction), so the wheel slides sideways more easily.
        pitch_limit: pitch joint limit, +- (rad).
        pitch_effort: pitch joint torque limit (N m).
        drive_effort: wheel drive torque limit (N m).
        drive_max_velocity: wheel drive velocity limit (rad/s).
    """

    mount_offset: float = bounded(0.08, ge=0, le=10)
    arm_length: float = bounded(0.195, gt=0, le=10)
    lateral_offset: float = bounded(0.045, ge=-10, le=10)
    wheel_radius: float = bounded(0.06, gt=0, le=10)
    wheel_width: float = bounded(0.05, gt=0, le=10)
    arm_mass: float = bounded(0.45, gt=0, le=100)
    wheel_mass: float = bounded(0.5, gt=0, le=100)
    friction: float = bounded(1.0, ge=0, le=10)
    lateral_friction_ratio: float = bounded(0.6, ge=0, le=10)
    pitch_limit: float = bounded(1.5, gt=0, le=7)
    pitch_effort: float = bounded(60.0, gt=0, le=10000)
    drive_effort: float = bounded(9.0, gt=0, le=10000)
    drive_max_velocity: float = bounded(15.0, gt=0, le=10000)


@dataclass
class RobotConfig:
    """Dimensions, masses and limits of the modular kit.

    Attributes:
        name: kit label.
        chassis: the body and its mounts.
        leg: the leg module.
        wheel: the wheel module.
    """

    name: str = "hebi"
    chassis: ChassisConfig = field(default_factory=ChassisConfig)
    leg: LegConfig = field(default_factory=LegConfig)
    wheel: WheelConfig = field(default_factory=WheelConfig)


@dataclass
class ObservationConfig:
    """The fixed-size height grid the network sees, max-pooled from the height map.

    Attributes:
        shape: cells along x and y.
        x_range: the grid's extent along the course (m).
        y_range: the grid's extent across the course (m).
    """

    shape: list[int] = bounded_list(lambda: [50, 20], length=2, ge=4, le=1024)
    x_range: list[float] = bounded_list(
        lambda: [-1.0, 15.0], length=2, ge=-1000, le=1000, ordered=True, strict=True
    )
    y_range: list[float] = bounded_list(
        lambda: [-2.0, 2.0], length=2, ge=-1000, le=1000, ordered=True, strict=True
    )


@dataclass
class CloudConfig:
    """How a point cloud (``terrain.file`` of ``.ply``, ``.pcd``, ``.las``, ``.laz``) is
    gridded at ``terrain.file_cell_size``.

    Attributes:
        statistic: a cell's height: ``max`` of its points or their ``percentile``.
        percentile: the percentile (0-100) for ``statistic=percentile``.
        align: level the cloud first: ``plane`` fits the ground plane, ``up`` rotates the
            given up vector onto +z, ``none`` takes z as up.
        up: the cloud's up vector for ``align=up``.
        crop: ``[x0, x1, y0, y1]`` (m, after levelling) to keep, or null for all points.
        min_points: fewer points than this is refused.
    """

    # The median: on a scan of a known course (4 mm noise) the reference network's
    # estimates moved by at most 4 % from the known map's with it, 6 % with the 90th
    # percentile or the max (noise lifts the max-pooled observation).
    statistic: CloudStatistic = CloudStatistic.percentile
    percentile: float = bounded(50.0, ge=0, le=100)
    align: CloudAlign = CloudAlign.plane
    up: list[float] = bounded_list(lambda: [0.0, 0.0, 1.0], length=3, ge=-1e6, le=1e6)
    crop: list[float] | None = field(
        default=None, metadata={BOUNDS: Bounds(length=4, ge=-1e7, le=1e7)}
    )
    min_points: int = bounded(100, ge=3, le=1_000_000_000)


@dataclass
class LandformConfig:
    """Ground shapes laid under a generated course's blocks: the slopes, terraces and
    roughness of real terrain, which a block course on a flat floor lacks.

    A course has a landform with probability ``share``, of one kind drawn uniformly from
    ``kinds``, from its own random stream: with ``share`` 0 every course is exactly the
    block course it always was. The ground is shifted so that it is 0 under the start.

    Attributes:
        share: fraction of courses with a landform (0: none).
        kinds: ``hills`` (smooth random relief, features 0.5-2 m across), ``ramp`` (a slope
            up or down to a plateau and back), ``steps`` (2-4 terraces across the course),
            ``rough`` (noise at every cell, a tenth of the relief).
        relief: range of the landform's height span (m), drawn per course.
        max_slope_deg: steepest ramp.
    """

    share: float = bounded(0.0, ge=0, le=1)
    kinds: list[Landform] = field(default_factory=lambda: list(Landform))
    relief: list[float] = bounded_list(lambda: [0.05, 0.5], length=2, ge=0, le=2, ordered=True)
    max_slope_deg: float = bounded(15.0, gt=0, le=45)


@dataclass
class TerrainConfig:
    """A terrain preset (a distribution of block courses) or a height-map file.

    Ranges are ``[low, high]``; each generated course draws its maximum block height and
    minimum block distance from them with its seed, then places blocks by Poisson-disc
    sampling. With ``file`` set, the generator settings are ignored.

    Attributes:
        name: preset label.
        seed: seed of the course; the same seed gives the same height map.
        file: a height grid (``.npy``, grayscale ``.png``, text ``.txt``/``.csv``), an
            elevation model (GeoTIFF ``.tif``/``.tiff``) or a point cloud (``.ply``,
            ``.pcd``, ``.las``, ``.laz``). Elevation models and clouds are shifted so the
            ground under the start is 0.
        file_cell_size: metres per file cell (a point cloud is gridded at it; a GeoTIFF
            with a metric pixel size uses its own).
        file_height_scale: metres per unit (``.png``: metres at pixel value 255).
        file_max_holes: a cloud's cells without a point, or an elevation model's no-data
            cells: each takes the height of the nearest known cell, and a map with more
            than this fraction of them is refused.
        file_merge_tolerance: the simulator's collision boxes for a file's map merge
            neighbouring cells whose heights lie within this (m) of each other, each box
            at the middle of its cells' range (0: exact; a dense measured map then needs a
            box per cell). The default, 2.5 mm, halves a rough scan's boxes and answers as
            the exact boxes do within their own trial noise (``designrl bench sim
            terrain.file=...``).
        cloud: how a point cloud is gridded.
        length, width, x_start: course extent in metres (x from ``x_start``, y centred).
        cell_size: resolution of generated height maps.
        max_block_height: range of the course's tallest block height.
        min_block_distance: range of the Poisson-disc minimum distance between blocks.
        block_size: range of block side lengths.
        block_height_fraction: block height as a fraction of the course maximum.
        start_clearance: radius around the start kept free of blocks.
        landform: ground shapes under the blocks of some generated courses.
        observation: the network's height grid.
    """

    name: str = "mid"
    seed: int = bounded(0, ge=0, le=MAX_SEED)
    file: str | None = None
    file_cell_size: float = bounded(0.05, gt=0, le=10)
    file_height_scale: float = bounded(1.0, gt=0, le=1000)
    file_max_holes: float = bounded(0.5, ge=0, le=1)
    file_merge_tolerance: float = bounded(0.0025, ge=0, le=0.1)
    length: float = bounded(16.0, gt=0, le=1000)
    width: float = bounded(4.0, gt=0, le=1000)
    x_start: float = bounded(-1.0, ge=-1000, le=1000)
    cell_size: float = bounded(0.05, ge=0.005, le=10)
    max_block_height: list[float] = bounded_list(
        lambda: [0.07, 0.10], length=2, ge=0, le=2, ordered=True
    )
    min_block_distance: list[float] = bounded_list(
        lambda: [0.3, 1.0], length=2, ge=0.05, le=50, ordered=True
    )
    block_size: list[float] = bounded_list(
        lambda: [0.1, 1.0], length=2, ge=0.01, le=20, ordered=True
    )
    block_height_fraction: list[float] = bounded_list(
        lambda: [0.25, 1.0], length=2, ge=0, le=1, ordered=True
    )
    start_clearance: float = bounded(0.6, ge=0, le=100)
    landform: LandformConfig = field(default_factory=LandformConfig)
    observation: ObservationConfig = field(default_factory=ObservationConfig)
    cloud: CloudConfig = field(default_factory=CloudConfig)


@dataclass
class PerturbationConfig:
    """Uniform perturbation of each trial's initial state (half-widths).

    Attributes:
        position: start x and y (m).
        yaw: start heading (rad).
        joint: every joint's start angle (rad).
    """

    position: float = bounded(0.05, ge=0, le=1)
    yaw: float = bounded(math.pi / 8, ge=0, le=math.pi)
    joint: float = bounded(math.pi / 8, ge=0, le=math.pi)


@dataclass
class SimConfig:
    """PyBullet settings of one trial.

    Attributes:
        control_steps: controller steps per trial (the paper's 150).
        control_dt: seconds per control step.
        physics_substeps: physics steps per control step (time step = control_dt / this).
        solver_iterations: PyBullet constraint solver iterations.
        settle_steps: control steps holding the nominal pose before the trial's clock starts.
        collision: terrain collision geometry, ``boxes`` or ``heightfield``.
        ground_friction, block_friction: lateral friction of floor and blocks.
        position_gain, velocity_gain: PyBullet position-control gains of joints.
        flip_cos: a trial fails when the body's up axis has a z component below this.
        max_speed: a trial fails as ``launched`` when the body moves faster than this (m/s)
            over a control step: a blown-up simulation, not a robot.
        on_failure: ``score`` (a failed trial scores the progress it made before failing)
            or ``retry`` (it runs again from a new perturbed start, up to
            ``failure_retries`` times, and is scored as failed only if every attempt fails).
        failure_retries: extra attempts per trial with ``on_failure=retry``.
        trials: default trials per design evaluation.
        perturbation: initial state perturbation.
    """

    control_steps: int = bounded(150, ge=1, le=100_000)
    control_dt: float = bounded(1.0 / 12.0, gt=0, le=1)
    physics_substeps: int = bounded(10, ge=1, le=1000)
    solver_iterations: int = bounded(10, ge=1, le=1000)
    settle_steps: int = bounded(6, ge=0, le=10_000)
    collision: Collision = Collision.boxes
    ground_friction: float = bounded(0.8, ge=0, le=10)
    block_friction: float = bounded(0.7, ge=0, le=10)
    position_gain: float = bounded(0.3, ge=0, le=1000)
    velocity_gain: float = bounded(1.0, ge=0, le=1000)
    flip_cos: float = bounded(0.0, ge=-1, le=2)
    max_speed: float = bounded(5.0, gt=0, le=1000)
    on_failure: FailurePolicy = FailurePolicy.score
    failure_retries: int = bounded(2, ge=0, le=100)
    trials: int = bounded(3, ge=1, le=1000)
    perturbation: PerturbationConfig = field(default_factory=PerturbationConfig)


# The ControllerConfig keys that choose a controller rather than shape the scripted gait.
CONTROLLER_CHOICE_KEYS = ("checkpoint", "factory", "options")


@dataclass
class ControllerConfig:
    """The shared controller (see ``designrl.sim.controllers``): the scripted gait's
    constants, and which controller drives.

    Attributes:
        name: ``scripted`` (the hand-set gait), ``learned`` (the modular policy in
            ``checkpoint``, trained by ``designrl train-controller``), or a plug-in's name
            (with ``factory``).
        checkpoint: ``learned``: the policy file (null: the one shipped with designrl). The
            gait constants a policy corrects come from its file, not from the keys below.
        factory: a plug-in: ``package.module:function``, called with this config and the
            robot's leg and wheel configs, returning a ``Controller``.
        options: a plug-in's own numeric settings (``+controller.options.gain=2``).
        gait_frequency: gait cycles per second.
        duty_factor: fraction of a cycle a leg is on the ground.
        stride_amplitude: hip yaw swing half-width (rad).
        stance_radius: horizontal foot distance from the shoulder (m).
        stance_depth: foot depth below the shoulder in stance (m).
        lift_height: foot lift during swing (m).
        wheel_speed: wheel drive speed (rad/s).
        wheel_turn_gain: differential fraction of wheel speed per unit turn command.
        stride_turn_gain: differential fraction of stride per unit turn command.
        leg_splay: fraction by which front and back legs turn from their mount direction
            toward the side in their neutral pose (0: along the mount, 1: straight out).
        lateral_gain: desired heading per metre of lateral offset (rad/m).
        max_heading: largest heading the high-level part asks for (rad).
        yaw_gain: turn command per radian of heading error.
    """

    name: str = "scripted"
    checkpoint: str | None = None
    factory: str | None = None
    options: dict[str, float] = field(default_factory=dict)
    gait_frequency: float = bounded(1.25, gt=0, le=20)
    duty_factor: float = bounded(0.5, gt=0, lt=1)
    stride_amplitude: float = bounded(0.45, ge=0, le=math.pi)
    stance_radius: float = bounded(0.30, ge=0, le=5)
    stance_depth: float = bounded(0.23, ge=0, le=5)
    lift_height: float = bounded(0.20, ge=0, le=5)
    wheel_speed: float = bounded(14.0, ge=-1000, le=1000)
    wheel_turn_gain: float = bounded(0.5, ge=0, le=100)
    stride_turn_gain: float = bounded(0.8, ge=0, le=100)
    leg_splay: float = bounded(0.5, ge=0, le=1)
    lateral_gain: float = bounded(0.5, ge=-100, le=100)
    max_heading: float = bounded(0.6, ge=0, le=math.pi)
    yaw_gain: float = bounded(1.5, ge=-100, le=100)


@dataclass
class DQNConfig:
    """The Q-network and its optimisation.

    Attributes:
        conv_channels: output channels of each stride-2 Conv2D layer over the height grid.
        kernel_size: convolution kernel size.
        hidden_sizes: widths of the fully connected ReLU layers.
        height_scale: metres that map to 1.0 at the network input.
        heads: Q-heads of the ensemble on one shared network body; their spread gives an
            estimate's uncertainty (1: a single head, no uncertainty).
        global_pool: also give the fully connected layers each convolution channel's
            maximum and mean over the whole grid (a course's tallest block wherever it is).
        lr: Adam learning rate.
        batch_size: transitions per optimizer step.
        updates_per_episode: optimizer steps per finished episode.
        target_update_interval: optimizer steps between hard target syncs.
        polyak_tau: if > 0, Polyak-average the target every step instead.
        weight_average: if > 0, the decay of an exponential moving average of the online
            network's weights, updated every step; that average is the trained network
            (validation, snapshots, calibration, ``select``), the online one still acts
            and learns. 0: the online network itself.
        huber_delta: Huber loss threshold (metres).
        terminal_loss: the last step's loss: ``huber`` as every step, or ``squared`` (a
            direct regression of a completed design's value on its mean distance).
        grad_clip: maximum gradient norm.
        double_q: double-DQN target (online argmax, target value).
        exploration: ``boltzmann`` (softmax of Q / temperature) or ``thompson`` (one random
            head per episode, greedy; the temperatures are then unused).
        temperature_start, temperature_end: Boltzmann exploration temperature.
        temperature_decay_fraction: fraction of training over which it falls linearly.
    """

    conv_channels: list[int] = bounded_list(lambda: [8, 16], ge=1, le=1024)
    kernel_size: int = bounded(3, ge=1, le=15)
    hidden_sizes: list[int] = bounded_list(lambda: [128, 128], ge=1, le=16384)
    height_scale: float = bounded(0.1, gt=0, le=100)
    heads: int = bounded(5, ge=1, le=64)
    global_pool: bool = False
    lr: float = bounded(1e-3, gt=0, le=1)
    batch_size: int = bounded(128, ge=1, le=65536)
    updates_per_episode: int = bounded(1, ge=1, le=10_000)
    target_update_interval: int = bounded(100, ge=0)
    polyak_tau: float = bounded(0.0, ge=0, le=1)
    weight_average: float = bounded(0.0, ge=0, lt=1)
    huber_delta: float = bounded(1.0, gt=0, le=1000)
    terminal_loss: TerminalLoss = TerminalLoss.huber
    grad_clip: float = bounded(10.0, gt=0, le=10**6)
    double_q: bool = True
    exploration: Exploration = Exploration.boltzmann
    temperature_start: float = bounded(10.0, gt=0, le=10**6)
    temperature_end: float = bounded(2.0, gt=0, le=10**6)
    temperature_decay_fraction: float = bounded(0.8, ge=0, le=1)


@dataclass
class ReplayConfig:
    """Proportional prioritized replay (``alpha = 0``: uniform).

    Attributes:
        capacity: transitions kept (one per slot and episode: three in the paper's space).
        alpha: priority exponent.
        beta_start: importance-sampling exponent at the start, annealed to 1 at the end.
        epsilon: added to |TD error| so no transition starves.
    """

    capacity: int = bounded(15000, ge=1, le=10**7)
    alpha: float = bounded(0.6, ge=0, le=10)
    beta_start: float = bounded(0.4, ge=0, le=1)
    epsilon: float = bounded(1e-3, gt=0, le=1)


@dataclass
class TrainConfig:
    """The training loop.

    Attributes:
        episodes: episodes to train (one design on one new random course each).
        learning_starts: finished episodes before the first optimizer step.
        in_flight_per_actor: evaluations queued per rollout actor (keeps actors busy).
        log_interval: episodes between metric points.
        checkpoint_interval: episodes between checkpoints (metrics are flushed with them).
        eval_interval: episodes between validation rounds (the greedy design on fixed
            held-out courses, simulated: ``eval/greedy_distance``).
        eval_terrains: number of those validation courses (0: no validation).
        calibration_terrains: after training, every valid design is simulated on this many
            fresh courses of the training distribution to calibrate the estimates'
            uncertainty (``designrl.rl.uncertainty``; 0: no calibration, no uncertainty).
        calibration_designs: at most this many valid designs per calibration course, drawn
            uniformly without replacement (each course its own draw); 0: every valid design.
            The spaces of 144 designs or fewer are simulated whole; on the 1296-design space
            the whole would cost about 9 core-minutes per course at 3 trials.
        calibration_bands: the course steps (m, increasing) between course-height bands
            of the uncertainty model, each band with its own floor; empty: one floor and a
            term that grows in proportion to the step (the default until session 26, too
            wide at 1 std on five networks: docs, calibration by course height).
        calibration_fit: how the model's floors are fitted (``CalibrationFit``): ``coverage``
            (each band's floor set so that 68.3 % of its calibration errors lie within 1
            std) or ``likelihood`` (Gaussian maximum likelihood).
        mirror: each finished episode also enters replay on its left/right mirrored course
            (the same design and reward: mirroring leaves a design of a mirror-invariant
            space, such as ``symmetric``, and its distance as they are).
        snapshots: episode counts at which the network alone is also saved, as
            ``snapshot_<episodes>.pt`` beside the checkpoint (a learning curve evaluates
            them: ``designrl bench curve``).
        checkpoint_dir: folder for checkpoints (one subfolder per run).
        course_pool: if > 0, episodes cycle through this many fixed courses instead of a
            new one each (the learning check trains on a small fixed set).
        deterministic: take results in episode order, so that a run is reproduced by its
            seed (and its actor count) whatever order the actors finish in; costs some
            throughput (the README has the figure).
        learner_threads: torch threads of the learner's optimizer steps and design choices
            (1: it shares the machine with the actors; more on a learner node of its own).
        terrain: the training distribution of courses (a terrain preset).
    """

    episodes: int = bounded(3000, ge=1)
    learning_starts: int = bounded(100, ge=0)
    in_flight_per_actor: int = bounded(2, ge=1, le=1000)
    log_interval: int = bounded(10, ge=1)
    checkpoint_interval: int = bounded(250, ge=1)
    eval_interval: int = bounded(500, ge=1)
    eval_terrains: int = bounded(4, ge=0, le=1000)
    calibration_terrains: int = bounded(64, ge=0, le=1000)
    calibration_designs: int = bounded(144, ge=0)
    calibration_bands: list[float] = bounded_list(
        lambda: [0.03, 0.06, 0.10], gt=0, le=10, ordered=True, strict=True
    )
    calibration_fit: CalibrationFit = CalibrationFit.coverage
    mirror: bool = False
    snapshots: list[int] = bounded_list(list, ge=1)
    checkpoint_dir: str = "checkpoints"
    course_pool: int = bounded(0, ge=0)
    deterministic: bool = False
    learner_threads: int = bounded(1, ge=1, le=1024)
    terrain: TerrainConfig = field(default_factory=TerrainConfig)


@dataclass
class RayConfig:
    """Where rollout actors run.

    Attributes:
        address: ``null`` starts an embedded runtime; ``auto`` or ``host:port`` joins a
            cluster (``RAY_ADDRESS`` is used when this is null and the variable is set).
        num_cpus: CPUs of the embedded runtime (null: all of this machine's).
        num_actors: rollout actors (null: one per CPU the runtime has).
        max_restarts: restarts of a crashed actor (-1: unlimited).
        node_ip_address: the IP this process registers with Ray (null: 127.0.0.1 for the
            embedded runtime, which then listens on loopback only; Ray's choice when joining
            a cluster). Set it on a machine with several interfaces, or to join a test
            cluster on a loopback address such as 127.0.0.2.
    """

    address: str | None = None
    num_cpus: int | None = bounded(None, ge=1)
    num_actors: int | None = bounded(None, ge=1)
    max_restarts: int = bounded(-1, ge=-1, le=10**6)
    node_ip_address: str | None = None


@dataclass
class LoggerConfig:
    """Experiment tracking.

    Attributes:
        name: ``mlflow`` or ``none``.
        tracking_uri: null: ``MLFLOW_TRACKING_URI`` if set, else ``sqlite:///<cwd>/mlflow.db``.
        experiment_name: MLflow experiment.
        retry_s: how long the end of a run keeps retrying a tracking server that went away
            (metrics logged meanwhile wait in memory and in every checkpoint) before it
            stops with a clear error; ``train resume=<checkpoint>`` then logs the rest.
    """

    name: LoggerName = LoggerName.mlflow
    tracking_uri: str | None = None
    experiment_name: str = "designrl"
    retry_s: float = bounded(120.0, ge=0, le=86_400)


@dataclass
class EvaluationConfig:
    """``designrl evaluate``: the selector against exhaustive simulation.

    Attributes:
        classes: terrain presets of the test courses (one Table 1 course each).
        terrains_per_class: held-out courses per class for the aggregate measures.
        train_terrains: training courses simulated for the best-on-average baseline.
        truth_trials: trials per design per course of the ground truth (separate from the
            training's ``trials``; chosen by ``designrl bench truth``).
        noise_floor: also simulate every design with an independent seed set of
            ``truth_trials`` trials, and report how well the simulator agrees with itself
            (the best any ranker can be measured to do).
        cache: keep simulation results in a SQLite store and reuse them.
        cache_path: the store (empty: ``<output_dir>/simulation_cache.sqlite``).
        bootstrap: resamples of the paired bootstrap intervals.
        hand_rule_height: the hand rule picks wheels below this tallest block (m), legs above.
        output_dir: where the markdown, CSV, JSON and plots go (one folder per evaluation).
        gifs: render a GIF of the selected design on each Table 1 course.
        real_reliefs: ``designrl bench real``: the real elevation patches are scaled to each
            of these reliefs (m, between the 1st and 99th height percentile).
        real_patches: ``designrl bench real``: how many of the patches to use.
    """

    classes: list[str] = field(default_factory=lambda: ["low", "mid", "high"])
    terrains_per_class: int = bounded(30, ge=1, le=10_000)
    train_terrains: int = bounded(10, ge=0, le=10_000)
    truth_trials: int = bounded(10, ge=1, le=1000)
    noise_floor: bool = True
    cache: bool = True
    cache_path: str = ""
    bootstrap: int = bounded(10_000, ge=100, le=1_000_000)
    hand_rule_height: float = bounded(0.06, ge=0, le=2)
    output_dir: str = "evaluation"
    gifs: bool = True
    real_reliefs: list[float] = bounded_list(lambda: [0.15, 0.5], ge=0.01, le=2)
    real_patches: int = bounded(6, ge=1, le=6)

    def store_path(self) -> Path:
        """Where the simulation cache lives."""
        return Path(self.cache_path or Path(self.output_dir) / "simulation_cache.sqlite")


@dataclass
class SweepConfig:
    """``designrl train -m``: how the jobs of a multirun sweep are compared.

    Attributes:
        metric: the final metric that ranks jobs (and that an optimizing sweeper such as
            Optuna maximizes or minimizes); one of ``training.SUMMARY_METRICS``.
        direction: ``maximize`` or ``minimize``.
    """

    metric: str = "eval/greedy_distance"
    direction: Direction = Direction.maximize


@dataclass
class SoakConfig:
    """``designrl bench soak``: training while rollout actors are killed.

    Attributes:
        minutes: how long to train.
        kill_interval_s: a random rollout actor is SIGKILLed this often.
        sample_interval_s: how often the learner's and actors' memory is sampled.
    """

    # At most 10**6 (minutes: about two years): soak.minutes=1e308 passed, and a timeout
    # beyond the platform's time_t makes the soak's waiting threads raise OverflowError.
    minutes: float = bounded(10.0, gt=0, le=10**6)
    kill_interval_s: float = bounded(60.0, gt=0, le=10**6)
    sample_interval_s: float = bounded(10.0, gt=0, le=10**6)


@dataclass
class CurveConfig:
    """``designrl bench curve``: selection quality against training episodes.

    Attributes:
        seeds: training seeds of every variant (a learning result is over several).
        episodes: the budgets; each run trains to the largest and snapshots the others.
        variants: name to overrides of a training configuration (applied after the
            command's own overrides); add one with ``+curve.variants.<name>=[...]``.
        run: the variants to train and compare, by name.
        output_dir: where the runs' checkpoints, the table and the plot go.
    """

    seeds: list[int] = bounded_list(lambda: [0, 1, 2], ge=0)
    episodes: list[int] = bounded_list(lambda: [500, 1000, 2000, 3000], ge=1)
    variants: dict[str, list[str]] = field(
        default_factory=lambda: {
            "default": [],
            "authors": [
                "replay=uniform",
                "dqn.double_q=false",
                "dqn.batch_size=250",
                "dqn.heads=1",
            ],
            "one_head": ["dqn.heads=1"],
            "ensemble": ["dqn.heads=5"],
            # The levers, each on top of the ensemble (the ablation compares with it).
            "thompson": ["dqn.heads=5", "dqn.exploration=thompson"],
            "mirror": ["dqn.heads=5", "train.mirror=true"],
            "replay_ratio_4": ["dqn.heads=5", "dqn.updates_per_episode=4"],
            "terminal_squared": ["dqn.heads=5", "dqn.terminal_loss=squared"],
            "grid_coarse": ["dqn.heads=5", "train.terrain.observation.shape=[25,10]"],
            "grid_fine": ["dqn.heads=5", "train.terrain.observation.shape=[100,40]"],
            "pooled": ["dqn.heads=5", "dqn.global_pool=true"],
            "averaged": ["dqn.heads=5", "dqn.weight_average=0.995"],
            "trials6": ["dqn.heads=5", "trials=6"],
            "wide": ["dqn.heads=5", "dqn.conv_channels=[16,32]", "dqn.hidden_sizes=[256,256]"],
            "pool500": ["dqn.heads=5", "train.course_pool=500"],
        }
    )
    run: list[str] = field(default_factory=lambda: ["default", "authors"])
    output_dir: str = "curves"


@dataclass
class EvolutionConfig:
    """``designrl train-controller``: evolution strategies for the learned controller
    (``designrl.rl.evolution``), on the rollout actors, over ``train.terrain`` courses.

    Attributes:
        generations: generations to run.
        population: noise vectors per generation; each is tried with both signs, so a
            generation simulates ``2 * population + 1`` members (the last: the mean).
        sigma: the perturbation's standard deviation (in parameter units).
        learning_rate: Adam's step size.
        weight_decay: pull of the parameters toward 0 (the scripted gait).
        pairs: (design, course) pairs every member is scored on per generation, drawn
            anew each generation from ``designs`` and the training distribution.
        trials: trials per pair and member (a perturbed start each).
        designs: the designs trained on (empty: every valid design of the space).
        hidden: the policy's hidden units (0: linear reflexes).
        eval_interval: generations between evaluations of the mean policy on fixed courses.
        eval_courses: those fixed courses (of the training distribution).
        eval_trials: trials per design and fixed course.
        checkpoint_dir: folder for checkpoints (one subfolder per run).
    """

    generations: int = bounded(300, ge=1, le=10**6)
    population: int = bounded(16, ge=1, le=10_000)
    sigma: float = bounded(0.05, gt=0, le=10)
    learning_rate: float = bounded(0.02, gt=0, le=10)
    weight_decay: float = bounded(0.005, ge=0, le=10)
    pairs: int = bounded(8, ge=1, le=10_000)
    trials: int = bounded(1, ge=1, le=1000)
    designs: list[str] = field(default_factory=list)
    hidden: int = bounded(0, ge=0, le=256)
    eval_interval: int = bounded(10, ge=1)
    eval_courses: int = bounded(2, ge=0, le=1000)
    eval_trials: int = bounded(2, ge=1, le=1000)
    checkpoint_dir: str = "controller_checkpoints"


@dataclass
class SearchConfig:
    """``designrl bench search``: the selector against per-terrain search on held-out
    courses whose every valid design is simulated twice (the truth, and the simulations a
    search is answered from).

    Attributes:
        budgets: simulations per course a search may spend.
        courses_per_class: held-out courses per ``evaluation.classes`` class.
        repeats: runs of each search per course (other seeds).
        trials: trials per simulation, of the truth and of a search's simulations alike.
        verify: the selector with ``verify=K`` for each K here (it simulates K designs).
        samples: the sampling tree's top design at each M here (beside the top estimate
            over every design), to show how selection quality changes with M.
        best_known_courses_per_class: further held-out courses per class, too many to
            simulate whole, where the truth is the best design a TPE search of
            ``best_known_budget`` simulations finds (the "best known").
        best_known_budget: that search's simulations per course.
        tpe_multivariate: TPE models the slots jointly (Optuna's ``multivariate=True``)
            rather than one by one. On the 1296-design space the independent model proposes
            designs it already simulated for 93 % of its budget of 300 (each replaced by a
            uniform draw), the joint one for 52 %, and reaches lower regret at 100
            simulations in every class.
    """

    budgets: list[int] = bounded_list(lambda: [10, 30, 100, 300], ge=1, le=100_000)
    courses_per_class: int = bounded(3, ge=1, le=1000)
    repeats: int = bounded(5, ge=1, le=1000)
    trials: int = bounded(3, ge=1, le=1000)
    verify: list[int] = bounded_list(lambda: [3, 10], ge=1, le=100_000)
    samples: list[int] = bounded_list(lambda: [100, 1000], ge=1, le=100_000)
    best_known_courses_per_class: int = bounded(5, ge=0, le=1000)
    best_known_budget: int = bounded(300, ge=1, le=100_000)
    tpe_multivariate: bool = True


@dataclass
class SurrogateConfig:
    """``designrl bench surrogate``: the trained selector against a supervised surrogate
    (gradient-boosted trees on the observation grid's corridor profile) fit on as many
    simulations as training spends, judged on ``evaluate``'s held-out courses.

    Attributes:
        simulations: simulations each surrogate is fit on: every valid design on
            ``simulations // valid designs`` courses of ``train.terrain``, with the
            training's trials per simulation (``trials``, else ``sim.trials``). 3,000 is the
            default training budget (3,000 episodes, one simulation each).
        seeds: one surrogate per seed, each on courses of its own.
        model: ``trees`` (gradient-boosted trees on the corridor profile) or ``network``
            (the Q-network's architecture, ``dqn``'s sizes, regressed on the same table:
            what the network learns from these simulations without reinforcement learning).
        output_dir: where ``surrogate.json`` and the plot go.
    """

    simulations: int = bounded(3000, ge=1, le=10_000_000)
    seeds: list[int] = bounded_list(lambda: [0, 1, 2], ge=0, le=MAX_SEED)
    model: SurrogateModel = SurrogateModel.trees
    output_dir: str = "surrogate"


@dataclass
class ExploreConfig:
    """``designrl explore``: the interactive explorer (browser app or PyBullet window).

    The sliders set a generated course's maximum block height and block density; a course
    with density rho blocks per square metre has Poisson-disc spacing sqrt(0.7 / rho) m.

    Attributes:
        host: address the web app binds to (loopback: only this machine can reach it).
        port: its port; null takes 8765, or a free port when 8765 is in use.
        height_range: the height slider's range (m).
        density_range: the density slider's range (blocks per square metre).
        height, density: the sliders' starting positions.
        samples: M of the sampling tree run on every slider change.
        shown: how many ranked designs the chart shows.
        trials: trials the live view drives each selected design for.
        speed: playback speed of the live view relative to real time.
        frame_size: live view width and height in pixels.
        max_upload_mb: largest height-map file the upload accepts.
        max_seconds: ``gui=pybullet`` closes its window after this long (null: when closed).
    """

    host: str = "127.0.0.1"
    port: int | None = bounded(None, ge=0, le=65535)
    height_range: list[float] = bounded_list(
        lambda: [0.0, 0.2], length=2, ge=0, le=2, ordered=True, strict=True
    )
    density_range: list[float] = bounded_list(
        lambda: [0.3, 8.0], length=2, ge=0.01, le=100, ordered=True, strict=True
    )
    height: float = bounded(0.03, ge=0, le=2)
    density: float = bounded(2.0, ge=0.01, le=100)
    samples: int = bounded(100, ge=1, le=100_000)
    shown: int = bounded(10, ge=1, le=1000)
    trials: int = bounded(3, ge=1, le=100)
    speed: float = bounded(1.0, ge=0.1, le=20)
    frame_size: list[int] = bounded_list(lambda: [320, 240], length=2, ge=16, le=1920)
    max_upload_mb: float = bounded(32.0, gt=0, le=1024)
    max_seconds: float | None = bounded(None, gt=0, le=10**7)


@dataclass
class AppConfig:
    """Root config of every command.

    Attributes:
        design: the design to simulate (``simulate``), as module letters front to back.
        output: ``table`` for people, ``json`` for programs.
        seed: the run seed: trial perturbations, training courses, network initialisation.
        trials: trials per design (``null``: ``sim.trials``).
        plot: ``rank`` (and ``select`` with a route) also writes a PNG of the ranking and
            the height map here.
        route: ``select`` and ``rank``: a route file (YAML or GeoJSON: waypoints, or a
            start and a heading, in metres from the lower-left corner of the
            ``terrain.file`` map), cut into courses and answered per segment and whole.
        experiment_name: set by the ``experiment`` preset; recorded with every run.
        resume: ``train``: a checkpoint path or an MLflow run id to continue.
        checkpoint: ``select``: a checkpoint path or the MLflow run id of a training run.
        k: ``select``: how many designs to show.
        samples: ``select``: M, the batch of the sampling tree.
        mode: ``select``: ``sample`` (the paper's sampling tree) or ``exhaustive``.
        verify: ``select``: simulate this many designs of highest upper bound (estimate
            plus one standard deviation) with ``evaluation.truth_trials`` trials and rank
            them first, by simulated mean (0: no simulation).
        render: ``simulate``: also record the first trial as ``gif`` or ``mp4``.
        render_file: where the recording goes (default ``<design>_<terrain>_seed<N>.<ext>``).
        gui: ``explore``: ``browser`` (a local web app) or ``pybullet`` (PyBullet's window).
    """

    design_space: DesignSpaceConfig = field(default_factory=DesignSpaceConfig)
    robot: RobotConfig = field(default_factory=RobotConfig)
    terrain: TerrainConfig = field(default_factory=TerrainConfig)
    sim: SimConfig = field(default_factory=SimConfig)
    controller: ControllerConfig = field(default_factory=ControllerConfig)
    dqn: DQNConfig = field(default_factory=DQNConfig)
    replay: ReplayConfig = field(default_factory=ReplayConfig)
    train: TrainConfig = field(default_factory=TrainConfig)
    ray: RayConfig = field(default_factory=RayConfig)
    logger: LoggerConfig = field(default_factory=LoggerConfig)
    evaluation: EvaluationConfig = field(default_factory=EvaluationConfig)
    sweep: SweepConfig = field(default_factory=SweepConfig)
    soak: SoakConfig = field(default_factory=SoakConfig)
    curve: CurveConfig = field(default_factory=CurveConfig)
    es: EvolutionConfig = field(default_factory=EvolutionConfig)
    search: SearchConfig = field(default_factory=SearchConfig)
    surrogate: SurrogateConfig = field(default_factory=SurrogateConfig)
    explore: ExploreConfig = field(default_factory=ExploreConfig)
    experiment_name: str = "default"
    resume: str | None = None
    checkpoint: str | None = None
    k: int = bounded(5, ge=1)  # at most the number of valid designs: checked by select
    samples: int = bounded(100, ge=1, le=100_000)
    mode: SelectMode = SelectMode.sample
    verify: int = bounded(0, ge=0, le=10_000)  # at most the valid designs: checked by select
    render: RenderFormat | None = None
    render_file: str | None = None
    design: str = "lwl"
    output: Output = Output.table
    seed: int = bounded(0, ge=0, le=MAX_SEED)
    trials: int | None = bounded(None, ge=1, le=1000)
    plot: str | None = None
    route: str | None = None
    gui: Gui = Gui.browser

    def trials_per_design(self) -> int:
        """``trials`` when given on the command line, else the simulator's default."""
        return self.trials if self.trials is not None else self.sim.trials


def cross_field_problems(config: AppConfig) -> list[str]:
    """The rules that tie fields together, each broken one as ``key=value: why``."""
    problems = []
    train, dqn, replay, explore = config.train, config.dqn, config.replay, config.explore
    if train.learning_starts > train.episodes:
        problems.append(
            f"train.learning_starts={train.learning_starts}: must be at most train.episodes="
            f"{train.episodes} (the run would never learn)"
        )
    if not config.search.budgets:
        problems.append(
            "search.budgets=[]: give at least one budget of simulations per course, "
            "e.g. [10,30,100,300]"
        )
    unknown = [v for v in config.curve.run if v not in config.curve.variants]
    if unknown:
        problems.append(
            f"curve.run={config.curve.run}: no variant {unknown[0]!r} "
            f"(variants: {', '.join(config.curve.variants)})"
        )
    if dqn.exploration is Exploration.thompson and dqn.heads < 2:
        problems.append(
            f"dqn.exploration=thompson: needs dqn.heads >= 2 (it is {dqn.heads}): Thompson "
            "sampling draws one head per episode"
        )
    if dqn.batch_size > replay.capacity:
        problems.append(
            f"dqn.batch_size={dqn.batch_size}: must be at most replay.capacity={replay.capacity}"
        )
    if dqn.target_update_interval < 1 and not 0 < dqn.polyak_tau <= 1:
        problems.append(
            f"dqn.target_update_interval={dqn.target_update_interval}: set it >= 1, or "
            f"dqn.polyak_tau in (0, 1] (it is {dqn.polyak_tau})"
        )
    for name, terrain in (("terrain", config.terrain), ("train.terrain", train.terrain)):
        cells = (terrain.length / terrain.cell_size) * (terrain.width / terrain.cell_size)
        if terrain.file is None and cells > MAX_TERRAIN_CELLS:
            problems.append(
                f"{name}.cell_size={terrain.cell_size}: a {terrain.length} x {terrain.width} m "
                f"course would have {cells:.0f} cells, over the limit of {MAX_TERRAIN_CELLS}"
            )
        if terrain.file is None and not terrain.x_start < 0 < terrain.x_start + terrain.length:
            problems.append(
                f"{name}.x_start={terrain.x_start}: the course [{terrain.x_start}, "
                f"{terrain.x_start + terrain.length}] m must contain the start x=0"
            )
        spacing, heights = terrain.min_block_distance, terrain.max_block_height
        if terrain.file is None and len(spacing) == 2 and len(heights) == 2 and heights[1] > 0:
            blocks = terrain.length * terrain.width / spacing[0] ** 2
            if blocks > MAX_COURSE_BLOCKS:
                problems.append(
                    f"{name}.min_block_distance={spacing}: a {terrain.length} x "
                    f"{terrain.width} m course would hold about {blocks:.0f} blocks, over the "
                    f"limit of {MAX_COURSE_BLOCKS}"
                )
        crop = terrain.cloud.crop
        if crop is not None and len(crop) == 4 and not (crop[0] < crop[1] and crop[2] < crop[3]):
            problems.append(
                f"{name}.cloud.crop={crop}: expected [x0, x1, y0, y1] with x0 < x1 and y0 < y1"
            )
        if terrain.cloud.align is CloudAlign.up and math.hypot(*terrain.cloud.up) < 1e-9:
            problems.append(f"{name}.cloud.up={terrain.cloud.up}: the up vector must not be 0")
    if config.route is not None and not config.terrain.file:
        problems.append(f"route={config.route!r}: needs terrain.file, the map the route crosses")
    low, high = explore.height_range
    if not low <= explore.height <= high:
        problems.append(f"explore.height={explore.height}: must lie in {explore.height_range}")
    if len(explore.frame_size) == 2 and explore.frame_size[1] > 1080:
        problems.append(
            f"explore.frame_size={explore.frame_size}: expected [width, height] within "
            "16-1920 x 16-1080 pixels"
        )
    low, high = explore.density_range
    if not low <= explore.density <= high:
        problems.append(f"explore.density={explore.density}: must lie in {explore.density_range}")
    return problems
