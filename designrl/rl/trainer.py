"""The training loop: the central learner picks designs, keeps the pool busy, fills replay
and trains between arrivals. Plain Python: the pool, the validator and the tracker are
injected (``designrl.rl.builder`` wires them from an ``AppConfig``).

Per episode: a new random course (seed derived from the run seed and the episode id),
prepared by a rollout worker, which returns its observation grid; the design chosen module
by module with Boltzmann exploration on the current network (``designrl.rl.policy``, one
batched pass for every course that is in), then either an immediate -10 (invalid design,
never simulated) or a simulation on the worker that holds the course, which prepares the
course of a later episode in the same request. Each finished episode adds its N_max
transitions to prioritized replay exactly once, and the learner takes
``updates_per_episode`` optimizer steps per finished episode, after the next designs are
out, so no update delays a worker (each has a second request queued while it waits).
``train.deterministic`` trades some of that for a run that its seed reproduces
(``designrl.rl.schedule``).
"""

from __future__ import annotations

import dataclasses
import errno
import json
import time
from collections import deque
from collections.abc import Callable, Mapping
from dataclasses import dataclass, replace
from pathlib import Path
from typing import Any

import numpy as np
import torch
from tqdm import tqdm

from designrl.config.schema import (
    DQNConfig,
    Exploration,
    ObservationConfig,
    ReplayConfig,
    RobotConfig,
    TerrainConfig,
    TrainConfig,
)
from designrl.errors import ServiceError, UsageError, first_line
from designrl.rl.checkpoint import (
    ANY,
    check_like,
    check_optimizer_state,
    load_checkpoint,
    save_checkpoint,
    to_safe,
    trained_weights_key,
)
from designrl.rl.episodes import (
    CoursePreparation,
    EpisodeKind,
    EpisodePool,
    EpisodeRequest,
    EpisodeResult,
    course_seed,
)
from designrl.rl.learner import DQNLearner, LinearSchedule
from designrl.rl.network import QNetwork
from designrl.rl.policy import roll_out_each
from designrl.rl.replay import PrioritizedReplay, Transition
from designrl.rl.resume_checks import (
    CONTROLLER_IDENTITY,
    check_compatible,
    check_controller,
    check_progress,
)
from designrl.rl.schedule import Episode, EpisodeSchedule
from designrl.rl.validation import INVALID_REWARD, Validator
from designrl.runtime.tracking import NullTracker, Tracker
from designrl.sim.design import DesignSpace, sides_alike
from designrl.sim.terrain import generate_height_map, observation_grid

CHECKPOINT_NAME = "checkpoint.pt"
# The final figures a run reports, by the names its MLflow metrics carry; a sweep ranks its
# jobs by one of them (``sweep.metric``).
SUMMARY_METRICS = (
    "eval/greedy_distance",
    "eval/estimate_error",
    "perf/evals_per_s",
    "perf/actor_utilization",
)


def make_network(dqn: DQNConfig, observation: ObservationConfig, space: DesignSpace) -> QNetwork:
    """The Q-network for a design space and observation grid, sized by ``dqn``."""
    shape = observation.shape
    return QNetwork(
        (shape[0], shape[1]),
        space.state_size,
        space.n_modules,
        dqn.conv_channels,
        dqn.kernel_size,
        dqn.hidden_sizes,
        dqn.height_scale,
        dqn.heads,
        dqn.global_pool,
    )


