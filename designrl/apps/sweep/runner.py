"""Hydra multirun sweeps (``designrl train -m ...``), tracked in MLflow.

One sweep is one MLflow parent run, created once in the launching process before Hydra
launches any job (so parallel jobs never race to create a fresh store); every job is a child
run of it.
With a parallel launcher (joblib) the launching process also owns the one Ray runtime every
job joins, and divides its CPUs between the jobs that run at once; the basic launcher runs
the jobs one after another in this process, reusing its Ray runtime.

The launching process and the jobs (which may be other processes) share what they need
through ``<sweep dir>/designrl_sweep.json``; each job leaves ``designrl_job.json`` in its own
output folder, whatever its outcome, and the summary (each job's overrides and final
metrics, the best job) is built from those files at the end, printed, and logged to the
parent run.
"""

from __future__ import annotations

import dataclasses
import json
import math
import os
import time
import uuid
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from hydra import initialize_config_dir
from hydra.core.global_hydra import GlobalHydra
from hydra.core.hydra_config import HydraConfig
from hydra.types import RunMode
from omegaconf import DictConfig, OmegaConf

from designrl.apps.sweep.plan import validate_sweep
from designrl.apps.sweep.records import (
    CONTEXT_FILE,
    JOB_FILE,
    JobRecord,
    SweepContext,
    SweepSummary,
    summary_tables,
    write_json,
)
from designrl.apps.training_run import SweepMembership, train
from designrl.config.loading import CONF_DIR
from designrl.config.schema import AppConfig, LoggerConfig, LoggerName, RayConfig
from designrl.config.store import register_configs
from designrl.errors import first_line
from designrl.runtime.files import atomic_write
from designrl.runtime.ray_pool import connect, disconnect
from designrl.runtime.tracking import MlflowTracker, default_tracking_uri, git_commit


@dataclass
class _ActiveSweep:
    context: SweepContext
    tracker: Any  # MlflowTracker of the parent run, or None with logger=none
    owns_ray: bool
    started: float


# Sweeps started in this process, finished by ``finish_sweeps``.


_ACTIVE: list[_ActiveSweep] = []


def _launcher(config: DictConfig) -> tuple[bool, int]:
    """(parallel, jobs at once) of the configured Hydra launcher."""
    launcher = config.hydra.launcher
    if str(launcher._target_).endswith("BasicLauncher"):
        return False, 1
    n_jobs = int(launcher.get("n_jobs", -1) or -1)
    return True, n_jobs if n_jobs > 0 else (os.cpu_count() or 1)


