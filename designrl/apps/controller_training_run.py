"""``designrl train-controller``: wires config, MLflow, Ray and the controller trainer
together, as ``designrl.apps.training_run`` does for the design DQN (the same stages, the
same locks, the same run states)."""

from __future__ import annotations

import contextlib
import shlex
import sys
import time
from pathlib import Path

from designrl.apps.startup import StageLog
from designrl.apps.training_run import (
    ending_run,
    remove_if_empty,
    start_pool_and_tracker,
)
from designrl.config.loading import to_yaml
from designrl.config.schema import AppConfig, LoggerName
from designrl.errors import UsageError
from designrl.evaluate.plots import plot_controller_training
from designrl.rl.controller_training import (
    CHECKPOINT_NAME,
    ControllerTrainer,
    ControllerTrainingSummary,
)
from designrl.runtime.files import exclusive_lock
from designrl.runtime.tracking import git_commit, training_history
from designrl.sim.factory import make_design_space

# What the training curve plots (train-controller logs them once per generation).
CURVE_KEYS = ("fitness/mean", "fitness/max", "fitness/mean_policy", "eval/mean_distance")


def _run_name(config: AppConfig) -> str:
    return f"controller__seed{config.seed}__{time.strftime('%Y%m%d-%H%M%S')}"


def train_controller(config: AppConfig, progress: bool = True) -> ControllerTrainingSummary:
    """One run: fresh in ``es.checkpoint_dir/<run name>/``, or ``resume=<checkpoint>``,
    which continues that checkpoint (and its MLflow run) in place."""
    if config.controller.name != "scripted":
        raise UsageError(
            f"controller={config.controller.name}: train-controller evolves the scripted "
            "gait's reflexes; run it with controller=scripted (the default)"
        )
    space = make_design_space(config)
    name = _run_name(config)
    resume = Path(config.resume).expanduser() if config.resume else None
    if resume is not None and not resume.is_file():
        raise UsageError(f"resume={config.resume!r}: no such controller checkpoint")
    checkpoint_path = resume or Path(config.es.checkpoint_dir).resolve() / name / CHECKPOINT_NAME
    # Bad settings or a checkpoint this run cannot resume are refused before Ray or a
    # tracking run starts (which would be left FAILED for it).
    probe = ControllerTrainer(config, None, space, checkpoint_path)
    if resume is not None:
        probe.load(resume)
    resume_run = probe.saved_run_id
    provenance = {
        "train_command": "designrl train-controller " + shlex.join(sys.argv[2:]),
        "commit": git_commit(),
        "trained": time.strftime("%Y-%m-%d %H:%M:%S UTC", time.gmtime()),
    }
    stage = StageLog(enabled=progress)
    stage(f"checkpoint folder {checkpoint_path.parent}")
    with contextlib.ExitStack() as locks:
        if resume is not None:
            locks.enter_context(exclusive_lock(resume, f"checkpoint {resume}"))
        pool, _, tracker = start_pool_and_tracker(config, name, space, None, resume_run, stage)
        with ending_run(tracker, pool):
            trainer = ControllerTrainer(
                config, pool, space, checkpoint_path, tracker, stage.enabled, provenance
            )
            if resume is not None:
                trainer.load(resume)
            else:
                locks.callback(remove_if_empty, checkpoint_path.parent)
                locks.enter_context(
                    exclusive_lock(checkpoint_path, f"checkpoint {checkpoint_path}")
                )
                tracker.set_tags({"kind": "controller"})
                tracker.log_text(to_yaml(config), "config.yaml")
            stage(f"evolving: {len(trainer.designs)} designs, {trainer.shape.size} parameters")
            summary = trainer.run()
            tracker.wait_for_store("logging the policy", checkpoint_path)
            tracker.log_artifact(summary.policy, "controller")
            tracker.log_artifact(summary.checkpoint, "controller")
            curve = _plot_curve(config, summary.run_id, checkpoint_path.parent)
            if curve is not None:
                tracker.log_artifact(curve, "controller")
    return summary


def _plot_curve(config: AppConfig, run_id: str | None, folder: Path) -> Path | None:
    """The run's fitness and evaluation curve over all its generations (resumes included,
    read back from the store), beside the policy; none without an MLflow run."""
    if not run_id or config.logger.name is not LoggerName.mlflow:
        return None
    history = training_history(config.logger, run_id, CURVE_KEYS)
    if not any(history.values()):
        return None
    path = folder / "training_curve.png"
    plot_controller_training(history, path)
    return path
