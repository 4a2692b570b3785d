"""``designrl train``: wires config, MLflow, Ray and the trainer together, in that order, so
a bad store fails before any actor starts and a failed run is marked FAILED, never left
RUNNING."""

from __future__ import annotations

import sys
import tempfile
import time
from dataclasses import dataclass
from pathlib import Path

from designrl.config.loading import to_dict, to_yaml
from designrl.config.schema import AppConfig, LoggerName
from designrl.errors import ServiceError, UsageError
from designrl.rl.builder import make_q_network, make_rollout_pool, make_trainer
from designrl.rl.checkpoint import load_checkpoint
from designrl.rl.trainer import CHECKPOINT_NAME, TrainSummary
from designrl.runtime.tracking import (
    MlflowTracker,
    NullTracker,
    Tracker,
    download_checkpoint,
    flatten,
    git_commit,
    q_network_signature,
)
from designrl.sim.design import DesignSpace
from designrl.sim.factory import make_design_space


@dataclass(frozen=True)
class SweepMembership:
    """A job of a ``train -m`` sweep: its MLflow run is a child of the sweep's parent run."""

    sweep_id: str
    parent_run_id: str | None
    job: int
    overrides: tuple[str, ...]

    def tags(self) -> dict[str, str]:
        tags = {
            "sweep_id": self.sweep_id,
            "sweep_job": str(self.job),
            "sweep_overrides": " ".join(self.overrides) or "(none)",
        }
        if self.parent_run_id:
            tags["mlflow.parentRunId"] = self.parent_run_id
        return tags


def run_name(config: AppConfig, sweep: SweepMembership | None = None) -> str:
    """Readable and unique: ``{experiment}__seed{seed}__{time}`` (``__job{N}`` in a sweep,
    whose parallel jobs may start in the same second)."""
    name = f"{config.experiment_name}__seed{config.seed}__{time.strftime('%Y%m%d-%H%M%S')}"
    return f"{name}__job{sweep.job}" if sweep is not None else name


def _resume_source(config: AppConfig, workdir: Path) -> tuple[Path, str | None]:
    """A checkpoint path, or the latest checkpoint of an MLflow run id."""
    assert config.resume is not None
    path = Path(config.resume).expanduser()
    if path.is_file():
        return path, None
    if path.suffix == ".pt" or "/" in config.resume:
        raise UsageError(f"resume={config.resume!r}: no such checkpoint file")
    if config.logger.name != "mlflow":
        raise UsageError(f"resume={config.resume!r}: not a file, and logger=none has no runs")
    return download_checkpoint(config.logger, config.resume, workdir), config.resume


def train(
    config: AppConfig, progress: bool = True, sweep: SweepMembership | None = None
) -> TrainSummary:
    """Train with the configured pool and tracker; returns the run's summary."""
    space = make_design_space(config)
    name = run_name(config, sweep)
    with tempfile.TemporaryDirectory(prefix="designrl-resume-") as workdir:
        resume_path: Path | None = None
        resume_run: str | None = None
        if config.resume:
            resume_path, resume_run = _resume_source(config, Path(workdir))
            saved_run = load_checkpoint(resume_path).get("run_id")
            resume_run = resume_run or (str(saved_run) if saved_run else None)
        checkpoint_path = (
            resume_path
            if resume_path is not None and resume_run is None
            else Path(config.train.checkpoint_dir).resolve() / name / CHECKPOINT_NAME
        )
        tracker: Tracker = NullTracker()
        if config.logger.name is LoggerName.mlflow:
            tracker = MlflowTracker.start(
                config.logger,
                name,
                params=flatten(to_dict(config)),
                tags={
                    "git_commit": git_commit(),
                    "design_space": space.name,
                    "experiment": config.experiment_name,
                    "seed": str(config.seed),
                    **(sweep.tags() if sweep is not None else {}),
                },
                resume_run_id=resume_run,
            )
        try:
            summary = _train_with_ray(
                config, space, checkpoint_path, tracker, resume_path, progress
            )
        except KeyboardInterrupt:
            _finish_after_error(tracker, "KILLED")
            raise
        except ServiceError:
            # The store already had logger.retry_s to come back: do not wait a second time.
            _finish_after_error(tracker, "FAILED", wait=False)
            raise
        except BaseException:
            _finish_after_error(tracker, "FAILED")
            raise
    tracker.finish("FINISHED")
    return summary


def _finish_after_error(tracker: Tracker, status: str, wait: bool = True) -> None:
    """Close the run without hiding the error that ended it."""
    try:
        tracker.finish(status, wait=wait)
    except Exception as error:
        print(f"designrl: warning: {error}", file=sys.stderr)


def _train_with_ray(
    config: AppConfig,
    space: DesignSpace,
    checkpoint_path: Path,
    tracker: Tracker,
    resume_path: Path | None,
    progress: bool,
) -> TrainSummary:
    pool, runtime = make_rollout_pool(config)
    try:
        # Where the actors run: the cluster tests and the sweep summary read these back.
        placements = pool.placements()
        tracker.set_tags(
            {
                "ray.address": runtime.address,
                "ray.actor_nodes": ",".join(sorted({node for node, _ in placements})),
                "ray.actor_pids": ",".join(str(pid) for _, pid in placements),
            }
        )
        trainer = make_trainer(config, space, pool, checkpoint_path, tracker, progress=progress)
        if resume_path is not None:
            trainer.load(resume_path)
        else:
            tracker.log_text(to_yaml(config), "config.yaml")
        summary = trainer.run()
        shape = config.train.terrain.observation.shape
        network = make_q_network(config, space)
        network.load_state_dict(trainer.learner.online.state_dict())
        signature = q_network_signature((shape[0], shape[1]), space.state_size, space.n_modules)
        # The model can only go to the store once every metric has (and the store is there).
        tracker.wait_for_store("logging the final model", checkpoint_path)
        tracker.log_model(network, signature)
        return summary
    finally:
        pool.close()
