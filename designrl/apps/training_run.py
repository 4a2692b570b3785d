"""``designrl train``: wires config, MLflow, Ray and the trainer together.

A resumed checkpoint is checked before anything starts. Then the Ray runtime and its actors
start while, in a second thread, the MLflow run is created (each costs seconds, and neither
needs the other); a store that refuses stops the actors again, and the checkpoint folder is
only taken once the run exists, so a bad store leaves nothing behind. A failed run is marked
FAILED, never left RUNNING. Each stage prints one line as it starts (``StageLog``)."""

from __future__ import annotations

import contextlib
import json
import os
import signal
import sys
import tempfile
import time
from collections.abc import Iterator
from concurrent.futures import Future, ThreadPoolExecutor
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from designrl.apps.startup import StageLog
from designrl.apps.stop_signal import TermSignal, stopping_on_sigterm
from designrl.config.loading import to_dict, to_yaml
from designrl.config.schema import AppConfig, LoggerName
from designrl.errors import ServiceError, Stopped, UsageError
from designrl.rl.builder import make_q_network, make_trainer
from designrl.rl.checkpoint import (
    RUN_ID,
    check_training_checkpoint,
    check_weights,
    entry,
    load_checkpoint,
)
from designrl.rl.network import QNetwork
from designrl.rl.resume_checks import CONTROLLER_IDENTITY, check_design_space
from designrl.rl.rollouts import RolloutPool, make_rollout_pool
from designrl.rl.trainer import CHECKPOINT_NAME, Trainer, TrainSummary, check_mirror
from designrl.rl.uncertainty import (
    CalibrationSample,
    UncertaintyModel,
    calibrate_on_pool,
    calibration_count,
    write_samples,
)
from designrl.runtime.files import exclusive_lock
from designrl.runtime.ray_pool import RayRuntime
from designrl.runtime.tracking import (
    MlflowTracker,
    NullTracker,
    Tracker,
    default_tracking_uri,
    download_checkpoint,
    flatten,
    git_commit,
    q_network_signature,
)
from designrl.sim.cache import simulator_key
from designrl.sim.controllers import controller_identity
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
    """A checkpoint path, or the latest checkpoint of an MLflow run id.

    Anything at the path (a directory, a FIFO, a device, a symlink) is a checkpoint path,
    refused by ``load_checkpoint``'s file rules; only a name that is not there is a run."""
    assert config.resume is not None
    path = Path(config.resume).expanduser()
    if os.path.lexists(path):
        return path, None
    if path.suffix == ".pt" or "/" in config.resume:
        raise UsageError(f"resume={config.resume!r}: no such checkpoint file")
    if config.logger.name != "mlflow":
        raise UsageError(f"resume={config.resume!r}: not a file, and logger=none has no runs")
    return download_checkpoint(config.logger, config.resume, workdir), config.resume


def _check_resumable(
    payload: dict[str, Any], path: Path, config: AppConfig, space: DesignSpace
) -> None:
    """Refuse, before a tracking run or Ray starts (so a resumed MLflow run is not marked
    FAILED for it), a checkpoint that is no training checkpoint (the reference network,
    say) or whose design space or network is not this config's; the trainer checks the
    rest when it loads it."""
    source = f"checkpoint {path}"
    check_training_checkpoint(payload, source)
    check_design_space(payload, space, source)
    expected = make_q_network(config, space).state_dict()
    check_weights(
        entry(payload, "learner.online", dict, source), expected, "learner.online", source
    )


def remove_if_empty(folder: Path) -> None:
    """A fresh run's folder that never got a checkpoint (the run failed first) goes."""
    with contextlib.suppress(OSError):
        folder.rmdir()


