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

import csv
import dataclasses
import io
import json
import math
import os
import time
import uuid
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Literal, cast

from hydra import initialize_config_dir
from hydra._internal.core_plugins.basic_sweeper import BasicSweeper
from hydra.core.global_hydra import GlobalHydra
from hydra.core.hydra_config import HydraConfig
from hydra.core.override_parser.overrides_parser import OverridesParser
from hydra.errors import HydraException
from hydra.types import RunMode
from omegaconf import DictConfig, OmegaConf

from designrl.apps.train_job import SweepMembership, train
from designrl.config.loading import CONF_DIR, compose_config, load_config
from designrl.config.schema import AppConfig, LoggerConfig, LoggerName, RayConfig
from designrl.config.store import register_configs
from designrl.errors import UsageError, first_line
from designrl.rl.trainer import SUMMARY_METRICS
from designrl.runtime.files import atomic_write
from designrl.runtime.ray_pool import connect, disconnect
from designrl.runtime.tracking import MlflowTracker, default_tracking_uri, git_commit

CONTEXT_FILE = "designrl_sweep.json"
JOB_FILE = "designrl_job.json"


@dataclass(frozen=True)
class SweepContext:
    """What the launching process tells every job of the sweep."""

    sweep_id: str
    sweep_dir: str
    parent_run_id: str | None
    tracking_uri: str | None
    ray_address: str | None
    actors_per_job: int | None
    parallel: bool
    metric: str
    direction: str


JobStatus = Literal["FINISHED", "FAILED"]
JOB_STATUSES: tuple[JobStatus, ...] = ("FINISHED", "FAILED")


@dataclass(frozen=True)
class JobRecord:
    """One job of a sweep, as its ``designrl_job.json`` holds it.

    Fields: ``sweep_id``, the sweep it belongs to; ``job``, Hydra's job number;
    ``overrides``, the job's own overrides; ``status``, ``FINISHED`` or ``FAILED``;
    ``error``, the first line of the failure (a failed job only); ``run_id`` (None without
    MLflow), ``episodes``, ``checkpoint`` and ``metrics`` (the run's final
    ``SUMMARY_METRICS``): a finished job only.
    """

    sweep_id: str
    job: int
    overrides: tuple[str, ...]
    status: JobStatus
    error: str | None = None
    run_id: str | None = None
    episodes: int | None = None
    checkpoint: str | None = None
    metrics: Mapping[str, float] = field(default_factory=dict)

    @property
    def finished(self) -> bool:
        return self.status == "FINISHED"

    def to_json(self) -> dict[str, Any]:
        """The JSON object of ``designrl_job.json``: a failed job's ``error``, or a finished
        job's ``run_id``, ``episodes``, ``checkpoint`` and ``metrics``."""
        payload: dict[str, Any] = {
            "sweep_id": self.sweep_id,
            "job": self.job,
            "overrides": list(self.overrides),
            "status": self.status,
        }
        if self.finished:
            payload.update(
                run_id=self.run_id,
                episodes=self.episodes,
                checkpoint=self.checkpoint,
                metrics=dict(self.metrics),
            )
        else:
            payload["error"] = self.error
        return payload

    @classmethod
    def from_json(cls, payload: Mapping[str, Any]) -> JobRecord:
        """The record of a ``designrl_job.json`` object; ``ValueError`` names what is missing
        or malformed."""
        missing = [k for k in ("sweep_id", "job", "overrides", "status") if k not in payload]
        if missing:
            raise ValueError(f"job record without {', '.join(missing)}")
        status = payload["status"]
        if status not in JOB_STATUSES:
            raise ValueError(f"job record status={status!r}: allowed: {', '.join(JOB_STATUSES)}")
        job, overrides = payload["job"], payload["overrides"]
        if not isinstance(job, int) or not isinstance(overrides, list):
            raise ValueError(
                f"job record job={job!r}, overrides={overrides!r}: need an int and a list"
            )
        metrics = payload.get("metrics") or {}
        if not isinstance(metrics, Mapping):
            raise ValueError(f"job record metrics={metrics!r}: need an object")
        return cls(
            sweep_id=str(payload["sweep_id"]),
            job=job,
            overrides=tuple(str(o) for o in overrides),
            status=cast(JobStatus, status),
            error=payload.get("error"),
            run_id=payload.get("run_id"),
            episodes=payload.get("episodes"),
            checkpoint=payload.get("checkpoint"),
            metrics={str(k): float(v) for k, v in metrics.items()},
        )


