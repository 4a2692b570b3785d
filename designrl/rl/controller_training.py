"""``designrl train-controller``: the learned shared controller (``designrl.sim.
modular_policy``) trained by evolution strategies (``designrl.rl.evolution``) on the same
rollout actors as the design DQN.

A generation draws ``es.pairs`` (design, course, trial seed) pairs from its own seed, and
every member of the population is simulated on all of them; results are placed by index,
so the order the actors finish in changes nothing and a run is reproduced by its seed. The
fitness is the distance travelled. Every generation ends with a checkpoint (a small JSON
file: the parameters, Adam's moments, the generation); the run ends by writing the mean
policy as a policy file beside it, which ``controller=learned controller.checkpoint=<it>``
drives with.
"""

from __future__ import annotations

import json
import time
from collections.abc import Callable
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import Any

import numpy as np
from tqdm import tqdm

from designrl.config.schema import AppConfig, ControllerConfig, TerrainConfig
from designrl.errors import UsageError
from designrl.rl.checkpoint import RUN_ID
from designrl.rl.episodes import EpisodeKind, EpisodePool, EpisodeRequest, PolicyParameters
from designrl.rl.evolution import EvolutionState, generation_noise, members, step
from designrl.runtime.tracking import NullTracker, Tracker
from designrl.sim.design import DesignSpace
from designrl.sim.modular_policy import PolicyShape
from designrl.sim.policy_file import (
    PolicyFile,
    gait_constants,
    is_number,
    read_json_document,
    write_policy,
)

CHECKPOINT_NAME = "controller_checkpoint.json"
POLICY_NAME = "policy.json"
FORMAT = "designrl-es-checkpoint"
VERSION = 1
MAX_CHECKPOINT_BYTES = 64 << 20
# The es keys a resume may change: how long it runs, and where its checkpoints go.
RESUMABLE_CHANGES = ("generations", "checkpoint_dir")


@dataclass(frozen=True)
class ScoringPair:
    """One (design, course, trial seed) every member of a generation is simulated on."""

    design: str
    terrain: TerrainConfig
    seed: int


def generation_pairs(
    seed: int, generation: int, designs: list[str], count: int, terrain: TerrainConfig
) -> list[ScoringPair]:
    rng = np.random.default_rng(np.random.SeedSequence([seed, 0x9A15, generation]))
    return [
        ScoringPair(
            designs[int(rng.integers(len(designs)))],
            replace(terrain, seed=int(rng.integers(2**31))),
            int(rng.integers(2**31)),
        )
        for _ in range(count)
    ]


def evaluation_pairs(
    seed: int, designs: list[str], courses: int, terrain: TerrainConfig
) -> list[ScoringPair]:
    """Fixed courses (the same every evaluation of the run), every design on each."""
    rng = np.random.default_rng(np.random.SeedSequence([seed, 0xE7A1]))
    course_seeds = [int(s) for s in rng.integers(2**31, size=courses)]
    return [
        ScoringPair(design, replace(terrain, seed=course), course + 1)
        for course in course_seeds
        for design in designs
    ]


def _is_metric_row(row: Any) -> bool:
    """A metric the store had not taken, as ``Tracker.unlogged_metrics`` gives it."""
    return (
        isinstance(row, list)
        and len(row) == 4
        and isinstance(row[0], str)
        and is_number(row[1])
        and all(type(v) is int and v >= 0 for v in row[2:])
    )


@dataclass
class ControllerTrainingSummary:
    generations: int
    trials: int
    seconds: float
    checkpoint: Path
    policy: Path
    last_eval: dict[str, float] = field(default_factory=dict)
    run_id: str | None = None


