"""``designrl bench pipeline``: rollout throughput with one and two actors while the learner
trains, the actors' busy fraction, and the learner's update rate."""

from __future__ import annotations

import tempfile
import time
from dataclasses import replace
from pathlib import Path
from typing import Any

import numpy as np
import torch

from designrl.config.schema import AppConfig
from designrl.rl.builder import make_q_network, make_rollout_pool, make_trainer
from designrl.rl.episodes import EpisodeKind, EpisodeRequest
from designrl.rl.learner import DQNLearner
from designrl.rl.replay import PrioritizedReplay, Transition
from designrl.sim.factory import make_design_space


def _pipeline_run(config: AppConfig, actors: int, episodes: int) -> dict[str, float]:
    """Train ``episodes`` with ``actors`` warm rollout actors; steady-state figures."""
    config = replace(
        config,
        ray=replace(config.ray, num_actors=actors),
        train=replace(
            config.train,
            episodes=episodes,
            learning_starts=min(20, episodes),
            eval_terrains=0,
            checkpoint_interval=10**9,
            eval_interval=10**9,
        ),
    )
    space = make_design_space(config)
    pool, _ = make_rollout_pool(config, actors)
    try:
        # Warm every actor (process start, PyBullet client) before the clock starts.
        warm = replace(config.train.terrain, seed=0)
        for i in range(actors):
            pool.submit(EpisodeRequest(i, "lll", warm, 1, 0, EpisodeKind.WARMUP))
        got = 0
        while got < actors:
            got += len(pool.wait(timeout=60))
        with tempfile.TemporaryDirectory() as folder:
            trainer = make_trainer(config, space, pool, Path(folder) / "checkpoint.pt")
            summary = trainer.run()
    finally:
        pool.close()
    return {
        "evals_per_s": summary.evals_per_s,
        "actor_utilization": summary.actor_utilization,
        "episodes": float(summary.episodes),
        "updates": float(summary.updates),
    }


def _learner_updates_per_s(config: AppConfig, updates: int = 200) -> float:
    space = make_design_space(config)
    shape = config.train.terrain.observation.shape
    replay = PrioritizedReplay(4096, (shape[0], shape[1]), space.state_size, seed=0)
    rng = np.random.default_rng(0)
    replay.add(
        [
            Transition(
                rng.uniform(0, 0.1, (shape[0], shape[1])).astype(np.float32),
                space.encode([]),
                int(rng.integers(3)),
                float(rng.uniform(0, 10)),
                space.encode([0]),
                bool(i % 3 == 2),
                i // 3,
            )
            for i in range(3000)
        ]
    )
    torch.set_num_threads(1)
    learner = DQNLearner(make_q_network(config, space), config.dqn)
    start = time.perf_counter()
    for _ in range(updates):
        batch = replay.sample(config.dqn.batch_size, 0.5)
        _, errors = learner.update(batch)
        replay.update_priorities(batch.indices, errors)
    return updates / (time.perf_counter() - start)


def bench_pipeline(config: AppConfig, evals_per_actor: int = 40) -> dict[str, Any]:
    """Rollout throughput with one and two actors while the learner trains as configured,
    the actors' busy fraction, and the learner's update rate on one core."""
    torch.set_num_threads(1)
    # The same episodes (courses and seeds) in both runs, so only the actor count differs.
    one = _pipeline_run(config, 1, 2 * evals_per_actor)
    two = _pipeline_run(config, 2, 2 * evals_per_actor)
    return {
        "trials_per_episode": config.trials_per_design(),
        "control_steps": config.sim.control_steps,
        "evals_per_s_1_actor": round(one["evals_per_s"], 3),
        "evals_per_s_2_actors": round(two["evals_per_s"], 3),
        "scaling_2_vs_1": round(two["evals_per_s"] / one["evals_per_s"], 3),
        "actor_utilization": round(two["actor_utilization"], 3),
        "actor_utilization_1_actor": round(one["actor_utilization"], 3),
        "learner_updates_per_s": round(_learner_updates_per_s(config), 1),
        "targets": {"scaling_2_vs_1": 1.8, "actor_utilization": 0.9},
    }