@dataclass(frozen=True)
class SweepSummary:
    """The outcome of a sweep, as ``summary.json`` holds it.

    Fields: ``metric`` and ``direction``, what ranks the jobs; ``best_job``, the job number of
    the best finished job (None if no finished job has a finite ``metric``); ``jobs``, every
    job's record in job order; ``sweep_id`` and ``elapsed_s`` (seconds since the sweep
    started), None until the sweep is over.
    """

    metric: str
    direction: str
    best_job: int | None
    jobs: tuple[JobRecord, ...]
    sweep_id: str | None = None
    elapsed_s: float | None = None

    def best(self) -> JobRecord | None:
        """The best job's record, or None."""
        return next((r for r in self.jobs if r.job == self.best_job), None)

    def failures(self) -> int:
        """How many jobs did not finish."""
        return sum(not r.finished for r in self.jobs)

    def to_json(self) -> dict[str, Any]:
        """The JSON object of ``summary.json``."""
        return {
            "metric": self.metric,
            "direction": self.direction,
            "best_job": self.best_job,
            "jobs": [r.to_json() for r in self.jobs],
            "sweep_id": self.sweep_id,
            "elapsed_s": self.elapsed_s,
        }


@dataclass
class _ActiveSweep:
    context: SweepContext
    tracker: Any  # MlflowTracker of the parent run, or None with logger=none
    owns_ray: bool
    started: float


# Sweeps started in this process, finished by ``finish_sweeps``.
_ACTIVE: list[_ActiveSweep] = []


def _write_json(path: Path, payload: dict[str, Any]) -> None:
    with atomic_write(path) as temporary:
        temporary.write_text(json.dumps(payload, indent=2))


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
        _write_json(sweep_dir / CONTEXT_FILE, dataclasses.asdict(context))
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
        _write_json(job_file, failed.to_json())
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
    _write_json(job_file, record.to_json())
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


def best_job(records: Sequence[JobRecord], metric: str, direction: str) -> int | None:
    """Index (into ``records``) of the best finished job by ``metric``, or None."""
    sign = 1.0 if direction == "maximize" else -1.0
    scored = [
        (sign * r.metrics[metric], -i)  # ties go to the earlier job, as Optuna's do
        for i, r in enumerate(records)
        if r.finished and math.isfinite(r.metrics.get(metric, math.nan))
    ]
    return -max(scored)[1] if scored else None


def summary_tables(
    records: Sequence[JobRecord], metric: str, direction: str
) -> tuple[str, str, SweepSummary]:
    """The sweep summary as markdown, CSV and a record (without the sweep's id and time)."""
    best = best_job(records, metric, direction)
    columns = ["job", "overrides", "status", "episodes", *SUMMARY_METRICS, "run_id"]
    rows = []
    for i, record in enumerate(records):
        row: dict[str, Any] = {
            "job": record.job,
            "overrides": " ".join(record.overrides) or "(none)",
            "status": record.status + (" (best)" if i == best else ""),
            "episodes": "" if record.episodes is None else record.episodes,
            "run_id": record.run_id or "",
        }
        for name in SUMMARY_METRICS:
            row[name] = round(record.metrics[name], 4) if name in record.metrics else ""
        rows.append(row)
    lines = [
        "| " + " | ".join(columns) + " |",
        "| " + " | ".join("---" for _ in columns) + " |",
    ]
    lines += ["| " + " | ".join(str(row[c]) for c in columns) + " |" for row in rows]
    if best is None:
        lines.append(f"\nno finished job has {metric}")
    else:
        chosen = records[best]
        lines.append(
            f"\nbest job ({direction} {metric}): #{chosen.job} "
            f"{' '.join(chosen.overrides) or '(none)'} = {chosen.metrics[metric]:.4f}"
        )
    buffer = io.StringIO()
    writer = csv.DictWriter(buffer, fieldnames=columns)
    writer.writeheader()
    writer.writerows(rows)
    summary = SweepSummary(
        metric,
        direction,
        records[best].job if best is not None else None,
        tuple(records),
    )
    return "\n".join(lines), buffer.getvalue(), summary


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


