"""The training loop: the central learner picks designs, keeps the pool busy, fills replay
and trains between arrivals. Plain Python: the pool and the tracker are injected.

Per episode: a new random course (seed derived from the run seed and the episode id), the
design chosen module by module with Boltzmann exploration on the current network, then either
an immediate -10 (invalid design, never simulated) or an evaluation on the pool. Each finished
episode adds its N_max transitions to prioritized replay exactly once, then the learner takes
``updates_per_episode`` optimizer steps.
"""

from __future__ import annotations

import dataclasses
import json
import time
from collections import deque
from collections.abc import Callable
from dataclasses import dataclass, replace
from pathlib import Path
from typing import Any

import numpy as np
import torch
from tqdm import tqdm

from designrl.checkpoint import load_checkpoint, save_checkpoint
from designrl.config import AppConfig
from designrl.design import DesignSpace
from designrl.errors import UsageError
from designrl.learner import DQNLearner, LinearSchedule, boltzmann_probabilities
from designrl.model import QNetwork
from designrl.replay import PrioritizedReplay, Transition
from designrl.rollout import EpisodeRequest, EpisodeResult, EvaluationPool, course_seed
from designrl.terrain import generate_height_map, observation_grid
from designrl.tracking import NullTracker, Tracker

INVALID_REWARD = -10.0
CHECKPOINT_NAME = "checkpoint.pt"
# The final figures a run reports, by the names its MLflow metrics carry; a sweep ranks its
# jobs by one of them (``sweep.metric``).
SUMMARY_METRICS = (
    "eval/greedy_distance",
    "eval/estimate_error",
    "perf/evals_per_s",
    "perf/actor_utilization",
)


def held_out_seed(run_seed: int, index: int) -> int:
    """Seeds of evaluation courses: a stream disjoint from the training courses'."""
    return int(np.random.SeedSequence([run_seed, 2**31, index]).generate_state(1)[0])


def make_network(config: AppConfig, space: DesignSpace) -> QNetwork:
    shape = config.train.terrain.observation.shape
    return QNetwork(
        (shape[0], shape[1]),
        space.state_size,
        space.n_modules,
        config.dqn.conv_channels,
        config.dqn.kernel_size,
        config.dqn.hidden_sizes,
        config.dqn.height_scale,
    )


@dataclass
class _Pending:
    """An episode out on the pool: enough to rebuild its transitions when it returns."""

    request: EpisodeRequest
    terrain: np.ndarray
    actions: tuple[int, ...]


@dataclass
class TrainSummary:
    """What a finished run reports."""

    episodes: int
    updates: int
    checkpoint: Path
    run_id: str | None
    restarts: int
    resubmitted: int
    duplicates: int
    evals_per_s: float
    actor_utilization: float
    last_eval: dict[str, float]

    @property
    def final_metrics(self) -> dict[str, float]:
        """``SUMMARY_METRICS`` that this run produced (eval ones need an evaluation)."""
        metrics = {
            **self.last_eval,
            "perf/evals_per_s": self.evals_per_s,
            "perf/actor_utilization": self.actor_utilization,
        }
        return {k: float(metrics[k]) for k in SUMMARY_METRICS if k in metrics}


