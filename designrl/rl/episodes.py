"""Episodes as data: what the learner asks a rollout worker for and what comes back, and the
plain worker that answers (one simulator, one PyBullet client). ``designrl.runtime.ray_pool``
runs it inside Ray actors; tests use it directly through ``LocalPool``.

Courses are built where they are simulated. A request may ask its worker to prepare the
course of a later episode after its own work: the worker generates that course, keeps its
height map, and returns only the small observation grid, from which the learner chooses the
design; the simulation request that follows goes to the same worker and finds the course
built. Nothing larger than a grid crosses the wire, and the learner generates no training course.
"""

from __future__ import annotations

import os
import socket
import time
from collections import OrderedDict
from dataclasses import dataclass
from enum import StrEnum
from typing import Protocol

import numpy as np

from designrl.config.schema import ControllerConfig, TerrainConfig
from designrl.sim.design import Design, DesignSpace
from designrl.sim.factory import SimulatorSections, make_simulator
from designrl.sim.modular_policy import ModularPolicy, PolicyShape
from designrl.sim.simulator import SimulationResult, TrialResult
from designrl.sim.terrain import HeightMap, make_height_map, observation_grid


class EpisodeKind(StrEnum):
    """Why a design is simulated; results are routed by it, never by the id's sign."""

    TRAIN = "train"  # a training episode: its transitions enter replay
    VALIDATION = "validation"  # a greedy design on a held-out course, during training
    EVALUATION = "evaluation"  # a (course, design) job of `designrl evaluate` or a bench
    WARMUP = "warmup"  # starts an actor's simulator before a measurement
    PREPARE = "prepare"  # simulates nothing: only prepares a course (``prepare``)


@dataclass(frozen=True)
class CoursePreparation:
    """Build the course of training episode ``episode_id`` and return its observation grid."""

    episode_id: int
    terrain: TerrainConfig


@dataclass(frozen=True, eq=False)
class PolicyParameters:
    """Drive a request with the modular policy of these parameters (a member of
    ``train-controller``'s population) instead of the worker's own controller."""

    hidden: int
    parameters: np.ndarray
    base: ControllerConfig

    def controller(self, settings: SimulatorSections) -> ModularPolicy:
        robot = settings.robot
        shape = PolicyShape(self.hidden)
        return ModularPolicy(self.base, robot.leg, robot.wheel, shape, self.parameters)


@dataclass(frozen=True)
class EpisodeRequest:
    """Simulate ``design`` on the course ``terrain`` (a preset with its seed), then prepare
    the course in ``prepare``, if any. A ``PREPARE`` request only prepares."""

    episode_id: int
    design: str
    terrain: TerrainConfig
    trials: int
    seed: int
    kind: EpisodeKind = EpisodeKind.TRAIN
    prepare: CoursePreparation | None = None
    # A course given as data (a terrain file's map, which a worker on another machine
    # cannot read); a generated course is rebuilt from its preset and seed instead.
    height_map: HeightMap | None = None
    policy: PolicyParameters | None = None

    @staticmethod
    def preparation(prepare: CoursePreparation) -> EpisodeRequest:
        """A request that only prepares a course."""
        return EpisodeRequest(
            prepare.episode_id, "", prepare.terrain, 0, 0, EpisodeKind.PREPARE, prepare
        )


@dataclass(frozen=True)
class EpisodeResult:
    """The simulator's answer: per-trial distances and failures, and where and how long."""

    episode_id: int
    design: str
    distances: tuple[float, ...]
    failures: tuple[str | None, ...]
    sim_seconds: float
    worker: str
    kind: EpisodeKind = EpisodeKind.TRAIN
    # Where a later simulation of the prepared course finds it built (see the module doc).
    worker_index: int = 0
    prepared_id: int | None = None
    prepared_grid: np.ndarray | None = None
    # The trials alone, course and robot already built: what the simulator limit is made of.
    trial_seconds: float = 0.0
    # Wall-clock time (time.time()) the worker started on it: with ``sim_seconds``, the
    # worker's idle gaps between requests, seen from its side.
    started_at: float = 0.0
    # How many starts each trial took (more than 1 when a failed trial was retried).
    attempts: tuple[int, ...] = ()

    @property
    def reward(self) -> float:
        """Mean distance over trials: the terminal reward of the design MDP."""
        return float(np.mean(self.distances))

    def simulation(self) -> SimulationResult:
        """The trials as the simulator returned them."""
        attempts = self.attempts or (1,) * len(self.distances)
        return SimulationResult(
            self.design,
            tuple(
                TrialResult(d, f, a)
                for d, f, a in zip(self.distances, self.failures, attempts, strict=True)
            ),
        )


def course_seed(run_seed: int, episode_id: int) -> int:
    """The course of episode ``episode_id``: a seed derived from the run seed and the id."""
    return int(np.random.SeedSequence([run_seed, episode_id]).generate_state(1)[0])


