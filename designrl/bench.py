"""Benchmarks (``designrl bench <name>``), each returning a JSON-ready dict of figures."""

from __future__ import annotations

import statistics
import time
from pathlib import Path
from typing import Any

import numpy as np

from designrl.config import AppConfig
from designrl.control import JointCommands
from designrl.factory import make_design_space, make_evaluator
from designrl.sim import Evaluator
from designrl.terrain import HeightMap, make_height_map

SIM_DESIGNS = ("lll", "lwl", "wll", "www", "wnw", "lnw")


class _Recorder:
    """Wraps a controller and keeps the commands it gave, for the bare replay."""

    def __init__(self, inner: Any) -> None:
        self.inner = inner
        self.commands: list[JointCommands] = []

    def reset(self, modules: Any) -> None:
        self.inner.reset(modules)

    def nominal(self) -> JointCommands:
        return self.inner.nominal()

    def standing_height(self) -> float:
        return float(self.inner.standing_height())

    def act(self, state: Any) -> JointCommands:
        command = self.inner.act(state)
        self.commands.append(command)
        return command


def _bare_replay(
    evaluator: Evaluator, design_text: str, commands: list[JointCommands], seed: int
) -> float:
    """The physical limit: same robot, terrain, start state and commands, no controller,
    no state reads or checks; seconds for one trial."""
    space = evaluator.space
    robot = evaluator.load_robot(space.parse(design_text))
    client, sim = evaluator.client, evaluator.sim
    rng = np.random.default_rng(seed)
    start = time.perf_counter()
    evaluator._reset(robot, rng)
    for command in commands:
        evaluator.apply_commands(robot, command)
        for _ in range(sim.physics_substeps):
            client.stepSimulation()
    return time.perf_counter() - start


def _edge_error(evaluator: Evaluator, height_map: HeightMap) -> float:
    """Largest gap (m) between the collision surface and the height map at cell centres next
    to a height change: where boxes and a heightfield differ."""
    heights = height_map.heights
    edges = np.zeros_like(heights, dtype=bool)
    edges[1:, :] |= heights[1:, :] != heights[:-1, :]
    edges[:-1, :] |= heights[1:, :] != heights[:-1, :]
    ii, jj = np.nonzero(edges)
    if ii.size == 0:
        return 0.0
    pick = np.random.default_rng(0).choice(ii.size, size=min(2000, ii.size), replace=False)
    cell, (ox, oy) = height_map.cell_size, height_map.origin
    xs = ox + (ii[pick] + 0.5) * cell
    ys = oy + (jj[pick] + 0.5) * cell
    hits = evaluator.client.rayTestBatch(
        [(x, y, 2.0) for x, y in zip(xs, ys, strict=True)],
        [(x, y, -2.0) for x, y in zip(xs, ys, strict=True)],
    )
    # Rays that hit the robot, not the ground, are left out.
    terrain = set(evaluator.terrain_bodies)
    on_ground = np.array([h[0] in terrain for h in hits])
    measured = np.array([h[3][2] for h in hits])
    truth = heights[ii[pick], jj[pick]]
    return float(np.max(np.abs(measured - truth)[on_ground]))


def _time_collision_mode(config: AppConfig, mode: str, repeats: int) -> dict[str, Any]:
    config.sim.collision = mode
    space = make_design_space(config)
    height_map = make_height_map(config.terrain)
    trial_s: list[float] = []
    bare_s: list[float] = []
    with make_evaluator(config, space) as evaluator:
        recorder = _Recorder(evaluator.controller)
        evaluator.controller = recorder
        build_start = time.perf_counter()
        evaluator.set_terrain(height_map)
        build_s = time.perf_counter() - build_start
        for design_text in SIM_DESIGNS:
            design = space.parse(design_text)
            evaluator.evaluate(design, height_map, 1, 0)  # load the robot; warm caches
            for repeat in range(repeats):
                recorder.commands = []
                start = time.perf_counter()
                evaluator.evaluate(design, height_map, 1, repeat)
                trial_s.append(time.perf_counter() - start)
                bare_s.append(_bare_replay(evaluator, design_text, recorder.commands, repeat))
        edge_error = _edge_error(evaluator, height_map)
    ratios = [t / b for t, b in zip(trial_s, bare_s, strict=True)]
    return {
        "trial_s_median": round(statistics.median(trial_s), 4),
        "bare_s_median": round(statistics.median(bare_s), 4),
        "overhead_ratio": round(statistics.median(ratios), 4),
        "terrain_build_s": round(build_s, 4),
        "edge_error_m": round(edge_error, 4),
    }