def train(
    config: AppConfig, progress: bool = True, sweep: SweepMembership | None = None
) -> TrainSummary:
    """Train with the configured pool and tracker; returns the run's summary.

    One writer per run: the checkpoint being written is locked (``<checkpoint>.lock``,
    held until the process ends), and so are a resumed checkpoint file and a resumed
    MLflow run, so a second ``train resume=`` of the same checkpoint or run is refused in
    one line while the first runs."""
    space = make_design_space(config)
    check_mirror(config.train, space, config.robot)  # refused before any run or folder exists
    name = run_name(config, sweep)
    with (
        tempfile.TemporaryDirectory(prefix="designrl-resume-") as workdir,
        contextlib.ExitStack() as locks,
    ):
        resume_path: Path | None = None
        resume_run: str | None = None
        locked: set[Path] = set()
        checkpoint_dir = Path(config.train.checkpoint_dir).resolve()
        if config.resume:
            resume_path, resume_run = _resume_source(config, Path(workdir))
            payload = load_checkpoint(resume_path)
            _check_resumable(payload, resume_path, config, space)
            saved_run = payload.get("run_id")
            del payload  # the trainer loads it again; not held twice for the whole run
            resume_run = resume_run or (str(saved_run) if saved_run else None)
            if resume_run is not None:
                # The run goes on in a new folder: the run is what two resumes must not share
                # (the lock lives in train.checkpoint_dir, so runs started from one folder
                # see each other).
                if not RUN_ID.fullmatch(resume_run):  # it names the lock file
                    raise UsageError(f"resume={resume_run!r}: not an MLflow run id")
                run_lock = checkpoint_dir / f"mlflow-run-{resume_run}"
                locks.enter_context(exclusive_lock(run_lock, f"MLflow run {resume_run}"))
            else:  # the checkpoint itself is written on: no other run may resume it now
                locks.enter_context(exclusive_lock(resume_path, f"checkpoint {resume_path}"))
                locked.add(resume_path.resolve())
        checkpoint_path = (
            resume_path
            if resume_path is not None and resume_run is None
            else checkpoint_dir / name / CHECKPOINT_NAME
        )
        stage = StageLog(enabled=progress)
        stage(f"checkpoint folder {checkpoint_path.parent}")
        pool, runtime, tracker = start_pool_and_tracker(
            config, name, space, sweep, resume_run, stage
        )
        # After the pool: ray.init installs the process's own SIGTERM handler, replaced here.
        with stopping_on_sigterm() as term, ending_run(tracker, pool):
            if checkpoint_path.resolve() not in locked:
                # A fresh folder: taken after the tracking run starts, so a store that is
                # not there leaves no folder behind.
                locks.callback(remove_if_empty, checkpoint_path.parent)
                locks.enter_context(
                    exclusive_lock(checkpoint_path, f"checkpoint {checkpoint_path}")
                )
            summary = _train_on(
                pool, runtime, config, space, checkpoint_path, tracker, resume_path, stage, term
            )
    return summary


@contextlib.contextmanager
def ending_run(tracker: Tracker, pool: RolloutPool) -> Iterator[None]:
    """End the tracking run with its block: FINISHED, KILLED (interrupted) or FAILED, the
    pool closed either way, and a failure never hidden by the tracker's own."""
    try:
        yield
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
    finally:
        pool.close()
    tracker.finish("FINISHED")


def _finish_after_error(tracker: Tracker, status: str, wait: bool = True) -> None:
    """Close the run without hiding the error that ended it."""
    try:
        tracker.finish(status, wait=wait)
    except Exception as error:
        print(f"designrl: warning: {error}", file=sys.stderr)


def _start_tracker(
    config: AppConfig,
    name: str,
    space: DesignSpace,
    sweep: SweepMembership | None,
    resume_run: str | None,
    stage: StageLog,
) -> Tracker:
    uri = default_tracking_uri(config.logger)
    stage(f"MLflow: {'reopening run ' + resume_run if resume_run else 'creating a run'} in {uri}")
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
    stage(f"MLflow: run {tracker.run_id} ready")
    return tracker


def start_pool_and_tracker(
    config: AppConfig,
    name: str,
    space: DesignSpace,
    sweep: SweepMembership | None,
    resume_run: str | None,
    stage: StageLog,
) -> tuple[RolloutPool, RayRuntime, Tracker]:
    """The rollout actors, and the run's tracker (``_start_tracker``, for ``logger=mlflow``)
    started meanwhile in another thread: each costs seconds, and neither needs the other."""
    with ThreadPoolExecutor(max_workers=1, thread_name_prefix="mlflow-start") as starter:
        tracking = (
            starter.submit(_start_tracker, config, name, space, sweep, resume_run, stage)
            if config.logger.name is LoggerName.mlflow
            else None
        )
        return _start_pool_beside(config, tracking, stage)


def _start_pool_beside(
    config: AppConfig, tracking: Future[Tracker] | None, stage: StageLog
) -> tuple[RolloutPool, RayRuntime, Tracker]:
    """The rollout actors (started here) and the tracker (started by ``tracking``, in
    another thread, meanwhile); if either fails, the other is undone."""
    try:
        address = config.ray.address or os.environ.get("RAY_ADDRESS")
        stage(f"Ray: joining the cluster at {address}" if address else "Ray: starting a runtime")
        pool, runtime = make_rollout_pool(config)
        stage(_ray_line(runtime, pool.num_workers))
    except BaseException:
        if tracking is not None:
            with contextlib.suppress(Exception):
                _finish_after_error(tracking.result(), "FAILED")
        raise
    try:
        return pool, runtime, tracking.result() if tracking is not None else NullTracker()
    except BaseException:
        pool.close()
        raise


