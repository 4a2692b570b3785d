"""The simulator: one PyBullet DIRECT client that answers "how far does design d get over
terrain t in N control steps?", averaged over trials from perturbed initial states.

The client lives as long as the simulator: the terrain is rebuilt only when its height map
changes and the robot is reloaded only when the design changes (URDF files are written once
per design into a private cache folder), so repeated simulations pay only for physics.
"""

from __future__ import annotations

import contextlib
import math
import shutil
import tempfile
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from designrl.sim.quiet import quiet_c_output

with quiet_c_output():
    import pybullet as pybullet  # re-exported: import it from here to stay quiet
    from pybullet_utils.bullet_client import BulletClient

from designrl.config.schema import Collision, FailurePolicy, RobotConfig, SimConfig
from designrl.config.validation import field_problems
from designrl.sim.control import ActuatorLimits, BodyState, Controller, JointCommands
from designrl.sim.design import Design, DesignSpace
from designrl.sim.robot import DRIVE_SUFFIX, RobotDescription, describe_robot
from designrl.sim.sensors import TrialSensors
from designrl.sim.terrain import Box, HeightMap, height_map_to_boxes

FAIL_NON_FINITE = "non_finite"
FAIL_FLIPPED = "flipped"
FAIL_OFF_COURSE = "off_course"
FAIL_LAUNCHED = "launched"
# A body this far below the floor has fallen off the course's edge.
FALL_DEPTH = 0.5
SPAWN_CLEARANCE = 0.03
# The robot spawns above the highest ground within this of its start (m): its legs' reach.
SPAWN_FOOTPRINT = 0.5
# on_step(body, step, distance travelled so far)
StepCallback = Callable[[int, int, float], None]


def boxes_urdf(boxes: list[Box]) -> str:
    """A URDF of one massless link whose collision geometry is the given boxes.

    One element per line: PyBullet's XML parser fails on a long single-line file. Numbers
    are written with ``repr`` so they read back as the same doubles.
    """
    lines = [
        '<robot name="terrain">',
        '<link name="terrain">',
        '<inertial><mass value="0"/>'
        '<inertia ixx="0" ixy="0" ixz="0" iyy="0" iyz="0" izz="0"/></inertial>',
    ]
    for b in boxes:
        centre = f"{float(b.x)!r} {float(b.y)!r} {float((b.z0 + b.z1) / 2)!r}"
        size = f"{float(b.size_x)!r} {float(b.size_y)!r} {float(b.z1 - b.z0)!r}"
        lines.append(
            f'<collision><origin xyz="{centre}"/><geometry><box size="{size}"/></geometry>'
            "</collision>"
        )
    lines += ["</link>", "</robot>", ""]
    return "\n".join(lines)


def check_sim_config(sim: SimConfig) -> None:
    """Refuse simulator settings outside the ranges the schema declares (``ValueError``
    naming the value): a simulator built in Python, not from a composed config, gets the
    same check as the command line."""
    for problem in field_problems(sim, "sim."):
        raise ValueError(problem)


@dataclass(frozen=True)
class TrialResult:
    """One trial: distance along +x (m) and, if it failed, why (its distance is the last
    finite progress before the failure)."""

    distance: float
    failure: str | None = None
    attempts: int = 1


@dataclass(frozen=True)
class SimulationResult:
    """All trials of one design on one terrain."""

    design: str
    trials: tuple[TrialResult, ...]

    @property
    def distances(self) -> list[float]:
        return [t.distance for t in self.trials]

    @property
    def mean(self) -> float:
        return float(np.mean(self.distances))

    @property
    def min(self) -> float:
        return float(np.min(self.distances))

    @property
    def max(self) -> float:
        return float(np.max(self.distances))

    @property
    def failed(self) -> list[bool]:
        return [t.failure is not None for t in self.trials]


@dataclass
class _LoadedRobot:
    description: RobotDescription
    body: int
    position_joints: list[int]
    velocity_joints: list[int]
    position_forces: list[float]
    velocity_forces: list[float]
    # The actuators' rated speeds (the URDF's joint velocity limits, rad/s), which PyBullet
    # does not enforce: ``ActuatorLimits`` holds every command to them.
    position_speeds: np.ndarray
    velocity_speeds: np.ndarray
    # Whether ``simulate`` has run trials with it: such a robot is loaded again (see there).
    has_run: bool = False


