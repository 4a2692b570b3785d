"""The live view: a worker process drives one design on one terrain and streams frames.

The worker process (``worker``) owns a headless PyBullet simulator and renders every control
step with TinyRenderer, paced to ``speed`` x real time; this module is the app's side of it.
The web server never simulates, so it keeps answering slider changes while a robot drives.
Jobs are numbered; the number of the job that should run sits in shared memory, and the
worker checks it after every control step, so a newer slider position cancels the stale
simulation within one step (tens of ms) instead of after its 150 steps. A worker that dies
is started again and its job re-run. The worker reports through typed messages
(``messages``), one class per kind of event.
"""

from __future__ import annotations

import asyncio
import contextlib
import logging
import multiprocessing
import queue
import threading
import time
from collections.abc import Callable
from dataclasses import dataclass, field, replace
from typing import Any

from designrl.apps.explorer.messages import (
    DesignFigures,
    DesignSimulated,
    FrameRendered,
    JobCancelled,
    JobDone,
    JobFailed,
    JobStarted,
    TrialFinished,
    WorkerEvent,
    WorkerReady,
)
from designrl.apps.explorer.worker import LiveJob, worker_main
from designrl.config.schema import AppConfig
from designrl.sim.design import DesignSpace
from designrl.sim.terrain import HeightMap

log = logging.getLogger(__name__)

IDLE, STARTING, RUNNING, DONE, CANCELLED, ERROR = (
    "idle",
    "starting",
    "running",
    "done",
    "cancelled",
    "error",
)


# -- the server side -----------------------------------------------------------------------
@dataclass(frozen=True)
class DrivenTrial:
    """A finished trial of the drive the page shows: distance reached (m) and why the
    simulator gave up on it (None: it did not)."""

    distance: float
    failure: str | None

    def to_json(self) -> dict[str, Any]:
        return {"distance": round(self.distance, 3), "failure": self.failure}


@dataclass
class LiveState:
    """What the page shows of the live view; ``version`` grows with every change."""

    version: int = 0
    job: int = 0
    design: str | None = None
    state: str = IDLE
    trial: int = 0
    step: int = 0
    steps: int = 0
    distance: float = 0.0
    trials: tuple[DrivenTrial, ...] = ()
    frame: bytes | None = None
    frames: int = 0  # frames of this job so far
    fps: float = 0.0  # frames per second the worker delivered over the last second
    message: str = ""
    check: bool = False  # a check of the ranking by simulation, not a drive
    # Replaced, never changed in place: a snapshot's shallow copy shares it safely.
    simulated: dict[str, DesignFigures] = field(default_factory=dict)
    progress: tuple[int, int] = (0, 0)  # designs simulated, of

    def to_json(self, image: str | None = None) -> dict[str, Any]:
        """Everything but the frame, as the page's event stream sends it; with ``image``
        (the frame as a data URL) that too, as ``image``."""
        shown: dict[str, Any] = {
            "version": self.version,
            "job": self.job,
            "design": self.design,
            "state": self.state,
            "trial": self.trial,
            "step": self.step,
            "steps": self.steps,
            "distance": round(self.distance, 3),
            "trials": [trial.to_json() for trial in self.trials],
            "frames": self.frames,
            "fps": round(self.fps, 2),
            "message": self.message,
            "check": self.check,
            "simulated": {design: f.to_json() for design, f in self.simulated.items()},
            "progress": list(self.progress),
        }
        if image is not None:
            shown["image"] = image
        return shown


class ChangeNotifier:
    """Wakes asyncio waiters (the event streams) from the thread that reads the worker,
    and from the stop signal's handler."""

    def __init__(self) -> None:
        # Re-entrant: the stop signal's handler runs on the event loop's thread, between
        # two bytecodes of a stream that may hold this lock; a plain lock deadlocked there
        # (CI: SIGTERM with a stream open, the app never exited).
        self._lock = threading.RLock()
        self._waiters: set[tuple[asyncio.AbstractEventLoop, asyncio.Event]] = set()

    def notify(self) -> None:
        with self._lock:
            waiters = list(self._waiters)
        for loop, event in waiters:
            with contextlib.suppress(RuntimeError):  # a loop that has closed
                loop.call_soon_threadsafe(event.set)

    async def wait(self, is_newer: Callable[[], bool], timeout: float) -> None:
        """Return when ``is_newer()`` holds or ``timeout`` passes; registered before the
        check, so a change between the two is never missed."""
        event = asyncio.Event()
        entry = (asyncio.get_running_loop(), event)
        with self._lock:
            self._waiters.add(entry)
        try:
            if not is_newer():
                # asyncio's own TimeoutError: the builtin one only from Python 3.11 on.
                with contextlib.suppress(asyncio.TimeoutError):
                    await asyncio.wait_for(event.wait(), timeout)
        finally:
            with self._lock:
                self._waiters.discard(entry)


