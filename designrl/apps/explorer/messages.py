"""What the live view's worker process tells the app, one message class per event.

Messages go through a ``multiprocessing`` queue, so each is a module-level frozen
dataclass (picklable, and nothing the app reads can change on the way). The app dispatches
on the class (``match``), not on a tag string. Every message but ``WorkerReady`` names the
job it belongs to, so the app can drop what a replaced job still sends.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any


@dataclass(frozen=True)
class DesignFigures:
    """One design's distances (m) over the trials of a check by simulation.

    Attributes:
        mean: mean distance over the trials.
        min: shortest distance.
        max: longest distance.
    """

    mean: float
    min: float
    max: float

    def to_json(self) -> dict[str, float]:
        """As the page's check table reads it, rounded to 0.1 mm as ``designrl rank`` does."""
        return {"mean": round(self.mean, 4), "min": round(self.min, 4), "max": round(self.max, 4)}


@dataclass(frozen=True)
class WorkerReady:
    """The worker's simulator is built: it takes jobs."""


@dataclass(frozen=True)
class JobStarted:
    """The worker began ``job`` (a drive or a check)."""

    job: int


@dataclass(frozen=True)
class FrameRendered:
    """One control step of a drive, rendered.

    Attributes:
        job: the drive.
        trial: the trial it belongs to, from 0.
        step: the control step, from 0.
        distance: distance driven so far in this trial (m).
        jpeg: the frame as JPEG bytes.
        sent_at: wall-clock time (``time.time()``) it was sent, for the frame rate.
    """

    job: int
    trial: int
    step: int
    distance: float
    jpeg: bytes
    sent_at: float


@dataclass(frozen=True)
class TrialFinished:
    """A trial of a drive ended.

    Attributes:
        job: the drive.
        trial: the trial, from 0.
        distance: distance it reached (m).
        failure: why the simulator gave up on it, or None.
    """

    job: int
    trial: int
    distance: float
    failure: str | None


@dataclass(frozen=True)
class DesignSimulated:
    """One design of a check by simulation is done.

    Attributes:
        job: the check.
        design: the design's module letters.
        figures: its distances over the check's trials.
        done: designs simulated so far, this one included.
        total: designs the check simulates.
    """

    job: int
    design: str
    figures: DesignFigures
    done: int
    total: int


@dataclass(frozen=True)
class JobCancelled:
    """A job stopped early because a newer one (or a stop) replaced it.

    Attributes:
        job: the replaced job.
        trial: the trial it stopped in (a check: the index of the design it was on).
        step: the control step it stopped at.
    """

    job: int
    trial: int
    step: int

    def to_json(self) -> dict[str, Any]:
        """As ``/api/health`` reports the last cancel."""
        return {"job": self.job, "trial": self.trial, "step": self.step}


@dataclass(frozen=True)
class JobDone:
    """A job ran to its end."""

    job: int


@dataclass(frozen=True)
class JobFailed:
    """A job raised; the worker stays up for the next one.

    Attributes:
        job: the job.
        message: one line for the page, naming what failed.
    """

    job: int
    message: str


WorkerEvent = (
    WorkerReady
    | JobStarted
    | FrameRendered
    | TrialFinished
    | DesignSimulated
    | JobCancelled
    | JobDone
    | JobFailed
)
