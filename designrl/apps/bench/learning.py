"""``designrl bench learning``: does the learner learn? Terminal Q-values after training on a
few fixed courses, against exhaustive simulation of the same courses."""

from __future__ import annotations

import tempfile
import time
from dataclasses import replace
from pathlib import Path
from typing import Any

import numpy as np

from designrl.config.schema import AppConfig
from designrl.rl.builder import make_trainer
from designrl.rl.episodes import EpisodeKind, EpisodeRequest
from designrl.rl.rollouts import make_rollout_pool
from designrl.select.sampling import greedy_design, terminal_q
from designrl.sim.factory import make_design_space
from designrl.sim.terrain import make_height_map, observation_grid


def bench_learning(config: AppConfig, courses: int = 4, episodes: int = 1500) -> dict[str, Any]:
    """Does the learner learn? Train on a small fixed set of courses, then compare every
    design's terminal Q-value with its exhaustively simulated mean on each course."""
    config = replace(
        config,
        train=replace(
            config.train,
            episodes=episodes,
            course_pool=courses,
            eval_terrains=0,
            checkpoint_interval=10**9,
            eval_interval=10**9,
        ),
    )
    space = make_design_space(config)
    pool, _ = make_rollout_pool(config)
    try:
        with tempfile.TemporaryDirectory() as folder:
            trainer = make_trainer(
                config, space, pool, Path(folder) / "checkpoint.pt", progress=True
            )
            start = time.perf_counter()
            summary = trainer.run()
            train_s = time.perf_counter() - start
        # Ground truth: every valid design on every course, 3 trials, on the same pool.
        seeds = [trainer.episode_course_seed(k) for k in range(courses)]
        terrains = [replace(config.train.terrain, seed=s) for s in seeds]
        valid = space.valid_designs()
        request_id = 0
        index: dict[int, tuple[int, str]] = {}
        for k, terrain in enumerate(terrains):
            for design in valid:
                pool.submit(
                    EpisodeRequest(
                        request_id, str(design), terrain, 3, 12345 + k, EpisodeKind.EVALUATION
                    )
                )
                index[request_id] = (k, str(design))
                request_id += 1
        truth: dict[tuple[int, str], float] = {}
        while len(truth) < len(index):
            for result in pool.wait(timeout=30):
                truth[index[result.episode_id]] = result.reward
    finally:
        pool.close()
    network = trainer.learner.trained
    per_course = []
    for k, terrain in enumerate(terrains):
        height_map = make_height_map(terrain)
        grid = observation_grid(height_map, terrain.observation)
        estimates = terminal_q(network, space, grid)
        simulated = {d: truth[(k, d)] for (kk, d) in truth if kk == k}
        best = max(simulated, key=simulated.__getitem__)
        greedy = str(greedy_design(network, space, grid))
        errors = [abs(estimates[space.parse(d)] - m) for d, m in simulated.items()]
        invalid = [q for d, q in estimates.items() if not space.is_valid(d)]
        per_course.append(
            {
                "tallest_block_m": round(height_map.max_height, 3),
                "simulated_best": best,
                "simulated_best_m": round(simulated[best], 2),
                "greedy": greedy,
                "greedy_simulated_m": round(simulated.get(greedy, -10.0), 2),
                "valid_mae_m": round(float(np.mean(errors)), 3),
                "invalid_q_mean": round(float(np.mean(invalid)), 3),
            }
        )
    return {
        "courses": courses,
        "episodes": summary.episodes,
        "updates": summary.updates,
        "train_s": round(train_s, 1),
        "greedy_is_best": sum(c["greedy"] == c["simulated_best"] for c in per_course),
        "valid_mae_m": round(float(np.mean([c["valid_mae_m"] for c in per_course])), 3),
        "invalid_q_mean": round(float(np.mean([c["invalid_q_mean"] for c in per_course])), 3),
        "per_course": per_course,
    }