def bench_sim(config: AppConfig, repeats: int = 5) -> dict[str, Any]:
    """Seconds per 150-step trial and the evaluator's cost over bare PyBullet stepping.

    One process, one core. Trials of several designs on the configured terrain (``mid`` by
    default); the ratio is the median of per-trial ratios against an exact replay of the
    same commands from the same start.
    """
    boxes = _time_collision_mode(config, "boxes", repeats)
    heightfield = _time_collision_mode(config, "heightfield", max(2, repeats // 2))
    return {
        "terrain": f"{config.terrain.name} seed {config.terrain.seed}",
        "designs": list(SIM_DESIGNS),
        "trials_per_design": repeats,
        "control_steps": config.sim.control_steps,
        "physics_steps_per_trial": (config.sim.control_steps + config.sim.settle_steps)
        * config.sim.physics_substeps,
        "trial_s_median": boxes["trial_s_median"],
        "overhead_ratio": boxes["overhead_ratio"],
        "targets": {"trial_s_median": 0.25, "overhead_ratio": 1.10},
        "collision": {"boxes": boxes, "heightfield": heightfield},
    }


def _pipeline_run(config: AppConfig, actors: int, episodes: int) -> dict[str, float]:
    """Train ``episodes`` with ``actors`` warm rollout actors; steady-state figures."""
    from dataclasses import replace as dc_replace

    from designrl.distributed import RayActorPool, connect
    from designrl.rollout import EpisodeRequest
    from designrl.training import Trainer

    config = dc_replace(
        config,
        ray=dc_replace(config.ray, num_actors=actors),
        train=dc_replace(
            config.train,
            episodes=episodes,
            learning_starts=min(20, episodes),
            eval_terrains=0,
            checkpoint_interval=10**9,
            eval_interval=10**9,
        ),
    )
    connect(config.ray)
    space = make_design_space(config)
    pool = RayActorPool(config, actors, config.train.in_flight_per_actor)
    try:
        # Warm every actor (process start, PyBullet client) before the clock starts.
        warm = dc_replace(config.train.terrain, seed=0)
        for i in range(actors):
            pool.submit(EpisodeRequest(-1 - i, "lll", warm, 1, 0))
        got = 0
        while got < actors:
            got += len(pool.wait(timeout=60))
        import tempfile

        with tempfile.TemporaryDirectory() as folder:
            trainer = Trainer(config, space, pool, Path(folder) / "checkpoint.pt")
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
    import torch

    from designrl.learner import DQNLearner
    from designrl.replay import PrioritizedReplay, Transition
    from designrl.training import make_network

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
    learner = DQNLearner(make_network(config, space), config.dqn)
    start = time.perf_counter()
    for _ in range(updates):
        batch = replay.sample(config.dqn.batch_size, 0.5)
        _, errors = learner.update(batch)
        replay.update_priorities(batch.indices, errors)
    return updates / (time.perf_counter() - start)


def bench_pipeline(config: AppConfig, evals_per_actor: int = 40) -> dict[str, Any]:
    """Rollout throughput with one and two actors while the learner trains as configured,
    the actors' busy fraction, and the learner's update rate on one core."""
    import torch

    torch.set_num_threads(1)
    # The same episodes (courses and seeds) in both runs, so only the actor count differs.
    one = _pipeline_run(config, 1, 2 * evals_per_actor)
    two = _pipeline_run(config, 2, 2 * evals_per_actor)
    return {
        "trials_per_episode": config.trials if config.trials is not None else config.sim.trials,
        "control_steps": config.sim.control_steps,
        "evals_per_s_1_actor": round(one["evals_per_s"], 3),
        "evals_per_s_2_actors": round(two["evals_per_s"], 3),
        "scaling_2_vs_1": round(two["evals_per_s"] / one["evals_per_s"], 3),
        "actor_utilization": round(two["actor_utilization"], 3),
        "actor_utilization_1_actor": round(one["actor_utilization"], 3),
        "learner_updates_per_s": round(_learner_updates_per_s(config), 1),
        "targets": {"scaling_2_vs_1": 1.8, "actor_utilization": 0.9},
    }


def bench_learning(config: AppConfig, courses: int = 4, episodes: int = 1500) -> dict[str, Any]:
    """Does the learner learn? Train on a small fixed set of courses, then compare every
    design's terminal Q-value with its exhaustively simulated mean on each course."""
    import tempfile
    from dataclasses import replace as dc_replace

    from designrl.distributed import make_pool
    from designrl.rollout import EpisodeRequest
    from designrl.selection import greedy_design, terminal_q
    from designrl.terrain import observation_grid
    from designrl.training import Trainer

    config = dc_replace(
        config,
        train=dc_replace(
            config.train,
            episodes=episodes,
            course_pool=courses,
            eval_terrains=0,
            checkpoint_interval=10**9,
            eval_interval=10**9,
        ),
    )
    space = make_design_space(config)
    pool, _ = make_pool(config)
    try:
        with tempfile.TemporaryDirectory() as folder:
            trainer = Trainer(config, space, pool, Path(folder) / "checkpoint.pt", progress=True)
            start = time.perf_counter()
            summary = trainer.run()
            train_s = time.perf_counter() - start
        # Ground truth: every valid design on every course, 3 trials, on the same pool.
        seeds = [trainer.episode_course_seed(k) for k in range(courses)]
        terrains = [dc_replace(config.train.terrain, seed=s) for s in seeds]
        valid = space.valid_designs()
        request_id = 0
        index: dict[int, tuple[int, str]] = {}
        for k, terrain in enumerate(terrains):
            for design in valid:
                pool.submit(EpisodeRequest(request_id, str(design), terrain, 3, 12345 + k))
                index[request_id] = (k, str(design))
                request_id += 1
        truth: dict[tuple[int, str], float] = {}
        while len(truth) < len(index):
            for result in pool.wait(timeout=30):
                truth[index[result.episode_id]] = result.reward
    finally:
        pool.close()
    network = trainer.learner.online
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


def bench_select(config: AppConfig, repeats: int = 200) -> dict[str, Any]:
    """Selection for one new terrain (M samples, one core) against simulating every valid
    design with the configured trials on the same terrain (one core)."""
    import torch

    from designrl.inference import check_compatible, load_selector
    from designrl.reference import reference_checkpoint
    from designrl.selection import sampling_tree
    from designrl.terrain import observation_grid

    torch.set_num_threads(1)
    source = config.checkpoint or str(reference_checkpoint())
    selector = load_selector(source, config.logger)
    space = make_design_space(config)
    check_compatible(selector, space, config.terrain.observation)
    height_map = make_height_map(config.terrain)
    grid = observation_grid(height_map, config.terrain.observation)
    rng = np.random.default_rng(0)
    for _ in range(10):  # warm-up
        sampling_tree(selector.network, space, grid, config.samples, rng=rng)
    times = []
    for _ in range(repeats):
        start = time.perf_counter()
        sampling_tree(selector.network, space, grid, config.samples, rng=rng)
        times.append(time.perf_counter() - start)
    trials = config.trials if config.trials is not None else config.sim.trials
    with make_evaluator(config, space) as evaluator:
        start = time.perf_counter()
        for design in space.valid_designs():
            evaluator.evaluate(design, height_map, trials, config.seed)
        exhaustive_s = time.perf_counter() - start
    select_ms = statistics.median(times) * 1000
    return {
        "checkpoint": selector.source,
        "terrain": f"{config.terrain.name} seed {config.terrain.seed}",
        "samples": config.samples,
        "select_ms_median": round(select_ms, 3),
        "select_ms_p90": round(float(np.percentile(times, 90)) * 1000, 3),
        "exhaustive_sim_s": round(exhaustive_s, 2),
        "designs_simulated": len(space.valid_designs()),
        "trials_per_design": trials,
        "speedup": round(exhaustive_s / (select_ms / 1000)),
        "targets": {"select_ms_median": 10, "speedup": 1000},
    }