def check_mirror(train: TrainConfig, space: DesignSpace, robot: RobotConfig) -> None:
    """``train.mirror`` only for a space whose designs mirroring leaves as they are."""
    if train.mirror and not sides_alike(space.slots, robot.chassis.mounts):
        raise UsageError(
            f"train.mirror=true: design space {space.name!r} is not mirror-invariant (not "
            "every slot puts its module at mirrored places on both sides), so a mirrored "
            "course would need a mirrored design"
        )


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
    """Runs training to ``train.episodes`` (from a checkpoint when resuming).

    Takes what it uses: the training, DQN and replay sections, the design space, the pool
    that simulates, the validator, and ``recorded_config``, the run's whole resolved
    config as plain data, which goes into every checkpoint so that selection can rebuild
    the network from the checkpoint alone.
    """

    def __init__(
        self,
        train: TrainConfig,
        dqn: DQNConfig,
        replay: ReplayConfig,
        space: DesignSpace,
        pool: EpisodePool,
        checkpoint_path: Path,
        *,
        seed: int,
        trials: int,
        recorded_config: Mapping[str, Any],
        validator: Validator | None = None,
        tracker: Tracker | None = None,
        clock: Callable[[], float] = time.perf_counter,
        progress: bool = False,
        on_first_episode: Callable[[], None] | None = None,
    ) -> None:
        self.train = train
        self.dqn = dqn
        self.space = space
        self.pool = pool
        self.seed = seed
        self.trials = trials
        self.recorded_config = dict(recorded_config)
        self.validator = validator
        self.tracker: Tracker = tracker or NullTracker()
        self.clock = clock
        self.progress = progress
        self.on_first_episode = on_first_episode  # called once, when this process's first
        # episode enters replay (start-up lines)
        self.checkpoint_path = checkpoint_path
        # The episode count of the last checkpoint written or resumed from (None: none yet).
        self.saved_episodes: int | None = None
        # The calibrated uncertainty model, as JSON, once training is over and calibrated.
        self.uncertainty: dict[str, Any] | None = None
        self._snapshots = set(self.train.snapshots)
        torch.manual_seed(seed)
        # The learner shares the machine with the actors: one intra-op thread by default
        # (train.learner_threads). Denormal floats from trained weights make CPU inference
        # crawl (measured by the authors' code: 12x slower selection without flushing them).
        torch.set_num_threads(train.learner_threads)
        torch.set_flush_denormal(True)
        observation = train.terrain.observation
        self.learner = DQNLearner(make_network(dqn, observation, space), dqn)
        shape = observation.shape
        self.replay = PrioritizedReplay(
            replay.capacity,
            (shape[0], shape[1]),
            space.state_size,
            replay.alpha,
            replay.epsilon,
            seed=seed,
        )
        self.rng = np.random.default_rng(seed)
        episodes = train.episodes
        self.temperature = LinearSchedule(
            dqn.temperature_start,
            dqn.temperature_end,
            int(dqn.temperature_decay_fraction * episodes),
        )
        self.beta = LinearSchedule(replay.beta_start, 1.0, episodes)
        self.completed = 0
        self.next_episode_id = 0
        self.completed_ids: set[int] = set()
        self.duplicates = 0
        self.schedule = EpisodeSchedule(
            pool.num_workers * train.in_flight_per_actor, train.deterministic
        )
        self._owed_updates = 0
        self._stopping = False
        # Set by request_stop (a SIGTERM's handler): read by the loop between results.
        self._stop_requested = False
        self.in_loop = False
        self.recent_rewards: deque[float] = deque(maxlen=50)
        self._window: dict[str, list[float]] = {}
        self._busy_seconds = 0.0
        self._wall_start = clock()
        self._evaluations = 0

    @property
    def last_eval(self) -> dict[str, float]:
        """The last validation round's figures (empty before the first)."""
        return self.validator.last if self.validator is not None else {}

    @property
    def validating(self) -> bool:
        return self.validator is not None and self.validator.pending

    # -- designs -------------------------------------------------------------------------
    def episode_course_seed(self, episode_id: int) -> int:
        pool = self.train.course_pool
        return course_seed(self.seed, episode_id % pool if pool > 0 else episode_id)

    def _course(self, episode_id: int) -> TerrainConfig:
        return replace(self.train.terrain, seed=self.episode_course_seed(episode_id))

    def _allocate(self) -> CoursePreparation | None:
        """The next episode, to be prepared by a worker (None: none left to start)."""
        if self._stopping or self.next_episode_id >= self.train.episodes:
            return None
        episode_id = self.next_episode_id
        self.next_episode_id += 1
        terrain = self._course(episode_id)
        self.schedule.add(Episode(episode_id, terrain))
        return CoursePreparation(episode_id, terrain)

    def _prepare_next(self, worker: int | None) -> None:
        """Keep ``worker`` busy: ask it to prepare the next course (if any is left)."""
        preparation = self._allocate()
        if preparation is not None:
            self.pool.submit(EpisodeRequest.preparation(preparation), worker)

    def _request(self, episode: Episode, prepare: CoursePreparation | None) -> EpisodeRequest:
        assert episode.actions is not None
        return EpisodeRequest(
            episode.episode_id,
            str(self.space.from_actions(episode.actions)),
            episode.terrain,
            self.trials,
            course_seed(self.seed + 1, episode.episode_id),
            EpisodeKind.TRAIN,
            prepare,
        )

    def _choose(self, episodes: list[Episode]) -> None:
        """Designs for prepared courses by Boltzmann exploration at this step's temperature
        (or Thompson sampling over the heads), in one batch; each valid one goes out to the
        worker holding its course, with the next course to prepare."""
        if not episodes:
            return
        grids = np.stack([e.grid for e in episodes if e.grid is not None])
        network = self.learner.online
        if self.dqn.exploration is Exploration.thompson:
            heads = self.rng.integers(0, network.heads, size=len(grids))
            rollout = roll_out_each(network, self.space, grids, None, self.rng, heads)
        else:
            temperature = self.temperature.value(self.completed)
            rollout = roll_out_each(network, self.space, grids, temperature, self.rng)
        for episode, row in zip(episodes, rollout.actions, strict=True):
            actions = tuple(int(a) for a in row)
            self.schedule.choose(episode.episode_id, actions)
            if self.space.is_valid(self.space.from_actions(actions)):
                self.pool.submit(self._request(episode, self._allocate()), episode.worker)
            else:  # invalid designs are never simulated: the terminal reward is -10 at once
                self.schedule.arrive(episode.episode_id, INVALID_REWARD, None)
                self._prepare_next(episode.worker)

    def _take(self, result: EpisodeResult) -> None:
        """A result of a training or preparation request."""
        if result.prepared_id is not None and result.prepared_grid is not None:
            self.schedule.take_grid(result.prepared_id, result.prepared_grid, result.worker_index)
        elif not self._stopping:
            # The request carried no next course (a resumed episode, a course no longer
            # needed): the worker gets one now, or it would fall idle.
            self._prepare_next(result.worker_index)
        arrived = result.kind is EpisodeKind.TRAIN
        if arrived and not self.schedule.arrive(result.episode_id, result.reward, result):
            self.duplicates += 1  # a result that came back twice never enters replay twice

    # -- learning ------------------------------------------------------------------------
    def _finish(self, episode_id: int, reward: float, result: EpisodeResult | None) -> None:
        """Put a finished episode's transitions into replay (once: a second delivery is
        counted and dropped), and owe its optimizer steps."""
        episode = self.schedule.get(episode_id)
        if episode is None or episode.actions is None or episode_id in self.completed_ids:
            self.duplicates += 1
            return
        if not np.isfinite(reward):
            raise RuntimeError(f"episode {episode_id}: non-finite reward {reward}")
        assert episode.grid is not None
        self.schedule.finish(episode_id)
        self.completed_ids.add(episode_id)
        actions = episode.actions
        transitions = []
        for step in range(self.space.n_slots):
            last = step == self.space.n_slots - 1
            transitions.append(
                Transition(
                    episode.grid,
                    self.space.encode(actions[:step]),
                    actions[step],
                    reward if last else 0.0,
                    self.space.encode(actions[: step + 1]),
                    last,
                    episode_id,
                )
            )
        if self.train.mirror:
            # The same decisions on the left/right mirrored course: a mirror-invariant
            # design travels as far there (the grid's columns run along y).
            mirrored = np.ascontiguousarray(episode.grid[:, ::-1])
            transitions += [t._replace(terrain=mirrored) for t in transitions]
        self.replay.add(transitions)
        if self.on_first_episode is not None:
            self.on_first_episode()
            self.on_first_episode = None
        self.completed += 1
        self.recent_rewards.append(reward)
        self._note("train/episode_reward", reward)
        if result is not None:
            self._busy_seconds += result.sim_seconds
            self._evaluations += 1
            self._note("train/trial_failures", sum(f is not None for f in result.failures))
        if self.completed >= self.train.learning_starts:
            self._owed_updates += self.dqn.updates_per_episode
        if self.completed in self._snapshots:
            self._snapshot()
        if self.completed % self.train.log_interval == 0:
            # A metric point holds the updates of every episode up to it (one dispatch in
            # log_interval waits for them), so no point is logged twice at one step.
            self._pay_updates()
            self._log_window()

    def snapshot_path(self, episodes: int) -> Path:
        return self.checkpoint_path.parent / f"snapshot_{episodes:06d}.pt"

    def _snapshot(self) -> None:
        """The network alone at this episode count (the reference network's format), for a
        learning curve; its updates owed so far are paid first, so it holds them."""
        self._pay_updates()
        path = self.snapshot_path(self.completed)
        save_checkpoint(
            {
                **self._identity(),
                "network": self.learner.trained.state_dict(),
                "episodes": self.completed,
                "run_id": self.tracker.run_id or "",
            },
            path,
        )
        self.tracker.log_artifact(path, "snapshots")

    def _pay_updates(self) -> None:
        while self._owed_updates > 0:
            self._owed_updates -= 1
            self._update()

    def _advance(self) -> None:
        """Finish what has arrived, send out the next designs, then train.

        Deterministic order: one episode at a time, each followed by its updates and by the
        choice it makes room for (``designrl.rl.schedule``)."""
        if not self.train.deterministic:
            for episode in self.schedule.finishable():
                self._finish(episode.episode_id, episode.reward, episode.result)
            if not self._stopping:
                self._choose(self.schedule.choosable())
            self._pay_updates()
            return
        while True:
            if not self._stopping:
                for episode in self.schedule.choosable():
                    self._choose([episode])  # one at a time: the same draws every run
                if self.schedule.blocked():
                    return
            ready = self.schedule.finishable()
            if not ready:
                return
            self._finish(ready[0].episode_id, ready[0].reward, ready[0].result)
            self._pay_updates()

    def _update(self) -> None:
        batch = self.replay.sample(self.dqn.batch_size, self.beta.value(self.completed))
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

    # -- checkpoints ---------------------------------------------------------------------
    def _identity(self) -> dict[str, Any]:
        """What every file this trainer writes says of the network: the recorded config,
        the design space and the observation grid (checked when it is read back)."""
        return {
            "config": json.dumps(self.recorded_config),
            "design_space": {
                "name": self.space.name,
                "modules": list(self.space.modules),
                "slots": [s.name for s in self.space.slots],
            },
            "observation": dataclasses.asdict(self.train.terrain.observation),
        }

    def state_dict(self) -> dict[str, Any]:
        replay = self.replay.state_dict()
        return {
            **self._identity(),
            "learner": self.learner.state_dict(),
            "replay": replay,
            "counters": {
                "completed": self.completed,
                "next_episode_id": self.next_episode_id,
                "duplicates": self.duplicates,
                "eval_round": self.validator.round if self.validator is not None else 0,
            },
            "completed_ids": np.array(sorted(self.completed_ids), dtype=np.int64),
            # Episodes not in replay yet; a course still being prepared has no actions.
            "pending": [
                {"episode_id": e.episode_id, "actions": list(e.actions or ())}
                for e in self.schedule
            ],
            "rng": self.rng.bit_generator.state,
            "torch_rng": torch.get_rng_state(),
            "run_id": self.tracker.run_id,
            # Set once training is over (``designrl.rl.uncertainty``); absent until then.
            **({"uncertainty": self.uncertainty} if self.uncertainty is not None else {}),
        }

    def save(self) -> None:
        """Checkpoint first, with every metric not yet in the store, then write them to the
        store: the store never holds a step that no checkpoint knows about. A kill between
        the two leaves metrics both in the store and in the checkpoint, and a resume drops
        from its restored metrics the ones the store already has, so each step is logged
        once. Metrics the store did not take (a tracking server that is away) stay in the
        next checkpoint, so none is lost. (Flushing first left a window, a checkpoint write
        long, in which a kill made the resume log those steps a second time: seen under
        load in the fault test.)

        A checkpoint that cannot be written (a full disk, a file-size limit, an I/O error)
        ends the run with ``ServiceError`` naming the last good checkpoint, which the atomic
        write left as it was. The run stops rather than training on: every episode after
        the last good checkpoint is at risk from then on, the final checkpoint (the run's
        result) could not be written either, and stopping costs at most one checkpoint
        interval, which ``resume=`` recovers once there is space again."""
        state = self.state_dict()
        state["unlogged_metrics"] = self.tracker.unlogged_metrics()
        try:
            save_checkpoint(state, self.checkpoint_path)
        except OSError as error:
            code = errno.errorcode.get(error.errno or 0, str(error.errno))
            reason = f"{error.strerror or first_line(error)}, {code}"
            if self.saved_episodes is None or not self.checkpoint_path.is_file():
                kept = f"no earlier checkpoint of this run to keep at {self.checkpoint_path}"
            else:
                kept = (
                    f"kept the last good checkpoint {self.checkpoint_path} (episode "
                    f"{self.saved_episodes}): free space, then continue with designrl train "
                    f"resume={self.checkpoint_path}"
                )
            raise ServiceError(
                f"could not write the checkpoint at episode {self.completed} ({reason}); {kept}"
            ) from None
        self.saved_episodes = self.completed
        self.tracker.flush()
        self.tracker.log_artifact(self.checkpoint_path, "checkpoints")

    def load(self, path: Path) -> None:
        """Resume from a checkpoint this trainer could have written; anything else (another
        design space or grid, a missing key, a wrong type, shape or dtype, NaN weights,
        counts that disagree) is refused in one line (``UsageError``), checked before any
        of it is used."""
        state = load_checkpoint(path)
        source = f"checkpoint {path}"
        check_compatible(state, self.space, self.train.terrain.observation, source)
        check_controller(state, self.recorded_config.get(CONTROLLER_IDENTITY), source)
        template = to_safe(self.state_dict())
        template["design_space"] = ANY  # checked above, with a message that says why
        template["learner"]["optimizer"] = ANY  # checked against the optimizer below
        for key, value in template["replay"].items():
            if isinstance(value, torch.Tensor):
                template["replay"][key] = value[:0]  # rows: any number (checked below)
        template["completed_ids"] = template["completed_ids"][:0]
        template["pending"] = []
        if trained_weights_key(state) == "learner.averaged" and self.learner.averaged is None:
            # Resuming without it would drop the run's average silently.
            raise UsageError(
                f"{source}: 'learner.averaged' holds a weight average and this run keeps "
                "none: resume with the dqn.weight_average the run was trained with"
            )
        check_like(state, template, "", source)
        check_optimizer_state(
            state["learner"]["optimizer"], self.learner.optimizer, "learner.optimizer", source
        )
        check_progress(state, self.space, self.replay.capacity, source)
        try:
            self.learner.load_state_dict(state["learner"])
            self.replay.load_state_dict(state["replay"])
            counters = state["counters"]
            self.completed = int(counters["completed"])
            self.next_episode_id = int(counters["next_episode_id"])
            self.duplicates = int(counters["duplicates"])
            if self.validator is not None:
                self.validator.round = int(counters["eval_round"])
            self.completed_ids = {int(i) for i in state["completed_ids"].tolist()}
            self.rng.bit_generator.state = state["rng"]
            torch.set_rng_state(state["torch_rng"])
        except (KeyError, TypeError, ValueError, RuntimeError, IndexError) as error:
            # What the checks above cannot know (a random generator's own state format):
            # the library's reason, by type and first line.
            raise UsageError(
                f"{source}: not a checkpoint this run can resume "
                f"({type(error).__name__}: {first_line(error)})"
            ) from None
        self.tracker.restore_metrics(list(state.get("unlogged_metrics", [])))
        self.saved_episodes = self.completed
        # Episodes that were out on the pool when the checkpoint was written run again (the
        # learner draws their grids itself: they are few, and once), and courses that were
        # being prepared are prepared again.
        for out in state["pending"]:
            episode_id = int(out["episode_id"])
            terrain = self._course(episode_id)
            if not out["actions"]:
                self.schedule.add(Episode(episode_id, terrain))
                self.pool.submit(EpisodeRequest.preparation(CoursePreparation(episode_id, terrain)))
                continue
            grid = observation_grid(generate_height_map(terrain), terrain.observation)
            episode = Episode(episode_id, terrain, grid=grid, actions=tuple(out["actions"]))
            self.schedule.add(episode)
            if self.space.is_valid(self.space.from_actions(episode.actions or ())):
                self.pool.submit(self._request(episode, None))
            else:
                self.schedule.arrive(episode_id, INVALID_REWARD, None)

    # -- the loop ------------------------------------------------------------------------
    def request_stop(self) -> None:
        """Stop at once (a SIGTERM): no new episode, the ones out left pending for the resume
        (unlike ``should_stop``, which waits for them), a final checkpoint. Safe to call
        from a signal handler (it sets a flag)."""
        self._stop_requested = True

    @property
    def stop_requested(self) -> bool:
        return self._stop_requested

    def run(self, should_stop: Callable[[], bool] | None = None) -> TrainSummary:
        """Train to ``train.episodes``, or until ``should_stop()`` says so: then no new
        episode starts and the ones out on the pool are waited for, so none is lost."""
        train = self.train
        self._stopping = False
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
        self.in_loop = True
        try:
            # Every worker gets its requests in flight: courses to prepare (after a resume,
            # the pending episodes went out in ``load``).
            for _ in range(self.schedule.capacity - len(self.schedule)):
                self._prepare_next(None)
            # After a SIGTERM nothing out on the pool is waited for: a scheduler signals the
            # whole process group, so the actors (and an embedded Ray's own processes) are
            # stopping too. Those episodes stay pending in the checkpoint and go out again
            # on resume; a time limit waits for them, the actors being alive.
            while (self.completed < train.episodes and not self._stopping) or (
                not self._stop_requested
                and (self.validating or (self._stopping and self.schedule.out > 0))
            ):
                if not self._stopping and (
                    self._stop_requested or (should_stop is not None and should_stop())
                ):
                    self._stopping = True
                before = self.completed
                for result in self.pool.wait(timeout=1.0):
                    if result.kind is EpisodeKind.VALIDATION:
                        if self.validator is not None:
                            self.validator.take(result, self.completed)
                    else:
                        self._take(result)
                self._advance()
                bar.update(self.completed - before)
                bar.set_postfix(
                    evals_s=f"{self._evaluations / max(self.clock() - self._wall_start, 1e-9):.2f}",
                    T=f"{self.temperature.value(self.completed):.2f}",
                    reward=f"{np.mean(self.recent_rewards) if self.recent_rewards else 0:.2f}",
                    refresh=False,
                )
                if (
                    self.validator is not None
                    and self.completed >= next_eval
                    and not self.validating
                    and not self._stopping
                ):
                    next_eval += train.eval_interval
                    self.validator.start(self.learner.trained, self.completed)
                if self.completed >= next_checkpoint and not self.validating:
                    next_checkpoint += train.checkpoint_interval
                    self.save()
            self._pay_updates()
            if self._window:
                self._log_window()
            self.save()
        finally:
            self.in_loop = False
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