class LiveSimulator:
    """Owns the worker process, hands it jobs, and keeps the latest frame and results."""

    def __init__(self, config: AppConfig, start_timeout: float = 60.0) -> None:
        self.config = config
        self.start_timeout = start_timeout
        self.notifier = ChangeNotifier()
        self._context = multiprocessing.get_context("spawn")  # no fork of a torch process
        # The number of the job that should run. No lock: one writer (this process, under
        # self._lock), and a worker killed while holding a shared lock would hang the app.
        self._wanted = self._context.Value("q", 0, lock=False)
        self._lock = threading.Lock()
        self._state = LiveState(steps=config.sim.control_steps)
        self._job: LiveJob | None = None
        self._next_job = 0
        self._frame_times: list[float] = []
        self._closing = threading.Event()
        self.restarts = 0
        self.cancelled = 0  # drives the worker stopped early because a newer job replaced them
        self.last_cancel: JobCancelled | None = None  # the job, trial and step it stopped at
        self._stopped = False
        self._designs = DesignSpace.from_config(config.design_space).valid_designs()
        self._rerun: set[int] = set()  # jobs already re-run after a crash
        self._spawn_failures = 0
        self._process: Any = None
        self._jobs: Any = None
        self._events: Any = None
        self._reader: threading.Thread | None = None

    # -- lifecycle -------------------------------------------------------------------
    def start(self) -> None:
        """Start the worker and wait until its simulator is built."""
        self._spawn()
        self._reader = threading.Thread(target=self._read_events, name="live-view", daemon=True)
        self._reader.start()

    def _spawn(self) -> None:
        with self._lock:  # submit() puts jobs under the same lock: never into a closed queue
            for old in (self._jobs, self._events):
                if old is not None:  # a dead worker's queues: nothing in them is needed
                    old.close()
            self._jobs = self._context.Queue()
            self._events = self._context.Queue()
            # Jobs are disposable (a dead worker's job is submitted again): never let a job
            # that no worker will read keep this process from exiting.
            self._jobs.cancel_join_thread()
        self._process = self._context.Process(
            target=worker_main,
            args=(self.config, self._jobs, self._events, self._wanted),
            name="designrl-live-view",
            daemon=True,
        )
        self._process.start()
        deadline = time.monotonic() + self.start_timeout
        while time.monotonic() < deadline:
            try:
                if isinstance(self._events.get(timeout=0.2), WorkerReady):
                    return
            except queue.Empty:
                if not self._process.is_alive():
                    break
        code = self._process.exitcode
        if self._process.is_alive():  # too slow to start: not left running beside the next
            self._process.kill()
            self._process.join(timeout=5)
        raise RuntimeError(f"the live-view simulator did not start (exit code {code})")

    @property
    def pid(self) -> int | None:
        return self._process.pid if self._process is not None else None

    def close(self) -> None:
        self._closing.set()
        self._wanted.value = -1  # the running drive stops at its next control step
        with contextlib.suppress(Exception):
            self._jobs.put(None)
        if self._process is not None:
            self._process.join(timeout=3)
            if self._process.is_alive():
                self._process.kill()
                self._process.join(timeout=3)
        if self._reader is not None:
            self._reader.join(timeout=3)

    # -- jobs ------------------------------------------------------------------------
    def submit(
        self, design: str | None, height_map: HeightMap, seed: int = 0, check: bool = False
    ) -> int:
        """Drive ``design`` on ``height_map`` (or with ``check`` simulate every design there),
        cancelling whatever runs now; returns the job.

        Numbered and queued under one lock, so jobs enter the queue in number order."""
        with self._lock:
            self._next_job += 1
            trials = self.config.sim.trials if check else self.config.explore.trials
            job = LiveJob(self._next_job, design, height_map, trials, seed, check)
            self._job = job
            self._stopped = False
            self._wanted.value = job.job
            self._frame_times.clear()
            self._update(
                job=job.job,
                design=design,
                state=STARTING,
                trial=0,
                step=0,
                distance=0.0,
                trials=(),
                frames=0,
                fps=0.0,
                message="",
                check=check,
                simulated={},
                progress=(0, len(self._designs) if check else 0),
            )
            self._jobs.put(job)
        return job.job

    def stop(self) -> None:
        """Cancel the running job and leave the worker idle."""
        with self._lock:
            self._job = None
            self._stopped = True  # what the stopped drive still sends is not shown
            self._wanted.value = 0
            if self._state.state in (STARTING, RUNNING):
                self._update(state=CANCELLED)

    @property
    def version(self) -> int:
        return self._state.version  # an int read: no lock needed to see whether it moved

    async def wait_for_change(self, version: int, timeout: float) -> None:
        """Return once the state's version differs from ``version``, or after ``timeout``."""
        await self.notifier.wait(lambda: self._state.version != version, timeout)

    def snapshot(self) -> LiveState:
        """A copy of the state, taken under the lock (its frame included)."""
        with self._lock:
            return replace(self._state)

    def _update(self, **changes: Any) -> None:
        """Apply changes under the lock (the caller holds it) and wake the streams."""
        for key, value in changes.items():
            setattr(self._state, key, value)
        self._state.version += 1
        self.notifier.notify()

    # -- the reader thread -----------------------------------------------------------
    def _read_events(self) -> None:
        while not self._closing.is_set():
            try:
                try:
                    event = self._events.get(timeout=0.5)
                except queue.Empty:
                    if not self._process.is_alive() and not self._closing.is_set():
                        self._restart()
                    continue
                except (EOFError, OSError):
                    if self._closing.is_set():
                        return
                    self._restart()
                    continue
                with self._lock:
                    self._apply(event)
            except Exception as error:  # a bug here must not silently freeze the live view
                log.exception("live view: reading the simulator's events failed")
                with self._lock:
                    self._update(state=ERROR, message=f"live view failed: {error}")
                time.sleep(1.0)

    def _apply(self, event: WorkerEvent) -> None:
        """Show one worker event, if it belongs to the job the page shows."""
        if isinstance(event, JobCancelled):  # counted whichever job it was
            self.cancelled += 1
            self.last_cancel = event
        if isinstance(event, WorkerReady) or event.job != self._state.job or self._stopped:
            return  # from a job that has been replaced or stopped
        match event:
            case JobStarted():
                self._update(state=RUNNING)
            case FrameRendered():
                now = time.time()
                recent = [t for t in self._frame_times if now - t < 1.0]
                self._frame_times = [*recent, event.sent_at]
                self._update(
                    trial=event.trial,
                    step=event.step + 1,
                    distance=float(event.distance),
                    frame=event.jpeg,
                    frames=self._state.frames + 1,
                    fps=float(len(self._frame_times)),
                )
            case TrialFinished():
                finished = DrivenTrial(event.distance, event.failure)
                self._update(trials=(*self._state.trials, finished))
            case DesignSimulated():
                simulated = {**self._state.simulated, event.design: event.figures}
                self._update(simulated=simulated, progress=(event.done, event.total))
            case JobDone():
                self._update(state=DONE)
            case JobCancelled():
                self._update(state=CANCELLED)
            case JobFailed():
                self._update(state=ERROR, message=event.message)

    def _restart(self) -> None:
        """The worker died (killed, or PyBullet crashed): start another and re-run the drive
        it was on, once; a drive that kills the simulator twice is reported, not retried."""
        if self._closing.is_set():
            return  # the app is stopping: no new simulator
        code = self._process.exitcode
        log.warning("live-view simulator exited with code %s; starting another", code)
        self.restarts += 1
        with self._lock:  # the drive that was running when the worker died, if any
            active = self._state.state in (STARTING, RUNNING)
            crashed = self._job if active else None
        try:
            self._spawn()
        except RuntimeError as error:
            self._spawn_failures += 1
            with self._lock:
                self._update(state=ERROR, message=str(error))
            time.sleep(min(30.0, 2.0**self._spawn_failures))  # back off; try again later
            return
        self._spawn_failures = 0
        with self._lock:
            job = self._job
            if job is None or self._state.state not in (STARTING, RUNNING):
                return  # nothing is driving: nothing to run
            if job is not crashed:
                # A newer job came while the worker was down: it runs now (a copy already
                # in the new queue is not driven twice).
                self._jobs.put(job)
                return
            if job.job in self._rerun:
                self._update(
                    state=ERROR,
                    message=f"the simulator stopped twice on this drive (exit code {code})",
                )
                return
            self._rerun.add(job.job)
            message = f"the simulator stopped (exit code {code}) and was restarted"
            self._update(state=STARTING, message=message, frames=0, trials=(), simulated={})
            self._jobs.put(job)