class ControllerTrainer:
    """Runs the generations of one ``train-controller`` run on a pool of rollout workers
    (built without one, it only checks its settings and a checkpoint to resume)."""

    def __init__(
        self,
        config: AppConfig,
        pool: EpisodePool | None,
        space: DesignSpace,
        checkpoint_path: Path,
        tracker: Tracker | None = None,
        progress: bool = False,
        provenance: dict[str, Any] | None = None,
    ) -> None:
        self.config = config
        self.es = config.es
        self.pool = pool
        self.tracker: Tracker = tracker or NullTracker()
        self.checkpoint_path = checkpoint_path
        self.policy_path = checkpoint_path.with_name(POLICY_NAME)
        self.progress = progress
        self.provenance = provenance or {}
        self.designs = self._designs(space)
        self.shape = PolicyShape(self.es.hidden)
        self.base: ControllerConfig = replace(config.controller, name="learned")
        self.state = EvolutionState.start(self.shape.initial(config.seed))
        self.trials = 0
        self.last_eval: dict[str, float] = {}
        # The MLflow run of a resumed checkpoint (``load``), which the resume continues.
        self.saved_run_id: str | None = None
        self._eval_pairs = evaluation_pairs(
            config.seed, self.designs, self.es.eval_courses, config.train.terrain
        )

    def _designs(self, space: DesignSpace) -> list[str]:
        valid = [str(d) for d in space.valid_designs()]
        for design in self.es.designs:
            if design not in valid:
                raise UsageError(
                    f"es.designs: {design!r} is not a valid design of {space.name!r} "
                    f"(valid: {', '.join(valid)})"
                )
        return list(self.es.designs) or valid

    # -- simulation on the pool ----------------------------------------------------------
    def _distances(
        self, parameters: np.ndarray, pairs: list[ScoringPair], trials: int
    ) -> np.ndarray:
        """Mean distance of each parameter row on each pair (rows x pairs), simulated on the
        pool; requests go pair by pair, so a worker keeps a course built for many members."""
        if self.pool is None:
            raise RuntimeError("a trainer built without a pool only checks its settings")
        rows = len(parameters)
        for k, pair in enumerate(pairs):
            for m in range(rows):
                policy = PolicyParameters(self.es.hidden, parameters[m], self.base)
                self.pool.submit(
                    EpisodeRequest(
                        k * rows + m,
                        pair.design,
                        pair.terrain,
                        trials,
                        pair.seed,
                        EpisodeKind.EVALUATION,
                        policy=policy,
                    )
                )
        distances = np.full((rows, len(pairs)), np.nan)
        waiting = rows * len(pairs)
        while waiting:
            for result in self.pool.wait(timeout=30):
                k, m = divmod(result.episode_id, rows)
                distances[m, k] = result.reward
                self.trials += len(result.distances)
                waiting -= 1
        return distances

    def evaluate(self) -> dict[str, float]:
        """The mean policy on the fixed courses: distance per design and overall."""
        if not self._eval_pairs:
            return {}
        distances = self._distances(
            self.state.parameters[None, :], self._eval_pairs, self.es.eval_trials
        )[0]
        per_design: dict[str, list[float]] = {}
        for pair, distance in zip(self._eval_pairs, distances, strict=True):
            per_design.setdefault(pair.design, []).append(float(distance))
        metrics = {f"eval/distance/{d}": float(np.mean(v)) for d, v in per_design.items()}
        metrics["eval/mean_distance"] = float(np.mean(distances))
        return metrics

    # -- the loop ------------------------------------------------------------------------
    def run(self, should_stop: Callable[[], bool] | None = None) -> ControllerTrainingSummary:
        es, started = self.es, time.perf_counter()
        if self.state.generation == 0:
            self.last_eval = self.evaluate()  # the scripted gait: where evolution starts
            self.tracker.log_metrics(self.last_eval, step=0)
        bar = tqdm(
            total=es.generations,
            initial=min(self.state.generation, es.generations),
            desc="evolving the controller",
            unit="gen",
            disable=not self.progress,
        )
        while self.state.generation < es.generations:
            if should_stop is not None and should_stop():
                break
            generation_start = time.perf_counter()
            g = self.state.generation
            noise = generation_noise(self.config.seed, g, es.population, self.shape.size)
            population = np.vstack([members(self.state, noise, es.sigma), self.state.parameters])
            pairs = generation_pairs(
                self.config.seed, g, self.designs, es.pairs, self.config.train.terrain
            )
            distances = self._distances(population, pairs, es.trials)
            scores = distances[:-1]  # the mean policy (last row) is scored, not stepped on
            self.state = step(
                self.state, noise, scores, es.sigma, es.learning_rate, es.weight_decay
            )
            seconds = time.perf_counter() - generation_start
            metrics = {
                "fitness/mean": float(scores.mean()),
                "fitness/max": float(scores.mean(axis=1).max()),
                "fitness/mean_policy": float(distances[-1].mean()),
                "es/parameter_norm": float(np.linalg.norm(self.state.parameters)),
                "es/generation_seconds": seconds,
                "es/trials_per_s": distances.size * es.trials / seconds,
            }
            if (
                self.state.generation % es.eval_interval == 0
                or self.state.generation == es.generations
            ):
                self.last_eval = self.evaluate()
                metrics |= self.last_eval
            self.tracker.log_metrics(metrics, step=self.state.generation)
            self.save()
            bar.update(1)
            bar.set_postfix(
                fitness=f"{metrics['fitness/mean']:.2f}",
                mean_policy=f"{metrics['fitness/mean_policy']:.2f}",
            )
        bar.close()
        if not self.checkpoint_path.exists():
            self.save()
        # Written once, at the end: a file that a running evolution rewrote every generation
        # could change between a command's reading it and its actors' driving with it.
        write_policy(self.policy(), self.policy_path)
        return ControllerTrainingSummary(
            self.state.generation,
            self.trials,
            time.perf_counter() - started,
            self.checkpoint_path,
            self.policy_path,
            self.last_eval,
            self.tracker.run_id,
        )

    # -- checkpoints ---------------------------------------------------------------------
    def policy(self) -> PolicyFile:
        provenance = {
            **self.provenance,
            "generations": self.state.generation,
            "seed": self.config.seed,
            "designs": self.designs,
            "es": {k: v for k, v in vars(self.es).items() if k != "checkpoint_dir"},
            "training_terrain": self.config.train.terrain.name,
            "run_id": self.tracker.run_id or "",
        }
        return PolicyFile(self.shape, self.state.parameters, self.base, provenance)

    def state_dict(self) -> dict[str, Any]:
        return {
            "format": FORMAT,
            "version": VERSION,
            "seed": self.config.seed,
            "designs": self.designs,
            "es": {k: v for k, v in vars(self.es).items()},
            "training_terrain": repr(self.config.train.terrain),
            "gait": gait_constants(self.base),
            "generation": self.state.generation,
            "trials": self.trials,
            "parameters": self.state.parameters.tolist(),
            "first_moment": self.state.first_moment.tolist(),
            "second_moment": self.state.second_moment.tolist(),
            "last_eval": self.last_eval,
            "run_id": self.tracker.run_id or "",
            "unlogged_metrics": self.tracker.unlogged_metrics(),
        }

    def save(self) -> None:
        """Checkpoint (with the metrics the store has not taken), then the policy file, then
        flush the metrics: the same order as the DQN trainer, for the same reason."""
        self.checkpoint_path.parent.mkdir(parents=True, exist_ok=True)
        partial = self.checkpoint_path.with_name(self.checkpoint_path.name + ".partial")
        partial.write_text(json.dumps(self.state_dict()))
        partial.replace(self.checkpoint_path)
        self.tracker.flush()

    def load(self, path: Path) -> None:
        """Resume a checkpoint of this run's settings (only ``es.generations`` and
        ``es.checkpoint_dir`` may differ); anything else is refused in one line."""
        source = f"resume={str(path)!r}"
        try:
            state = read_json_document(path, MAX_CHECKPOINT_BYTES, "controller checkpoint")
        except ValueError as error:
            raise UsageError(f"{source}: {error}") from None
        if not isinstance(state, dict) or state.get("format") != FORMAT:
            raise UsageError(f'{source}: not a controller checkpoint (no "format": {FORMAT!r})')
        mine = self.state_dict()
        for key in ("version", "seed", "designs", "training_terrain", "gait"):
            if state.get(key) != mine[key]:
                raise UsageError(
                    f"{source}: {key} is {state.get(key)!r}; this run's is {mine[key]!r}"
                )
        theirs = state.get("es")
        if not isinstance(theirs, dict):
            raise UsageError(f"{source}: es: missing")
        for key, value in mine["es"].items():
            if key not in RESUMABLE_CHANGES and theirs.get(key) != value:
                raise UsageError(
                    f"{source}: trained with es.{key}={theirs.get(key)!r}; this run has "
                    f"es.{key}={value!r} (a resume continues the same run)"
                )
        vectors = []
        for key in ("parameters", "first_moment", "second_moment"):
            values = state.get(key)
            if (
                not isinstance(values, list)
                or len(values) != self.shape.size
                or not all(is_number(v) for v in values)
            ):
                raise UsageError(f"{source}: {key}: must be {self.shape.size} finite numbers")
            vectors.append(np.array(values, dtype=float))
        generation, trials = state.get("generation"), state.get("trials")
        if type(generation) is not int or generation < 0 or type(trials) is not int or trials < 0:
            raise UsageError(f"{source}: generation and trials must be counts")
        parameters, first_moment, second_moment = vectors
        self.state = EvolutionState(parameters, first_moment, second_moment, generation)
        self.trials = trials
        last_eval = state.get("last_eval", {})
        if not isinstance(last_eval, dict) or not all(
            isinstance(k, str) and is_number(v) for k, v in last_eval.items()
        ):
            raise UsageError(f"{source}: last_eval: must map metric names to numbers")
        unlogged = state.get("unlogged_metrics", [])
        if not isinstance(unlogged, list) or not all(_is_metric_row(row) for row in unlogged):
            raise UsageError(f"{source}: unlogged_metrics: must be [key, value, time, step] rows")
        self.last_eval = {k: float(v) for k, v in last_eval.items()}
        run_id = state.get("run_id")
        self.saved_run_id = run_id if isinstance(run_id, str) and RUN_ID.fullmatch(run_id) else None
        self.tracker.restore_metrics(unlogged)