class Simulator:
    """Owns one PyBullet client; ``simulate`` runs trials of a design on a terrain."""

    def __init__(
        self,
        space: DesignSpace,
        robot: RobotConfig,
        sim: SimConfig,
        controller: Controller,
        connection_mode: int = pybullet.DIRECT,
    ) -> None:
        """``connection_mode``: DIRECT (headless, the default) or GUI (PyBullet's window,
        which needs a display: see ``designrl.apps.explorer.desktop``)."""
        check_sim_config(sim)
        self.space = space
        self.robot_config = robot
        self.sim = sim
        self.controller = controller
        with quiet_c_output():
            self.client = BulletClient(connection_mode=connection_mode)
        self._configure_physics()
        self._cache = Path(tempfile.mkdtemp(prefix="designrl-urdf-"))
        self._terrain_key: str | None = None
        self.terrain_builds = 0  # how often collision geometry was built: reuse is visible
        self._terrain_bodies: list[int] = []
        self._course: tuple[float, float, float, float] = (0.0, 0.0, 0.0, 0.0)
        self._floor = 0.0
        self._height_map: HeightMap | None = None
        self._robot: _LoadedRobot | None = None
        # Saved world (terrain + robot at rest) that every trial starts from; see evaluate().
        self._world_state: int | None = None

    def close(self) -> None:
        """Disconnect the client and remove the URDF cache."""
        with contextlib.suppress(pybullet.error):
            self.client.disconnect()
        shutil.rmtree(self._cache, ignore_errors=True)

    def __enter__(self) -> Simulator:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    def _configure_physics(self) -> None:
        sim = self.sim
        self.client.setGravity(0, 0, -9.81)
        self.client.setTimeStep(sim.control_dt / sim.physics_substeps)
        # Sorted contact pairs make a trial's result independent of what the client ran before.
        self.client.setPhysicsEngineParameter(
            numSolverIterations=sim.solver_iterations, deterministicOverlappingPairs=1
        )

    # -- terrain -------------------------------------------------------------------------
    @property
    def terrain_bodies(self) -> tuple[int, ...]:
        """PyBullet ids of the floor and the terrain geometry."""
        return tuple(self._terrain_bodies)

    def set_terrain(self, height_map: HeightMap) -> None:
        """Build collision geometry for a height map, unless it is the one already built."""
        key = height_map.key()
        if key == self._terrain_key:
            return
        # A fresh world for each terrain: it frees the old collision shapes (PyBullet will not
        # remove a shape once used) and makes bodies enter in the same order every time, which
        # the solver's results depend on. The robot is reloaded after the terrain.
        self.client.resetSimulation()
        self._configure_physics()
        self._robot = None
        self._world_state = None
        self._terrain_bodies = []
        self.terrain_builds += 1
        x0, x1 = height_map.x_range
        y0, y1 = height_map.y_range
        self._course = (x0, x1, y0, y1)
        if self.sim.collision is Collision.boxes:
            self._build_boxes(height_map)
        else:
            self._build_heightfield(height_map)
        for body in self._terrain_bodies:
            self.client.changeDynamics(body, -1, lateralFriction=self.sim.block_friction)
        self._terrain_bodies.insert(0, self._build_floor(height_map))
        self._height_map = height_map
        self._terrain_key = key

    def _static_box(
        self, centre: tuple[float, float, float], half: tuple[float, float, float]
    ) -> int:
        shape = self.client.createCollisionShape(pybullet.GEOM_BOX, halfExtents=half)
        return int(self.client.createMultiBody(0, shape, -1, centre))

    def _build_floor(self, height_map: HeightMap) -> int:
        x0, x1, y0, y1 = self._course
        self._floor = min(float(height_map.heights.min()), 0.0)
        thickness = 0.5
        body = self._static_box(
            ((x0 + x1) / 2, (y0 + y1) / 2, self._floor - thickness / 2),
            ((x1 - x0) / 2, (y1 - y0) / 2, thickness / 2),
        )
        self.client.changeDynamics(body, -1, lateralFriction=self.sim.ground_friction)
        return body

    def _build_boxes(self, height_map: HeightMap) -> None:
        # Every block is a child of one compound shape on one static body. A URDF link takes
        # any number of collision boxes, where createCollisionShapeArray silently drops all
        # past 16 in one array; each extra static body costs a multibody update per physics
        # step, which made a dense measured map (a box per cell, 1400 bodies) 5x slower.
        boxes, _ = height_map_to_boxes(height_map)
        if not boxes:
            return
        path = self._cache / "terrain.urdf"
        path.write_text(boxes_urdf(boxes))
        # PyBullet caches a file's content by its name: the next terrain, written to the
        # same path, would load as this one. (The robots' URDFs keep the cache.)
        self.client.setPhysicsEngineParameter(enableFileCaching=0)
        try:
            self._terrain_bodies.append(self.client.loadURDF(str(path), useFixedBase=True))
        finally:
            self.client.setPhysicsEngineParameter(enableFileCaching=1)

    def _build_heightfield(self, height_map: HeightMap) -> None:
        heights = height_map.heights
        nx, ny = heights.shape
        cell = height_map.cell_size
        # Bullet's heightfield data is row-major with x fastest; vertices sit at cell centres.
        shape = self.client.createCollisionShape(
            pybullet.GEOM_HEIGHTFIELD,
            meshScale=[cell, cell, 1.0],
            heightfieldData=heights.T.ravel().tolist(),
            numHeightfieldRows=nx,
            numHeightfieldColumns=ny,
        )
        x0, x1, y0, y1 = self._course
        # Bullet centres a heightfield surface at (min + max) / 2 of its heights.
        z = (float(heights.max()) + float(heights.min())) / 2
        self._terrain_bodies.append(
            self.client.createMultiBody(0, shape, -1, ((x0 + x1) / 2, (y0 + y1) / 2, z))
        )

    # -- robot ---------------------------------------------------------------------------
    def load_robot(self, design: Design) -> _LoadedRobot:
        """Load a design, unless it is the one already loaded and has run no trial since."""
        robot = self._robot
        if robot is not None and robot.description.design == design and not robot.has_run:
            return robot
        # A saved state pins the bodies it holds: drop it before removing any of them.
        self._forget_world_state()
        self._unload_robot()
        description = describe_robot(design, self.space, self.robot_config)
        path = self._cache / f"{design}.urdf"
        if not path.exists():
            path.write_text(description.urdf)
        body = self.client.loadURDF(str(path), useFixedBase=False)
        index = {
            self.client.getJointInfo(body, j)[1].decode(): j
            for j in range(self.client.getNumJoints(body))
        }
        leg, wheel = self.robot_config.leg, self.robot_config.wheel
        for name, j in index.items():
            if name.endswith("_knee"):
                self.client.changeDynamics(body, j, lateralFriction=leg.foot_friction)
            elif name.endswith(DRIVE_SUFFIX):
                self.client.changeDynamics(
                    body,
                    j,
                    lateralFriction=wheel.friction,
                    anisotropicFriction=[1.0, wheel.lateral_friction_ratio, 1.0],
                )
        info = {j: self.client.getJointInfo(body, j) for j in index.values()}
        position_joints = [index[n] for n in description.position_joints]
        velocity_joints = [index[n] for n in description.velocity_joints]
        self._robot = _LoadedRobot(
            description,
            body,
            position_joints,
            velocity_joints,
            [info[j][10] for j in position_joints],
            [info[j][10] for j in velocity_joints],
            np.array([info[j][11] for j in position_joints]),
            np.array([info[j][11] for j in velocity_joints]),
        )
        return self._robot

    def _unload_robot(self) -> None:
        if self._robot is not None:
            self.client.removeBody(self._robot.body)
            self._robot = None

    def _forget_world_state(self) -> None:
        if self._world_state is not None:
            self.client.removeState(self._world_state)
            self._world_state = None

    def apply_commands(self, robot: _LoadedRobot, commands: JointCommands) -> None:
        """Send one control step's joint targets to PyBullet's motors."""
        client = self.client
        if robot.position_joints:
            n = len(robot.position_joints)
            client.setJointMotorControlArray(
                robot.body,
                robot.position_joints,
                pybullet.POSITION_CONTROL,
                targetPositions=commands.positions,
                forces=robot.position_forces,
                positionGains=[self.sim.position_gain] * n,
                velocityGains=[self.sim.velocity_gain] * n,
            )
        if robot.velocity_joints:
            client.setJointMotorControlArray(
                robot.body,
                robot.velocity_joints,
                pybullet.VELOCITY_CONTROL,
                targetVelocities=commands.velocities,
                forces=robot.velocity_forces,
            )

    # -- trials --------------------------------------------------------------------------
    def simulate(
        self,
        design: Design,
        height_map: HeightMap,
        trials: int,
        seed: int,
        on_step: StepCallback | None = None,
    ) -> SimulationResult:
        """Run ``trials`` trials of ``design`` on ``height_map``; deterministic in ``seed``.

        ``on_step(body, step, distance)`` is called after every control step with the
        distance travelled so far (recordings, the live view). An exception it raises ends
        the evaluation; the next one starts from the saved world as always.
        """
        if trials < 1:
            raise ValueError(f"trials={trials}: must be at least 1")
        self.set_terrain(height_map)
        # A robot that has run trials is loaded afresh: restoring the saved world does not
        # undo everything a trial left behind (a trial after another member's full run on one
        # course went 0.58 m farther than after a flip or in a fresh world), so a kept robot
        # made a result depend on what this client ran before, and two Ray runs of one seed
        # parted. Trials within this call still start from its saved world; what each leaves
        # for the next is fixed by (design, terrain, seed).
        robot = self.load_robot(design)
        robot.has_run = True
        if self._world_state is None:
            self._world_state = self.client.saveState()
        rng = np.random.default_rng(seed)
        return SimulationResult(
            str(design), tuple(self._attempt(robot, rng, on_step) for _ in range(trials))
        )

    def _attempt(
        self,
        robot: _LoadedRobot,
        rng: np.random.Generator,
        on_step: StepCallback | None,
    ) -> TrialResult:
        """One trial, run again from a new perturbed start if it fails and the policy is
        ``retry``; the result records how many attempts it took."""
        retries = self.sim.failure_retries if self.sim.on_failure is FailurePolicy.retry else 0
        attempts = 0
        while True:
            attempts += 1
            result = self._trial(robot, rng, on_step)
            if result.failure is None or attempts > retries:
                return TrialResult(result.distance, result.failure, attempts)

    def _reset(self, robot: _LoadedRobot, rng: np.random.Generator) -> JointCommands:
        """Place the robot at a perturbed start and let it settle in its nominal pose;
        returns that pose's commands (where the trial's commands start from)."""
        p = self.sim.perturbation
        client = self.client
        if self._world_state is not None:
            client.restoreState(stateId=self._world_state)
        dx, dy = rng.uniform(-p.position, p.position, size=2)
        yaw = rng.uniform(-p.yaw, p.yaw)
        self.controller.reset(robot.description.modules)
        # Spawned a little above its standing height over the ground it starts on (a
        # measured map's start may lie above its lowest point), so no part starts inside it.
        spawn_z = self._ground_near(dx, dy) + self.controller.standing_height() + SPAWN_CLEARANCE
        client.resetBasePositionAndOrientation(
            robot.body,
            (dx, dy, spawn_z),
            client.getQuaternionFromEuler((0.0, 0.0, yaw)),
        )
        client.resetBaseVelocity(robot.body, (0, 0, 0), (0, 0, 0))
        nominal = self.controller.nominal()
        offsets = rng.uniform(-p.joint, p.joint, size=len(robot.position_joints))
        for joint, angle, offset in zip(
            robot.position_joints, nominal.positions, offsets, strict=True
        ):
            client.resetJointState(robot.body, joint, angle + offset, 0.0)
        for joint in robot.velocity_joints:
            client.resetJointState(robot.body, joint, 0.0, 0.0)
        self.apply_commands(robot, nominal)
        for _ in range(self.sim.settle_steps * self.sim.physics_substeps):
            client.stepSimulation()
        return nominal

    def _ground_near(self, x: float, y: float) -> float:
        """The highest ground within ``SPAWN_FOOTPRINT`` of (x, y) (cell centres), and at
        least the floor. A generated course keeps blocks farther than that from any
        perturbed start (``terrain.start_clearance``), so there it is the floor."""
        height_map = self._height_map
        if height_map is None:
            return self._floor
        cell, (ox, oy) = height_map.cell_size, height_map.origin
        nx, ny = height_map.shape
        i0 = max(0, math.floor((x - SPAWN_FOOTPRINT - ox) / cell))
        i1 = min(nx, math.floor((x + SPAWN_FOOTPRINT - ox) / cell) + 1)
        j0 = max(0, math.floor((y - SPAWN_FOOTPRINT - oy) / cell))
        j1 = min(ny, math.floor((y + SPAWN_FOOTPRINT - oy) / cell) + 1)
        cx = ox + (np.arange(i0, i1) + 0.5) * cell - x
        cy = oy + (np.arange(j0, j1) + 0.5) * cell - y
        near = cx[:, None] ** 2 + cy[None, :] ** 2 <= SPAWN_FOOTPRINT**2
        if not near.any():
            return self._floor
        return max(self._floor, float(height_map.heights[i0:i1, j0:j1][near].max()))

    def _trial(
        self,
        robot: _LoadedRobot,
        rng: np.random.Generator,
        on_step: StepCallback | None = None,
    ) -> TrialResult:
        nominal = self._reset(robot, rng)
        client, sim, body = self.client, self.sim, robot.body
        sensors = TrialSensors(
            client,
            body,
            robot.position_joints,
            robot.velocity_joints,
            self._height_map,
            self._floor,
        )
        _, x_max, y_min, y_max = self._course
        (x, y, z), _ = client.getBasePositionAndOrientation(body)
        start_x = last_x = x
        last = (x, y, z)
        # Commands move no joint faster than its actuator can: a controller (a learned one
        # above all) must not win distance by speeds the kit does not have.
        limits = ActuatorLimits(
            robot.position_speeds * sim.control_dt, robot.velocity_speeds, nominal
        )
        # Farther than this in one control step is an exploded simulation, not a robot.
        max_step = sim.max_speed * sim.control_dt
        for step in range(sim.control_steps):
            (x, y, z), (qx, qy, qz, qw) = client.getBasePositionAndOrientation(body)
            if not (
                math.isfinite(x) and math.isfinite(y) and math.isfinite(z) and math.isfinite(qw)
            ):
                return TrialResult(last_x - start_x, FAIL_NON_FINITE)
            if math.dist(last, (x, y, z)) > max_step:
                return TrialResult(last_x - start_x, FAIL_LAUNCHED)
            last_x, last = x, (x, y, z)
            # z component of the body's up axis, from the quaternion.
            if 1.0 - 2.0 * (qx * qx + qy * qy) < sim.flip_cos:
                return TrialResult(x - start_x, FAIL_FLIPPED)
            if not y_min < y < y_max or z < self._floor - FALL_DEPTH:
                return TrialResult(x - start_x, FAIL_OFF_COURSE)
            if x >= x_max:  # reached the end of the course: done, not failed
                break
            yaw = math.atan2(2.0 * (qw * qz + qx * qy), 1.0 - 2.0 * (qy * qy + qz * qz))
            commands = self.controller.act(BodyState(step * sim.control_dt, x, y, yaw, sensors))
            self.apply_commands(robot, limits.hold(commands))
            for _ in range(sim.physics_substeps):
                client.stepSimulation()
            if on_step is not None:
                (now_x, _, _), _ = client.getBasePositionAndOrientation(body)
                on_step(body, step, now_x - start_x)
        (x, y, z), _ = client.getBasePositionAndOrientation(body)
        if not (math.isfinite(x) and math.isfinite(y) and math.isfinite(z)):
            return TrialResult(last_x - start_x, FAIL_NON_FINITE)
        if math.dist(last, (x, y, z)) > max_step:
            return TrialResult(last_x - start_x, FAIL_LAUNCHED)
        if not y_min < y < y_max or z < self._floor - FALL_DEPTH:
            return TrialResult(x - start_x, FAIL_OFF_COURSE)
        return TrialResult(x - start_x)