class Trainer:
    """Runs training to ``config.train.episodes`` (from a checkpoint when resuming)."""

    def __init__(
        self,
        config: AppConfig,
        space: DesignSpace,
        pool: EvaluationPool,
        checkpoint_path: Path,
        tracker: Tracker | None = None,
        clock: Callable[[], float] = time.perf_counter,
        progress: bool = False,
    ) -> None:
        self.config = config
        self.space = space
        self.pool = pool
        self.tracker: Tracker = tracker or NullTracker()
        self.clock = clock
        self.progress = progress
        self.checkpoint_path = checkpoint_path
        torch.manual_seed(config.seed)
        # The learner shares the machine with the actors: one intra-op thread. Denormal
        # floats from trained weights make CPU inference crawl (see ../shared/NOTES.md).
        torch.set_num_threads(1)
        torch.set_flush_denormal(True)
        self.learner = DQNLearner(make_network(config, space), config.dqn)
        shape = config.train.terrain.observation.shape
        self.replay = PrioritizedReplay(
            config.replay.capacity,
            (shape[0], shape[1]),
            space.state_size,
            config.replay.alpha,
            config.replay.epsilon,
            seed=config.seed,
        )
        self.rng = np.random.default_rng(config.seed)
        episodes = config.train.episodes
        self.temperature = LinearSchedule(
            config.dqn.temperature_start,
            config.dqn.temperature_end,
            int(config.dqn.temperature_decay_fraction * episodes),
        )
        self.beta = LinearSchedule(config.replay.beta_start, 1.0, episodes)
        self.trials = config.trials if config.trials is not None else config.sim.trials
        self.completed = 0
        self.next_episode_id = 0
        self.completed_ids: set[int] = set()
        self.duplicates = 0
        self.pending: dict[int, _Pending] = {}
        self.eval_pending: dict[int, tuple[int, float]] = {}
        self.eval_results: dict[int, float] = {}
        self._eval_errors: list[float] = []
        self.eval_round = 0
        self.last_eval: dict[str, float] = {}
        self.recent_rewards: deque[float] = deque(maxlen=50)
        self._window: dict[str, list[float]] = {}
        self._busy_seconds = 0.0
        self._wall_start = clock()
        self._evaluations = 0

    # -- designs -------------------------------------------------------------------------
    def _observe(self, seed: int) -> tuple[Any, np.ndarray]:
        terrain = replace(self.config.train.terrain, seed=seed)
        return terrain, observation_grid(generate_height_map(terrain), terrain.observation)

    def _choose(self, grid: np.ndarray, temperature: float | None) -> tuple[int, ...]:
        """Fill the slots front to back; sample softmax(Q/T), or argmax when T is None."""
        actions: list[int] = []
        with torch.no_grad():  # one convolution pass serves all N_max decisions
            features = self.learner.online.terrain_features(torch.as_tensor(grid[None]))
        for _ in range(self.space.n_slots):
            state = torch.as_tensor(self.space.encode(actions)[None])
            with torch.no_grad():
                q = self.learner.online.q_from_features(features, state)[0].numpy()
            if temperature is None:
                actions.append(int(np.argmax(q)))
            else:
                p = boltzmann_probabilities(q, temperature)
                actions.append(int(self.rng.choice(len(p), p=p)))
        return tuple(actions)

    def episode_course_seed(self, episode_id: int) -> int:
        pool = self.config.train.course_pool
        return course_seed(self.config.seed, episode_id % pool if pool > 0 else episode_id)

    def _track(self, episode_id: int, actions: tuple[int, ...] | None = None) -> _Pending:
        """Draw the episode's course, choose its design unless given, and hold it pending."""
        terrain, grid = self._observe(self.episode_course_seed(episode_id))
        if actions is None:
            actions = self._choose(grid, self.temperature.value(self.completed))
        request = EpisodeRequest(
            episode_id,
            str(self.space.from_actions(actions)),
            terrain,
            self.trials,
            course_seed(self.config.seed + 1, episode_id),
        )
        self.pending[episode_id] = _Pending(request, grid, actions)
        return self.pending[episode_id]

    def _start_episode(self) -> None:
        episode_id = self.next_episode_id
        self.next_episode_id += 1
        pending = self._track(episode_id)
        if self.space.is_valid(self.space.from_actions(pending.actions)):
            self.pool.submit(pending.request)
        else:  # invalid designs are never simulated: the terminal reward is -10 at once
            self._finish(episode_id, INVALID_REWARD, None)

    # -- learning ------------------------------------------------------------------------
    def _finish(self, episode_id: int, reward: float, result: EpisodeResult | None) -> None:
        pending = self.pending.pop(episode_id, None)
        if pending is None or episode_id in self.completed_ids:
            self.duplicates += 1  # a result that came back twice never enters replay twice
            return
        if not np.isfinite(reward):
            raise RuntimeError(f"episode {episode_id}: non-finite reward {reward}")
        self.completed_ids.add(episode_id)
        actions = pending.actions
        transitions = []
        for step in range(self.space.n_slots):
            last = step == self.space.n_slots - 1
            transitions.append(
                Transition(
                    pending.terrain,
                    self.space.encode(actions[:step]),
                    actions[step],
                    reward if last else 0.0,
                    self.space.encode(actions[: step + 1]),
                    last,
                    episode_id,
                )
            )
        self.replay.add(transitions)
        self.completed += 1
        self.recent_rewards.append(reward)
        self._note("train/episode_reward", reward)
        if result is not None:
            self._busy_seconds += result.sim_seconds
            self._evaluations += 1
            self._note("train/trial_failures", sum(f is not None for f in result.failures))
        if self.completed >= self.config.train.learning_starts:
            for _ in range(self.config.dqn.updates_per_episode):
                self._update()
        if self.completed % self.config.train.log_interval == 0:
            self._log_window()

    def _update(self) -> None:
        batch = self.replay.sample(self.config.dqn.batch_size, self.beta.value(self.completed))
        stats, errors = self.learner.update(batch)
        self.replay.update_priorities(batch.indices, errors)
        for name, value in stats._asdict().items():
            self._note(f"train/{name}", value)

    def _note(self, key: str, value: float) -> None:
        self._window.setdefault(key, []).append(float(value))

    def _log_window(self) -> None:
        metrics = {k: float(np.mean(v)) for k, v in self._window.items() if v}
        self._window = {}
        elapsed = max(self.clock() - self._wall_start, 1e-9)
        metrics.update(
            {
                "train/temperature": self.temperature.value(self.completed),
                "train/replay_size": float(len(self.replay)),
                "train/updates": float(self.learner.updates),
                "perf/evals_per_s": self._evaluations / elapsed,
                "perf/actor_utilization": self.actor_utilization(),
                "perf/actor_restarts": float(self.pool.restarts),
                "perf/resubmitted": float(self.pool.resubmitted),
            }
        )
        self.tracker.log_metrics(metrics, step=self.completed)

    def actor_utilization(self) -> float:
        """Fraction of the workers' wall time spent simulating, since this process started."""
        elapsed = max(self.clock() - self._wall_start, 1e-9)
        return self._busy_seconds / (elapsed * self.pool.num_workers)

    # -- periodic evaluation -------------------------------------------------------------
    def _start_evaluation(self) -> None:
        """Greedy designs on fixed held-out courses, simulated on the pool."""
        self.eval_round += 1
        self.eval_results = {}
        self._eval_errors = []
        for k in range(self.config.train.eval_terrains):
            terrain, grid = self._observe(held_out_seed(self.config.seed, k))
            actions = self._choose(grid, None)
            design = self.space.from_actions(actions)
            final_state = self.space.encode(actions[:-1])[None]
            estimate = float(self.learner.q_values(grid[None], final_state)[0, actions[-1]])
            episode_id = -(self.eval_round * 10_000 + k + 1)
            if self.space.is_valid(design):
                self.eval_pending[episode_id] = (k, estimate)
                self.pool.submit(
                    EpisodeRequest(
                        episode_id,
                        str(design),
                        terrain,
                        self.trials,
                        held_out_seed(self.config.seed, k),
                    )
                )
            else:
                self.eval_results[k] = INVALID_REWARD
        if not self.eval_pending:  # every greedy design was invalid: nothing to wait for
            self._close_evaluation()

    def _finish_evaluation_result(self, result: EpisodeResult) -> None:
        entry = self.eval_pending.pop(result.episode_id, None)
        if entry is None:
            return
        k, estimate = entry
        self.eval_results[k] = result.reward
        # Kept apart from the training window, which is logged (and emptied) at train steps.
        self._eval_errors.append(abs(estimate - result.reward))
        if not self.eval_pending:
            self._close_evaluation()

    def _close_evaluation(self) -> None:
        self.last_eval = {"eval/greedy_distance": float(np.mean(list(self.eval_results.values())))}
        if self._eval_errors:
            self.last_eval["eval/estimate_error"] = float(np.mean(self._eval_errors))
        self.tracker.log_metrics(self.last_eval, step=self.completed)

    # -- checkpoints ---------------------------------------------------------------------
    def state_dict(self) -> dict[str, Any]:
        replay = self.replay.state_dict()
        return {
            "config": json.dumps(dataclasses.asdict(self.config)),
            "design_space": {
                "name": self.space.name,
                "modules": list(self.space.modules),
                "slots": [s.name for s in self.space.slots],
            },
            "observation": dataclasses.asdict(self.config.train.terrain.observation),
            "learner": self.learner.state_dict(),
            "replay": replay,
            "counters": {
                "completed": self.completed,
                "next_episode_id": self.next_episode_id,
                "duplicates": self.duplicates,
                "eval_round": self.eval_round,
            },
            "completed_ids": np.array(sorted(self.completed_ids), dtype=np.int64),
            "pending": [
                {"episode_id": p.request.episode_id, "actions": list(p.actions)}
                for p in self.pending.values()
            ],
            "rng": self.rng.bit_generator.state,
            "torch_rng": torch.get_rng_state(),
            "run_id": self.tracker.run_id,
        }

    def save(self) -> None:
        """Flush metrics first, then checkpoint: the store never holds steps the checkpoint
        does not know about, so a resume logs each step once. Metrics the store did not take
        (a tracking server that is away) go into the checkpoint, so none is lost."""
        self.tracker.flush()
        state = self.state_dict()
        state["unlogged_metrics"] = self.tracker.unlogged_metrics()
        save_checkpoint(state, self.checkpoint_path)
        self.tracker.log_artifact(self.checkpoint_path, "checkpoints")

    def load(self, path: Path) -> None:
        state = load_checkpoint(path)
        mine = [s.name for s in self.space.slots], list(self.space.modules)
        theirs = state["design_space"]["slots"], state["design_space"]["modules"]
        if tuple(mine) != tuple(theirs):
            raise UsageError(
                f"checkpoint {path}: design space {state['design_space']['name']!r} "
                f"(slots {theirs[0]}, modules {theirs[1]}) does not match this config's "
                f"{self.space.name!r} (slots {mine[0]}, modules {mine[1]})"
            )
        self.learner.load_state_dict(state["learner"])
        self.replay.load_state_dict(state["replay"])
        counters = state["counters"]
        self.completed = int(counters["completed"])
        self.next_episode_id = int(counters["next_episode_id"])
        self.duplicates = int(counters["duplicates"])
        self.eval_round = int(counters["eval_round"])
        self.completed_ids = {int(i) for i in state["completed_ids"].tolist()}
        self.rng.bit_generator.state = state["rng"]
        torch.set_rng_state(state["torch_rng"])
        self.tracker.restore_metrics(list(state.get("unlogged_metrics", [])))
        # Episodes that were out on the pool when the checkpoint was written run again.
        for entry in state["pending"]:
            pending = self._track(int(entry["episode_id"]), tuple(entry["actions"]))
            self.pool.submit(pending.request)

    # -- the loop ------------------------------------------------------------------------
    def run(self, should_stop: Callable[[], bool] | None = None) -> TrainSummary:
        """Train to ``train.episodes``, or until ``should_stop()`` says so: then no new
        episode starts and the ones out on the pool are waited for, so none is lost."""
        train = self.config.train
        stopping = False
        capacity = self.pool.num_workers * train.in_flight_per_actor
        bar = tqdm(
            # Stopped by time (should_stop), the count has no meaningful end to show.
            total=train.episodes if should_stop is None else None,
            initial=self.completed,
            desc="training",
            unit="ep",
            disable=not self.progress,
            dynamic_ncols=True,
            mininterval=1.0,
        )
        next_checkpoint = (
            self.completed // train.checkpoint_interval + 1
        ) * train.checkpoint_interval
        next_eval = (self.completed // train.eval_interval + 1) * train.eval_interval
        try:
            while (
                (self.completed < train.episodes and not stopping)
                or self.eval_pending
                or (stopping and self.pending)
            ):
                stopping = stopping or (should_stop is not None and should_stop())
                while (
                    not stopping
                    and len(self.pending) < capacity
                    and self.next_episode_id < train.episodes
                ):
                    self._start_episode()
                before = self.completed
                for result in self.pool.wait(timeout=1.0):
                    if result.episode_id < 0:
                        self._finish_evaluation_result(result)
                    else:
                        self._finish(result.episode_id, result.reward, result)
                bar.update(self.completed - before)
                bar.set_postfix(
                    evals_s=f"{self._evaluations / max(self.clock() - self._wall_start, 1e-9):.2f}",
                    T=f"{self.temperature.value(self.completed):.2f}",
                    reward=f"{np.mean(self.recent_rewards) if self.recent_rewards else 0:.2f}",
                    refresh=False,
                )
                if (
                    self.completed >= next_eval
                    and not self.eval_pending
                    and train.eval_terrains
                    and not stopping
                ):
                    next_eval += train.eval_interval
                    self._start_evaluation()
                if self.completed >= next_checkpoint and not self.eval_pending:
                    next_checkpoint += train.checkpoint_interval
                    self.save()
            if self._window:
                self._log_window()
            self.save()
        finally:
            bar.close()
        return TrainSummary(
            self.completed,
            self.learner.updates,
            self.checkpoint_path,
            self.tracker.run_id,
            self.pool.restarts,
            self.pool.resubmitted,
            self.duplicates,
            self._evaluations / max(self.clock() - self._wall_start, 1e-9),
            self.actor_utilization(),
            self.last_eval,
        )
