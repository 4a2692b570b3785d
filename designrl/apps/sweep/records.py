"""What a sweep's processes share and leave behind, as typed records: the sweep context
(``designrl_sweep.json``), each job's record (``designrl_job.json``) and the summary, with
the best job and the markdown/CSV tables."""

from __future__ import annotations

import csv
import io
import json
import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Literal, cast

from designrl.rl.trainer import SUMMARY_METRICS
from designrl.runtime.files import atomic_write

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


def write_json(path: Path, payload: dict[str, Any]) -> None:
    with atomic_write(path) as temporary:
        temporary.write_text(json.dumps(payload, indent=2))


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
