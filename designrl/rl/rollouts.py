"""The rollout pool from an ``AppConfig``: Ray actors, each owning a ``RolloutWorker``.

Apart from the trainer so that commands which only simulate (``designrl rank``) start
without importing torch."""

from __future__ import annotations

import functools

from designrl.config.schema import AppConfig
from designrl.rl.episodes import EpisodeRequest, EpisodeResult, RolloutWorker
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
