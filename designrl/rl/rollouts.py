"""The rollout pool from an ``AppConfig``: Ray actors, each owning a ``RolloutWorker``.

Apart from the trainer so that commands which only simulate (``designrl rank``) start
without importing torch."""

from __future__ import annotations

import functools
from collections.abc import Callable

from designrl.config.schema import AppConfig
from designrl.rl.episodes import EpisodePool, EpisodeRequest, EpisodeResult, RolloutWorker
from designrl.runtime.ray_pool import RayActorPool, RayRuntime, connect
from designrl.sim.factory import SimulatorSettings

RolloutPool = RayActorPool[EpisodeRequest, EpisodeResult]


def make_rollout_pool(
    config: AppConfig, num_actors: int | None = None
) -> tuple[RolloutPool, RayRuntime]:
    """Connect to Ray and start one rollout actor per CPU (or ``ray.num_actors``); each
    actor builds its own simulator from the settings it is sent."""
    runtime = connect(config.ray)
    actors = num_actors or config.ray.num_actors or runtime.cpus
    settings = SimulatorSettings.of(config)
    pool: RolloutPool = RayActorPool(
        functools.partial(RolloutWorker, settings),
        actors,
        config.train.in_flight_per_actor,
        config.ray.max_restarts,
    )
    return pool, runtime


def make_ranking_pool(config: AppConfig, designs: int) -> RolloutPool:
    """The pool that ranks ``designs`` designs on a course: ``ray.num_actors`` actors (never
    more than there are designs), or one per CPU."""
    pool, _ = make_rollout_pool(config, min(designs, config.ray.num_actors or 0) or None)
    return pool


class PoolOnDemand:
    """An ``EpisodePool`` that starts its actors on the first request, so a command whose
    simulations the cache answers whole (a second ``evaluate`` of the same courses) never
    starts Ray."""

    def __init__(self, start: Callable[[], EpisodePool]) -> None:
        self._start = start
        self._pool: EpisodePool | None = None

    @property
    def started(self) -> bool:
        return self._pool is not None

    def _started(self) -> EpisodePool:
        if self._pool is None:
            self._pool = self._start()
        return self._pool

    @property
    def num_workers(self) -> int:
        return self._started().num_workers

    @property
    def restarts(self) -> int:
        return self._pool.restarts if self._pool else 0

    @property
    def resubmitted(self) -> int:
        return self._pool.resubmitted if self._pool else 0

    def submit(self, request: EpisodeRequest, worker: int | None = None) -> None:
        self._started().submit(request, worker)

    def wait(self, timeout: float) -> list[EpisodeResult]:
        return self._pool.wait(timeout) if self._pool else []

    def workers(self) -> list[str]:
        return self._pool.workers() if self._pool else []

    def close(self) -> None:
        if self._pool is not None:
            self._pool.close()