class RolloutWorker:
    """Simulates completed designs; owns one simulator for its whole life, and keeps the
    courses it prepared until they are simulated."""

    # Prepared courses kept: a worker holds at most its requests in flight, and training
    # runs with a few; an evicted course is only generated again, never lost.
    KEPT_COURSES = 16

    def __init__(self, settings: SimulatorSections, worker_index: int = 0) -> None:
        self.space = DesignSpace.from_config(settings.design_space)
        self.settings = settings
        self.simulator = make_simulator(settings, self.space)
        self.index = worker_index
        self.name = f"{socket.gethostname()}:{os.getpid()}:{worker_index}"
        self._courses: OrderedDict[str, HeightMap] = OrderedDict()
        self.courses_generated = 0

    def course(self, terrain: TerrainConfig) -> HeightMap:
        """The height map of a course (generated, or read from its file), from the kept ones
        when prepared here."""
        key = repr(terrain)
        height_map = self._courses.get(key)
        if height_map is None:
            height_map = make_height_map(terrain)
            self.courses_generated += 1
            self._courses[key] = height_map
            if len(self._courses) > self.KEPT_COURSES:
                self._courses.popitem(last=False)
        else:
            self._courses.move_to_end(key)
        return height_map

    def run(self, request: EpisodeRequest) -> EpisodeResult:
        started_at = time.time()
        start = time.perf_counter()
        distances: tuple[float, ...] = ()
        failures: tuple[str | None, ...] = ()
        attempts: tuple[int, ...] = ()
        trial_seconds = 0.0
        if request.kind is not EpisodeKind.PREPARE:
            design = self.space.parse(request.design)
            height_map = request.height_map or self.course(request.terrain)
            self.simulator.set_terrain(height_map)
            self.simulator.load_robot(design)
            trials_start = time.perf_counter()
            result = self._simulate(request, design, height_map)
            trial_seconds = time.perf_counter() - trials_start
            distances = tuple(result.distances)
            failures = tuple(t.failure for t in result.trials)
            attempts = tuple(t.attempts for t in result.trials)
        grid = None
        if request.prepare is not None:
            terrain = request.prepare.terrain
            grid = observation_grid(self.course(terrain), terrain.observation)
        return EpisodeResult(
            request.episode_id,
            request.design,
            distances,
            failures,
            time.perf_counter() - start,
            self.name,
            request.kind,
            self.index,
            request.prepare.episode_id if request.prepare is not None else None,
            grid,
            trial_seconds,
            started_at,
            attempts,
        )

    def _simulate(
        self, request: EpisodeRequest, design: Design, height_map: HeightMap
    ) -> SimulationResult:
        if request.policy is None:
            return self.simulator.simulate(design, height_map, request.trials, request.seed)
        own = self.simulator.controller
        self.simulator.controller = request.policy.controller(self.settings)
        try:
            return self.simulator.simulate(design, height_map, request.trials, request.seed)
        finally:
            self.simulator.controller = own

    def close(self) -> None:
        self.simulator.close()


class EpisodePool(Protocol):
    """Workers that simulate episodes; results come back in completion order.

    A pool never loses an episode: one whose worker died is run again, so every submitted
    request comes back exactly once.
    """

    @property
    def num_workers(self) -> int: ...

    @property
    def restarts(self) -> int:
        """Worker restarts seen so far."""

    @property
    def resubmitted(self) -> int:
        """Episodes run again because their worker died."""

    def submit(self, request: EpisodeRequest, worker: int | None = None) -> None:
        """Queue a request for any worker, or for ``worker`` (an ``EpisodeResult``'s
        ``worker_index``: where the course it prepared is kept)."""

    def wait(self, timeout: float) -> list[EpisodeResult]:
        """Results finished so far (at least one unless the timeout passes first)."""

    def workers(self) -> list[str]:
        """Where the workers run (host:pid:index)."""

    def close(self) -> None: ...


class LocalPool:
    """One in-process worker, run synchronously: the pool for tests and debugging."""

    def __init__(self, settings: SimulatorSections) -> None:
        self._worker = RolloutWorker(settings)
        self._queue: list[EpisodeRequest] = []

    @property
    def num_workers(self) -> int:
        return 1

    @property
    def restarts(self) -> int:
        return 0

    @property
    def resubmitted(self) -> int:
        return 0

    def submit(self, request: EpisodeRequest, worker: int | None = None) -> None:
        self._queue.append(request)

    def wait(self, timeout: float) -> list[EpisodeResult]:
        if not self._queue:
            return []
        return [self._worker.run(self._queue.pop(0))]

    def workers(self) -> list[str]:
        return [self._worker.name]

    def close(self) -> None:
        self._worker.close()