def _ray_line(runtime: RayRuntime, actors: int) -> str:
    where = "embedded runtime" if runtime.embedded else "cluster"
    return (
        f"Ray: {where} at {runtime.address}, {runtime.cpus} CPUs; {actors} rollout actors starting"
    )


def calibrate_network(
    config: AppConfig, pool: RolloutPool, network: QNetwork, space: DesignSpace, seed: int
) -> tuple[UncertaintyModel, list[CalibrationSample]]:
    """``network``'s uncertainty model, and the samples it was fitted on, from the
    calibration courses of the run with ``seed``, as ``config.train`` asks (their number,
    designs, bands and fit): one call for training and ``designrl calibrate``."""
    return calibrate_on_pool(
        pool,
        network,
        space,
        config.train.terrain,
        config.train.calibration_terrains,
        config.trials_per_design(),
        seed,
        simulator_key(config),
        config.train.calibration_designs,
        config.train.calibration_bands,
        config.train.calibration_fit,
    )


def _calibrate(
    config: AppConfig,
    space: DesignSpace,
    pool: RolloutPool,
    trainer: Trainer,
    tracker: Tracker,
    stage: StageLog,
) -> None:
    """Fit the estimates' uncertainty on fresh simulated courses and record it in the final
    checkpoint (which ``select`` reads it from) and in MLflow."""
    courses = config.train.calibration_terrains
    per_course = calibration_count(len(space.valid_designs()), config.train.calibration_designs)
    stage(
        f"calibrating the estimates' uncertainty on {courses} simulated courses, "
        f"{per_course} designs each"
    )
    model, samples = calibrate_network(config, pool, trainer.learner.trained, space, config.seed)
    trainer.uncertainty = model.to_json()
    trainer.save()
    # The samples beside the checkpoint and in MLflow: residuals to review, and what another
    # model form can be refitted on without simulating again.
    kept = write_samples(trainer.checkpoint_path, model, samples)
    tracker.log_artifact(kept, "calibration")
    tracker.log_metrics(
        {
            "calibration/scale": model.scale,
            "calibration/floor": model.floor,
            "calibration/step_scale": model.step_scale,
            "calibration/within_1std": model.within_1std,
            "calibration/within_2std": model.within_2std,
            **{f"calibration/band_floor_{b}": f for b, f in enumerate(model.band_floors)},
        },
        step=trainer.completed,
    )


def _train_on(
    pool: RolloutPool,
    runtime: RayRuntime,
    config: AppConfig,
    space: DesignSpace,
    checkpoint_path: Path,
    tracker: Tracker,
    resume_path: Path | None,
    stage: StageLog,
    term: TermSignal,
) -> TrainSummary:
    placed = False

    def record_placements() -> None:
        # Where the actors run: the cluster tests and the sweep summary read these back.
        # Asked once the actors are up (after the first episode), not waited for before.
        nonlocal placed
        placed = True
        placements = pool.placements()
        tracker.set_tags(
            {
                "ray.address": runtime.address,
                "ray.actor_nodes": ",".join(sorted({node for node, _ in placements})),
                "ray.actor_pids": ",".join(str(pid) for _, pid in placements),
            }
        )

    def first_episode() -> None:
        stage("first episode finished: training")
        record_placements()

    trainer = make_trainer(
        config,
        space,
        pool,
        checkpoint_path,
        tracker,
        progress=stage.enabled,
        on_first_episode=first_episode,
    )
    if resume_path is not None:
        trainer.load(resume_path)
    else:
        identity = json.dumps(controller_identity(config.controller), sort_keys=True)
        tracker.log_text(f"{to_yaml(config)}{CONTROLLER_IDENTITY}: {identity}\n", "config.yaml")
    term.trainer = trainer
    summary = trainer.run()
    if trainer.stop_requested:
        # Before calibration (minutes): a scheduler that sent SIGTERM kills soon after.
        raise Stopped(
            f"stopped by SIGTERM after {summary.episodes} episodes, checkpoint written; "
            f"continue with: designrl train resume={checkpoint_path}",
            signal.SIGTERM,
        )
    if not placed:  # no episode was left to run
        record_placements()
    if config.train.calibration_terrains and summary.episodes >= config.train.episodes:
        _calibrate(config, space, pool, trainer, tracker, stage)
    shape = config.train.terrain.observation.shape
    network = make_q_network(config, space)
    network.load_state_dict(trainer.learner.trained.state_dict())
    signature = q_network_signature((shape[0], shape[1]), space.state_size, space.n_modules)
    # The model can only go to the store once every metric has (and the store is there).
    tracker.wait_for_store("logging the final model", checkpoint_path)
    tracker.log_model(network, signature)
    return summary