def start_sweep(config: DictConfig) -> _ActiveSweep:
    """Create the parent run and, for a parallel launcher, the shared Ray runtime."""

    parallel, jobs_at_once = _launcher(config)
    sweep_dir = Path(str(config.hydra.sweep.dir)).resolve()
    stamp = time.strftime("%Y%m%d-%H%M%S")
    sweep_id = f"{config.experiment_name}-{stamp}-{uuid.uuid4().hex[:6]}"
    logger = LoggerConfig(**OmegaConf.to_container(config.logger, resolve=True))  # type: ignore[arg-type]
    tracker = None
    tracking_uri = None
    if logger.name is LoggerName.mlflow:
        tracking_uri = default_tracking_uri(logger)
        overrides = list(config.hydra.overrides.task)
        sweeper = str(config.hydra.sweeper._target_).rsplit(".", 1)[-1]
        tracker = MlflowTracker.start(
            dataclasses.replace(logger, tracking_uri=tracking_uri),
            f"sweep__{config.experiment_name}__{stamp}",
            params={},
            tags={
                "sweep_id": sweep_id,
                "sweep_role": "parent",
                "sweep_overrides": " ".join(overrides) or "(none)",
                "sweep_dir": str(sweep_dir),
                "sweeper": sweeper,
                "launcher": str(config.hydra.launcher._target_).rsplit(".", 1)[-1],
                "sweep_metric": str(config.sweep.metric),
                "sweep_direction": str(config.sweep.direction),
                "experiment": str(config.experiment_name),
                "git_commit": git_commit(),
            },
        )
    owns_ray = False
    try:
        if tracker is not None:
            params = config.hydra.sweeper.get("params")
            search_space = OmegaConf.to_container(params) if params is not None else {}
            tracker.log_text(
                OmegaConf.to_yaml({"overrides": overrides, "params": search_space}),
                "sweep/definition.yaml",
            )
        ray_address, actors_per_job = None, None
        if parallel:
            ray_config = RayConfig(**OmegaConf.to_container(config.ray, resolve=True))  # type: ignore[arg-type]
            runtime = connect(ray_config)
            ray_address, owns_ray = runtime.address, runtime.embedded
            # Jobs that run at once share the cluster's CPUs; more actors would only queue.
            actors_per_job = max(1, runtime.cpus // jobs_at_once)
        context = SweepContext(
            sweep_id,
            str(sweep_dir),
            tracker.run_id if tracker is not None else None,
            tracking_uri,
            ray_address,
            actors_per_job,
            parallel,
            str(config.sweep.metric),
            str(config.sweep.direction),
        )
        write_json(sweep_dir / CONTEXT_FILE, dataclasses.asdict(context))
    except BaseException:
        if owns_ray:
            disconnect()
        if tracker is not None:
            tracker.finish("FAILED")  # never leave the parent run RUNNING
        raise
    print(f"sweep {sweep_id}: jobs under {sweep_dir}", flush=True)
    if tracker is not None:
        print(f"MLflow parent run: {tracker.run_id}", flush=True)
    return _ActiveSweep(context, tracker, owns_ray, time.time())


def read_context(sweep_dir: str) -> SweepContext:
    path = Path(sweep_dir).resolve() / CONTEXT_FILE
    return SweepContext(**json.loads(path.read_text()))


def sweep_job(cfg: DictConfig) -> float:
    """The Hydra task function of ``train -m``: one training run, a child of the sweep.

    Returns the job's final ``sweep.metric`` (NaN if the run produced none) for optimizing
    sweepers such as Optuna.
    """

    hydra = HydraConfig.get()
    context = read_context(str(hydra.sweep.dir))
    config: AppConfig = OmegaConf.to_object(cfg)  # type: ignore[assignment]
    ray = config.ray
    if context.ray_address and not ray.address:
        ray = dataclasses.replace(ray, address=context.ray_address)
    if context.actors_per_job and ray.num_actors is None:
        ray = dataclasses.replace(ray, num_actors=context.actors_per_job)
    logger = config.logger
    if context.tracking_uri:
        logger = dataclasses.replace(logger, tracking_uri=context.tracking_uri)
    config = dataclasses.replace(config, ray=ray, logger=logger)
    overrides = tuple(str(o) for o in hydra.overrides.task)
    membership = SweepMembership(
        context.sweep_id, context.parent_run_id, int(hydra.job.num), overrides
    )
    job = int(hydra.job.num)
    job_file = Path(str(hydra.runtime.output_dir)) / JOB_FILE
    try:
        summary = train(config, progress=not context.parallel, sweep=membership)
    except BaseException as error:
        failed = JobRecord(context.sweep_id, job, overrides, "FAILED", error=first_line(error))
        write_json(job_file, failed.to_json())
        raise
    metrics = summary.final_metrics
    record = JobRecord(
        context.sweep_id,
        job,
        overrides,
        "FINISHED",
        run_id=summary.run_id,
        episodes=summary.episodes,
        checkpoint=str(summary.checkpoint),
        metrics=metrics,
    )
    write_json(job_file, record.to_json())
    return float(metrics.get(context.metric, math.nan))


def _job_records(sweep_dir: Path, sweep_id: str) -> list[JobRecord]:
    """This sweep's job records (a reused sweep folder may hold an earlier sweep's too)."""
    records = []
    for path in sweep_dir.glob(f"*/{JOB_FILE}"):
        payload = json.loads(path.read_text())
        # Only this sweep's records are checked: an earlier sweep's are not this one's to judge.
        if payload.get("sweep_id") != sweep_id:
            continue
        try:
            records.append(JobRecord.from_json(payload))
        except ValueError as error:
            raise ValueError(f"{path}: {error}") from None
    return sorted(records, key=lambda r: r.job)


def _log_summary(tracker: Any, sweep_dir: Path, summary: SweepSummary, final: str) -> None:
    """The summary onto the parent run, which is closed whatever of this fails."""
    try:
        for name in ("summary.md", "summary.csv", "summary.json"):
            tracker.log_artifact(sweep_dir / name, "sweep")
        chosen = summary.best()
        if chosen is not None:
            tracker.set_tags({"best_job": str(chosen.job), "best_run_id": chosen.run_id or ""})
            tracker.log_metrics({f"best/{summary.metric}": chosen.metrics[summary.metric]}, 0)
        tracker.log_metrics(
            {"sweep/jobs": len(summary.jobs), "sweep/failed": summary.failures()}, 0
        )
    finally:
        tracker.finish(final)


def finish_sweeps(status: str) -> str:
    """Summarize every sweep this process started and close its parent run; runs whether
    the sweep finished or failed, so a parent run is never left RUNNING."""
    while _ACTIVE:
        active = _ACTIVE.pop()
        context = active.context
        sweep_dir = Path(context.sweep_dir)
        records = _job_records(sweep_dir, context.sweep_id)
        markdown, table_csv, summary = summary_tables(records, context.metric, context.direction)
        summary = dataclasses.replace(
            summary,
            sweep_id=context.sweep_id,
            elapsed_s=round(time.time() - active.started, 1),
        )
        for name, text in (
            ("summary.md", markdown + "\n"),
            ("summary.csv", table_csv),
            ("summary.json", json.dumps(summary.to_json(), indent=2)),
        ):
            with atomic_write(sweep_dir / name) as temporary:
                temporary.write_text(text)
        final = "FAILED" if status == "FINISHED" and summary.failures() else status
        try:
            if active.tracker is not None:
                _log_summary(active.tracker, sweep_dir, summary, final)
        finally:
            if active.owns_ray:
                disconnect()
        print(f"\nsweep {context.sweep_id}: {len(records)} jobs, {final.lower()}")
        print(markdown)
        print(f"summary: {sweep_dir / 'summary.md'}")
        if active.tracker is not None:
            print(f"MLflow parent run: {active.tracker.run_id}")
        status = final
    return status


def run_sweep(overrides: Sequence[str]) -> int:
    """``designrl train -m ...``: validate every job, then hand the sweep to Hydra."""

    register_configs()
    validate_sweep(overrides)
    status = "FAILED"
    with initialize_config_dir(config_dir=str(CONF_DIR), version_base="1.3"):
        hydra_app = GlobalHydra.instance().hydra
        assert hydra_app is not None
        # The parent run and the shared Ray runtime exist before Hydra launches a job, so
        # compose the sweep's config once here; the sweep folder is fixed to the one
        # resolved now (its default name holds the time) so the jobs find the same folder.
        config = hydra_app.compose_config("config", list(overrides), run_mode=RunMode.MULTIRUN)
        if not any(o.startswith("hydra.sweep.dir=") for o in overrides):
            overrides = [*overrides, f"hydra.sweep.dir={config.hydra.sweep.dir}"]
        _ACTIVE.append(start_sweep(config))
        try:
            hydra_app.multirun(
                config_name="config", task_function=sweep_job, overrides=list(overrides)
            )
            status = "FINISHED"
        except KeyboardInterrupt:
            status = "KILLED"
            raise
        finally:
            status = finish_sweeps(status)
    return 0 if status == "FINISHED" else 1