def _job_overrides(overrides: Sequence[str]) -> tuple[list[list[str]], Any]:
    """(each job's overrides, the composed config with its hydra node).

    For Hydra's basic sweeper the jobs are expanded exactly as it will launch them: its
    ``hydra.sweeper.params`` first, the command line after them, the last value of a key
    winning. An optimizing sweeper (Optuna) draws its jobs as it goes: only the fixed part
    can be checked ahead.
    """

    parser = OverridesParser.create()
    try:
        parsed = parser.parse_overrides(list(overrides))
    except HydraException as error:
        raise UsageError(f"bad sweep override: {str(error).splitlines()[0]}") from None
    fixed = [str(o.input_line) for o in parsed if not o.is_sweep_override()]
    load_config(fixed)  # a bad key or type in the fixed part: one line, before anything runs
    composed = compose_config(fixed, return_hydra_config=True)
    if not str(composed.hydra.sweeper._target_).endswith("BasicSweeper"):
        return [fixed], composed
    params = [f"{k}={v}" for k, v in (composed.hydra.sweeper.get("params") or {}).items()]
    try:
        batches = BasicSweeper.split_arguments(parser.parse_overrides([*params, *overrides]), None)
    except HydraException as error:
        raise UsageError(f"bad sweep override: {str(error).splitlines()[0]}") from None
    return [list(job) for batch in batches for job in batch], composed


def validate_sweep(overrides: Sequence[str]) -> int:
    """Compose and check every job's config before the sweep starts; returns the job count
    (1 for an optimizing sweeper, whose jobs are drawn as it goes)."""

    jobs, composed = _job_overrides(overrides)
    sweeper = composed.hydra.sweeper
    for job in jobs:
        config: AppConfig = load_config(job)
        where = f" (job {' '.join(job)})" if job else ""
        if config.resume:
            raise UsageError(
                f"resume={config.resume!r}: a sweep starts new runs; resume one run "
                "at a time with `designrl train resume=...`"
            )
        if config.sweep.metric not in SUMMARY_METRICS:
            raise UsageError(
                f"sweep.metric={config.sweep.metric!r}: allowed: {', '.join(SUMMARY_METRICS)}"
            )
        train = config.train
        if config.sweep.metric.startswith("eval/") and (
            train.eval_terrains < 1 or train.episodes < train.eval_interval
        ):
            raise UsageError(
                f"sweep.metric={config.sweep.metric!r} needs an evaluation, but train.episodes="
                f"{train.episodes} < train.eval_interval={train.eval_interval} or "
                f"train.eval_terrains={train.eval_terrains}{where}"
            )
    direction = sweeper.get("direction")
    if direction is not None:
        direction = str(getattr(direction, "name", direction)).rsplit(".", 1)[-1]
        wanted = str(composed.sweep.direction)
        if direction != wanted:
            raise UsageError(
                f"hydra.sweeper.direction={direction!r} disagrees with sweep.direction="
                f"{wanted!r}: the sweeper would optimize the other way"
            )
    return len(jobs)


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
