"""``designrl bench pipeline``: training throughput against the simulator's own limit, and
how many actors one learner could feed.

All in one run, on the same episodes:

1. Training with 1 actor, then with 2, the learner as configured (its default replay
   ratio). Figures are steady state: the episodes finished between the first and last
   tenth of the run, so start-up and the last stragglers do not count.
2. The limit: the 2-actor run's episodes (same designs, courses and trial seeds) simulated
   again on both actors with no learner at all (as ``designrl evaluate`` and ``rank`` use
   the pool, so this is also their throughput), each actor timing the trials alone (course
   and robot already built). Two cores can do no more than ``actors / trial seconds per
   episode``; every throughput figure is also given as a ratio of it. Both actors run at
   once, so what two simulators cost each other (memory, caches) is in the limit too.
   The 2-actor run is then repeated with ``train.deterministic=true``, for its cost, and
   on an oversubscribed runtime (four actors per core): does the learner keep every actor's
   queue non-empty, and does every episode enter replay once?
3. Where the CPU went during the 2-actor run: the learner, the actors, Ray's own processes
   and anything else on the machine (a loaded machine shows up here).
4. Start-up: ``designrl train experiment=quick`` in a fresh process and folder (a new
   MLflow store, a new embedded Ray runtime), and the seconds from its start to each of its
   start-up lines, the first finished episode among them.
5. The learner alone against an instant pool (every request answered at once with real
   observation grids and distances): the episodes/s it ingests and the updates/s it makes at
   the configured replay ratio, and from that the actors it could keep busy at this
   simulator's speed.
"""

from __future__ import annotations

import itertools
import os
import subprocess
import sys
import tempfile
import time
from collections.abc import Sequence
from dataclasses import replace
from pathlib import Path
from typing import Any

import numpy as np
import torch
from tqdm import tqdm

from designrl.apps.bench.cpu import cores_by_role, cpu_seconds_by_role
from designrl.apps.startup import parse_stage_lines
from designrl.config.schema import AppConfig
from designrl.rl.builder import make_trainer
from designrl.rl.episodes import EpisodeKind, EpisodePool, EpisodeRequest, EpisodeResult
from designrl.rl.rollouts import RolloutPool, make_rollout_pool
from designrl.rl.trainer import Trainer
from designrl.runtime.ray_pool import disconnect
from designrl.sim.factory import make_design_space
from designrl.sim.terrain import generate_height_map, observation_grid

TARGETS = {"train_vs_limit": 0.9, "scaling_2_vs_1": 1.85, "actor_utilization": 0.95}
ACTORS_PER_LEARNER_TARGET = 64
FIRST_EPISODE_TARGET_S = 8.0


class _Recording:
    """A pool that remembers the training requests sent and when each result came back."""

    def __init__(self, pool: EpisodePool) -> None:
        self.pool = pool
        self.requests: list[EpisodeRequest] = []
        self.arrivals: list[tuple[float, EpisodeResult]] = []  # training episodes
        self.work: list[EpisodeResult] = []  # everything the actors did for training

    @property
    def num_workers(self) -> int:
        return self.pool.num_workers

    @property
    def restarts(self) -> int:
        return self.pool.restarts

    @property
    def resubmitted(self) -> int:
        return self.pool.resubmitted

    def submit(self, request: EpisodeRequest, worker: int | None = None) -> None:
        if request.kind is EpisodeKind.TRAIN:
            self.requests.append(request)
        self.pool.submit(request, worker)

    def wait(self, timeout: float) -> list[EpisodeResult]:
        results = self.pool.wait(timeout)
        now = time.perf_counter()
        self.arrivals += [(now, r) for r in results if r.kind is EpisodeKind.TRAIN]
        self.work += [r for r in results if r.kind in (EpisodeKind.TRAIN, EpisodeKind.PREPARE)]
        return results

    def workers(self) -> list[str]:
        return self.pool.workers()

    def close(self) -> None:
        self.pool.close()

    def steady_state(self) -> dict[str, float]:
        """Evaluations/s and the actors' busy fraction between the first and last tenth."""
        times = [t for t, _ in self.arrivals]
        first, last = len(times) // 10, len(times) - 1 - len(times) // 10
        window = max(times[last] - times[first], 1e-9)
        return {
            "evals_per_s": (last - first) / window,
            "actor_utilization": 1
            - self.gap_fraction(
                self.arrivals[first][1].started_at, self.arrivals[last][1].started_at
            ),
            "window_s": window,
        }

    def gap_fraction(self, since: float, until: float) -> float:
        """From the actors' side: the share of their time between two moments (wall clock)
        spent between requests, waiting for work."""
        by_worker: dict[int, list[EpisodeResult]] = {}
        for result in self.work:
            if since <= result.started_at <= until:
                by_worker.setdefault(result.worker_index, []).append(result)
        idle = span = 0.0
        for results in by_worker.values():
            results.sort(key=lambda r: r.started_at)
            span += results[-1].started_at + results[-1].sim_seconds - results[0].started_at
            idle += sum(
                max(b.started_at - (a.started_at + a.sim_seconds), 0.0)
                for a, b in itertools.pairwise(results)
            )
        return idle / max(span, 1e-9)


