"""Wiring the learning components from an ``AppConfig``: each component gets its own
sections, and only this module (and the commands above it) sees the whole config."""

from __future__ import annotations

import dataclasses
import functools
from pathlib import Path

from designrl.config.schema import AppConfig
from designrl.rl.episodes import EpisodePool, EpisodeRequest, EpisodeResult, RolloutWorker
from designrl.rl.network import QNetwork
from designrl.rl.trainer import Trainer, make_network
from designrl.rl.validation import Validator
from designrl.runtime.ray_pool import RayActorPool, RayRuntime, connect
from designrl.runtime.tracking import NullTracker, Tracker
from designrl.sim.design import DesignSpace
from designrl.sim.factory import SimulatorSettings


def make_q_network(config: AppConfig, space: DesignSpace) -> QNetwork:
    return make_network(config.dqn, config.train.terrain.observation, space)


def make_trainer(
    config: AppConfig,
    space: DesignSpace,
    pool: EpisodePool,
    checkpoint_path: Path,
    tracker: Tracker | None = None,
    progress: bool = False,
) -> Trainer:
    """A trainer (with its validator, unless ``train.eval_terrains`` is 0) for ``config``."""
    tracker = tracker or NullTracker()
    trials = config.trials_per_design()
    validator = (
        Validator(
            config.train.terrain,
            config.train.eval_terrains,
            trials,
            config.seed,
            space,
            pool,
            tracker,
        )
        if config.train.eval_terrains > 0
        else None
    )
    return Trainer(
        config.train,
        config.dqn,
        config.replay,
        space,
        pool,
        checkpoint_path,
        seed=config.seed,
        trials=trials,
        recorded_config=dataclasses.asdict(config),
        validator=validator,
        tracker=tracker,
        progress=progress,
    )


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
