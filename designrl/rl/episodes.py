"""Episodes as data: what the learner asks a rollout worker for and what comes back, and the
plain worker that answers (one simulator, one PyBullet client). ``designrl.runtime.ray_pool``
runs it inside Ray actors; tests use it directly through ``LocalPool``."""

from __future__ import annotations

import os
import socket
import time
from dataclasses import dataclass
from enum import StrEnum
from typing import Protocol

import numpy as np

from designrl.config.schema import TerrainConfig
from designrl.sim.design import DesignSpace
from designrl.sim.factory import SimulatorSections, make_simulator
from designrl.sim.terrain import generate_height_map


class EpisodeKind(StrEnum):
    """Why a design is simulated; results are routed by it, never by the id's sign."""

    TRAIN = "train"  # a training episode: its transitions enter replay
    VALIDATION = "validation"  # a greedy design on a held-out course, during training
    EVALUATION = "evaluation"  # a (course, design) job of `designrl evaluate` or a bench
    WARMUP = "warmup"  # starts an actor's simulator before a measurement


@dataclass(frozen=True)
class EpisodeRequest:
    """Simulate ``design`` on the course ``terrain`` (a preset with its seed)."""

    episode_id: int
    design: str
    terrain: TerrainConfig
    trials: int
    seed: int
    kind: EpisodeKind = EpisodeKind.TRAIN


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

    @property
    def reward(self) -> float:
        """Mean distance over trials: the terminal reward of the design MDP."""
        return float(np.mean(self.distances))


def course_seed(run_seed: int, episode_id: int) -> int:
    """The course of episode ``episode_id``: a seed derived from the run seed and the id."""
    return int(np.random.SeedSequence([run_seed, episode_id]).generate_state(1)[0])


class RolloutWorker:
    """Simulates completed designs; owns one simulator for its whole life."""

    def __init__(self, settings: SimulatorSections, worker_index: int = 0) -> None:
        self.space = DesignSpace.from_config(settings.design_space)
        self.simulator = make_simulator(settings, self.space)
        self.name = f"{socket.gethostname()}:{os.getpid()}:{worker_index}"

    def run(self, request: EpisodeRequest) -> EpisodeResult:
        start = time.perf_counter()
        design = self.space.parse(request.design)
        height_map = generate_height_map(request.terrain)
        result = self.simulator.simulate(design, height_map, request.trials, request.seed)
        return EpisodeResult(
            request.episode_id,
            request.design,
            tuple(result.distances),
            tuple(t.failure for t in result.trials),
            time.perf_counter() - start,
            self.name,
            request.kind,
        )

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

    def submit(self, request: EpisodeRequest) -> None: ...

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

    def submit(self, request: EpisodeRequest) -> None:
        self._queue.append(request)

    def wait(self, timeout: float) -> list[EpisodeResult]:
        if not self._queue:
            return []
        return [self._worker.run(self._queue.pop(0))]

    def workers(self) -> list[str]:
        return [self._worker.name]

    def close(self) -> None:
        self._worker.close()
