"""Wiring the learning components from an ``AppConfig``: each component gets its own
sections, and only this module, ``designrl.rl.rollouts`` (the pool) and the commands above
them see the whole config."""

from __future__ import annotations

import dataclasses
from collections.abc import Callable
from pathlib import Path
from typing import Any

from designrl.config.schema import AppConfig
from designrl.rl.episodes import EpisodePool
from designrl.rl.network import QNetwork
from designrl.rl.resume_checks import CONTROLLER_IDENTITY, SIMULATION_REVISION_KEY
from designrl.rl.trainer import Trainer, check_mirror, make_network
from designrl.rl.validation import Validator
from designrl.runtime.tracking import NullTracker, Tracker
from designrl.sim.cache import SIMULATION_REVISION
from designrl.sim.controllers import controller_identity
from designrl.sim.design import DesignSpace


def recorded_config(config: AppConfig) -> dict[str, Any]:
    """The resolved config a run records, with its controller's identity (a learned
    policy's hash: its path alone does not say what drove) and the simulator revision."""
    return {
        **dataclasses.asdict(config),
        CONTROLLER_IDENTITY: controller_identity(config.controller),
        SIMULATION_REVISION_KEY: SIMULATION_REVISION,
    }


def make_q_network(config: AppConfig, space: DesignSpace) -> QNetwork:
    return make_network(config.dqn, config.train.terrain.observation, space)


def make_trainer(
    config: AppConfig,
    space: DesignSpace,
    pool: EpisodePool,
    checkpoint_path: Path,
    tracker: Tracker | None = None,
    progress: bool = False,
    on_first_episode: Callable[[], None] | None = None,
) -> Trainer:
    """A trainer (with its validator, unless ``train.eval_terrains`` is 0) for ``config``."""
    check_mirror(config.train, space, config.robot)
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
        recorded_config=recorded_config(config),
        validator=validator,
        tracker=tracker,
        progress=progress,
        on_first_episode=on_first_episode,
    )