def _bench_config(config: AppConfig, episodes: int) -> AppConfig:
    """The configured training, with no validation or checkpoints in the way."""
    return replace(
        config,
        train=replace(
            config.train,
            episodes=episodes,
            learning_starts=min(config.train.learning_starts, episodes // 4),
            eval_terrains=0,
            checkpoint_interval=10**9,
            eval_interval=10**9,
        ),
    )


def _warm(pool: RolloutPool, config: AppConfig) -> None:
    """Start every actor's simulator before a clock starts."""
    warm = replace(config.train.terrain, seed=0)
    for i in range(pool.num_workers):
        pool.submit(EpisodeRequest(i, "lll", warm, 1, 0, EpisodeKind.WARMUP), worker=i)
    got = 0
    while got < pool.num_workers:
        got += len(pool.wait(timeout=60))


def _train(config: AppConfig, pool: EpisodePool) -> tuple[_Recording, float, Trainer]:
    recording = _Recording(pool)
    with tempfile.TemporaryDirectory() as folder:
        trainer = make_trainer(config, make_design_space(config), recording, Path(folder) / "c.pt")
        start = time.perf_counter()
        trainer.run()
    return recording, time.perf_counter() - start, trainer


def _oversubscribed(config: AppConfig, episodes: int) -> dict[str, Any]:
    """More actors than cores: a runtime that claims four CPUs per core (or the cluster
    configured), one actor per claimed CPU. Evaluations/s cannot rise (the cores are the
    same); what is measured is whether the learner keeps every actor's queue non-empty,
    and that every episode enters replay once."""
    cores = os.cpu_count() or 1
    embedded = not (config.ray.address or os.environ.get("RAY_ADDRESS"))
    if embedded:
        disconnect()  # the earlier phases' runtime claims one CPU per core
        config = replace(config, ray=replace(config.ray, num_cpus=4 * cores, num_actors=None))
    pool, _ = make_rollout_pool(config)
    actors = pool.num_workers
    try:
        _warm(pool, config)
        recording, _, trainer = _train(config, pool)
    finally:
        pool.close()
        if embedded:
            disconnect()
    ids = trainer.replay.episode_id[: len(trainer.replay)]
    steady = recording.steady_state()
    return {
        "cores": cores,
        "actors": actors,
        "evals_per_s": round(steady["evals_per_s"], 3),
        "actor_utilization": round(steady["actor_utilization"], 3),
        "episodes_in_replay_once": bool(
            np.array_equal(
                np.bincount(ids, minlength=episodes), np.full(episodes, trainer.space.n_slots)
            )
        ),
    }


def _bare_trials(
    pool: RolloutPool, requests: Sequence[EpisodeRequest]
) -> tuple[list[float], float]:
    """Trial seconds of each request's episode, simulated with no learner (as
    ``designrl evaluate`` and ``rank`` use the pool), and the evaluations/s of doing so."""
    start = time.perf_counter()
    for request in requests:
        pool.submit(replace(request, kind=EpisodeKind.EVALUATION, prepare=None))
    seconds: list[float] = []
    while len(seconds) < len(requests):
        seconds += [r.trial_seconds for r in pool.wait(timeout=120)]
    return seconds, len(requests) / (time.perf_counter() - start)


class _InstantPool:
    """Answers every request at once: real observation grids and distances, no simulation."""

    def __init__(self, workers: int, grids: list[np.ndarray], distances: list[float]) -> None:
        self._workers = workers
        self._grids = grids
        self._distances = itertools.cycle(distances)
        self._queue: list[tuple[EpisodeRequest, int | None]] = []
        self._next_worker = itertools.cycle(range(workers))

    @property
    def num_workers(self) -> int:
        return self._workers

    @property
    def restarts(self) -> int:
        return 0

    @property
    def resubmitted(self) -> int:
        return 0

    def submit(self, request: EpisodeRequest, worker: int | None = None) -> None:
        self._queue.append((request, worker))

    def wait(self, timeout: float) -> list[EpisodeResult]:
        results = []
        for request, worker in self._queue:
            simulated = request.kind is not EpisodeKind.PREPARE
            distances = tuple(next(self._distances) for _ in range(request.trials))
            prepared = request.prepare
            results.append(
                EpisodeResult(
                    request.episode_id,
                    request.design,
                    distances if simulated else (),
                    (None,) * len(distances) if simulated else (),
                    0.0,
                    "instant",
                    request.kind,
                    next(self._next_worker) if worker is None else worker,
                    prepared.episode_id if prepared is not None else None,
                    self._grids[prepared.episode_id % len(self._grids)]
                    if prepared is not None
                    else None,
                )
            )
        self._queue = []
        return results

    def workers(self) -> list[str]:
        return ["instant"] * self._workers

    def close(self) -> None:
        pass


def _learner_capacity(
    config: AppConfig, distances: list[float], episode_seconds: float, episodes: int
) -> dict[str, Any]:
    """The learner alone, fed by an instant pool that claims 64 actors: as configured (one
    torch thread: it shares the machine with actors), and with every core of this machine
    (a learner node of its own, ``train.learner_threads``)."""
    cores = os.cpu_count() or 1
    alone = replace(config, train=replace(config.train, learner_threads=cores))
    try:
        return {
            **_learner_rate(config, distances, episode_seconds, episodes),
            f"with_{cores}_threads": _learner_rate(alone, distances, episode_seconds, episodes),
        }
    finally:
        torch.set_num_threads(1)


def _learner_rate(
    config: AppConfig, distances: list[float], episode_seconds: float, episodes: int
) -> dict[str, float]:
    observation = config.train.terrain.observation
    grids = [
        observation_grid(generate_height_map(replace(config.train.terrain, seed=k)), observation)
        for k in range(64)
    ]
    pool = _InstantPool(ACTORS_PER_LEARNER_TARGET, grids, distances)
    recording, _, _ = _train(_bench_config(config, episodes), pool)
    steady = recording.steady_state()
    eps = steady["evals_per_s"]
    return {
        "episodes": episodes,
        "episodes_per_s": round(eps, 1),
        "updates_per_s": round(eps * config.dqn.updates_per_episode, 1),
        "updates_per_episode": config.dqn.updates_per_episode,
        "learner_threads": config.train.learner_threads,
        "actor_episode_s": round(episode_seconds, 4),
        # An actor asks for one episode every ``episode_seconds``.
        "actors_per_learner": round(eps * episode_seconds, 1),
        "target_actors_per_learner": ACTORS_PER_LEARNER_TARGET,
    }


def _start_up() -> dict[str, Any]:
    """Seconds from process start to each start-up line of a fresh quick training run."""
    with tempfile.TemporaryDirectory(prefix="designrl-start-") as folder:
        result = subprocess.run(
            [
                sys.executable,
                "-m",
                "designrl",
                "train",
                "experiment=quick",
                f"logger.tracking_uri=sqlite:///{folder}/mlflow.db",
                f"train.checkpoint_dir={folder}/checkpoints",
            ],
            cwd=folder,
            capture_output=True,
            text=True,
            timeout=600,
        )
    if result.returncode != 0:
        raise RuntimeError(f"the start-up run failed: {result.stderr.strip()[-500:]}")
    stages = parse_stage_lines(result.stdout)
    at = next((i for i, (_, line) in enumerate(stages) if line.startswith("first episode")), None)
    if at is None:
        raise RuntimeError(f"the start-up run printed no first-episode line: {stages}")
    # Start-up ends at the first episode; later lines (the calibration) are not part of it.
    return {
        "first_episode_s": stages[at][0],
        "target_s": FIRST_EPISODE_TARGET_S,
        "stages_s": stages[: at + 1],
    }


def bench_pipeline(config: AppConfig, evals_per_actor: int = 60) -> dict[str, Any]:
    """Training throughput with one and two actors against the simulator's limit, where the
    CPU went, and the learner's capacity (see the module doc)."""
    torch.set_num_threads(1)
    episodes = 2 * evals_per_actor
    bench = _bench_config(config, episodes)
    steps = tqdm(total=7, desc="bench pipeline", unit="phase", leave=False)
    runs: dict[int, dict[str, float]] = {}
    with steps:
        start_up = _start_up()  # first, while this process has started no Ray runtime
        steps.update()
        for actors in (1, 2):
            # The same episodes (courses and seeds) in both runs: only the actor count differs.
            pool, _ = make_rollout_pool(bench, actors)
            try:
                _warm(pool, bench)
                before, start = cpu_seconds_by_role(), time.perf_counter()
                recording, seconds, _ = _train(bench, pool)
                cores = cores_by_role(before, cpu_seconds_by_role(), time.perf_counter() - start)
                runs[actors] = {**recording.steady_state(), "whole_run_s": seconds}
                steps.update()
                if actors == 2:
                    trial_seconds, evaluation_rate = _bare_trials(pool, recording.requests)
                    arrivals = recording.arrivals
                    steps.update()
                    # What taking results in episode order costs (train.deterministic).
                    ordered = replace(bench, train=replace(bench.train, deterministic=True))
                    runs[0] = _train(ordered, pool)[0].steady_state()
                    steps.update()
            finally:
                pool.close()
        oversubscribed = _oversubscribed(bench, episodes)
        steps.update()
        per_episode = float(np.mean(trial_seconds))
        limit = 2 / per_episode
        episode_seconds = float(np.mean([r.sim_seconds for _, r in arrivals]))
        distances = [d for _, r in arrivals for d in r.distances]
        capacity = _learner_capacity(config, distances, episode_seconds, episodes=1000)
        steps.update()
    one, two = runs[1], runs[2]
    trials = config.trials_per_design()
    figures: dict[str, Any] = {
        "trials_per_episode": trials,
        "control_steps": config.sim.control_steps,
        "episodes_per_run": episodes,
        "trial_s": round(per_episode / trials, 4),
        "limit_evals_per_s": round(limit, 3),
        "evals_per_s_1_actor": round(one["evals_per_s"], 3),
        "evals_per_s_2_actors": round(two["evals_per_s"], 3),
        "train_vs_limit": round(two["evals_per_s"] / limit, 3),
        "scaling_2_vs_1": round(two["evals_per_s"] / one["evals_per_s"], 3),
        # The same episodes as evaluation jobs on the same pool (what `designrl evaluate`
        # and `rank` do): no learner, each course built by the actor that simulates it.
        "evaluate_evals_per_s": round(evaluation_rate, 3),
        "evaluate_vs_limit": round(evaluation_rate / limit, 3),
        "actor_utilization": round(two["actor_utilization"], 3),
        "actor_utilization_1_actor": round(one["actor_utilization"], 3),
        "evals_per_s_2_actors_deterministic": round(runs[0]["evals_per_s"], 3),
        "deterministic_vs_default": round(runs[0]["evals_per_s"] / two["evals_per_s"], 3),
        # An episode on an actor is its trials plus building the course and loading the
        # robot; this is that building's share.
        "episode_overhead": round(1 - per_episode / episode_seconds, 3),
        "cores_2_actor_run": cores,
        "start_up": start_up,
        "oversubscribed": oversubscribed,
        "learner": capacity,
        "targets": {
            **TARGETS,
            "actors_per_learner": ACTORS_PER_LEARNER_TARGET,
            "first_episode_s": FIRST_EPISODE_TARGET_S,
        },
    }
    missed = [name for name, target in TARGETS.items() if figures[name] < target]
    # Against the target: the learner on a node of its own (all of its threads).
    alone = next(v for k, v in capacity.items() if k.startswith("with_"))
    if alone["actors_per_learner"] < ACTORS_PER_LEARNER_TARGET:
        missed.append("actors_per_learner")
    if start_up["first_episode_s"] > FIRST_EPISODE_TARGET_S:
        missed.append("first_episode_s")
    figures["missed"] = missed
    return figures
