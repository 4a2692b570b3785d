"""The live view's worker process: it owns a headless PyBullet simulator, takes the job the
app wants now, drives it rendering every control step (TinyRenderer, JPEG), paced to
``speed`` x real time, and reports through typed messages (``messages``). It checks the
wanted job number after every control step, so a newer slider position cancels a stale
drive within one step; it exits when told to and when the app process is gone.
"""

from __future__ import annotations

import contextlib
import multiprocessing
import queue
import signal
import time
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

from designrl.apps.explorer.images import jpeg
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
from designrl.config.schema import AppConfig
from designrl.errors import first_line
from designrl.sim.factory import make_design_space, make_simulator
from designrl.sim.render import camera_frame, colorize
from designrl.sim.simulator import Simulator
from designrl.sim.terrain import HeightMap


@dataclass(frozen=True)
class LiveJob:
    """Drive ``design`` on ``height_map`` for ``trials`` trials (seeds seed, seed+1, ...);
    or, with ``check``, simulate every valid design (``trials`` trials each, seed ``seed``,
    as ``designrl rank`` does) to check the network's ranking."""

    job: int
    design: str | None
    height_map: HeightMap
    trials: int
    seed: int
    check: bool = False


class _StaleJobError(Exception):
    """Raised inside the simulator's step callback when a newer job has been asked for."""


class Pacer:
    """Holds a drive to ``speed`` x real time: one control step per ``period`` seconds.

    Behind schedule it does not wait (frames go out as fast as they render). It sleeps in
    short slices and asks ``should_stop`` between them, so even at a slow playback speed a
    cancel is seen within about 20 ms.
    """

    SLICE_S = 0.02

    def __init__(self, period: float) -> None:
        self.period = period
        self.clock = time.perf_counter()

    def restart(self) -> None:
        self.clock = time.perf_counter()

    def wait(self, step: int, should_stop: Callable[[], bool]) -> bool:
        """Wait until step ``step`` is due; returns False (at once) if told to stop."""
        due = self.clock + (step + 1) * self.period
        while True:
            if should_stop():
                return False
            delay = due - time.perf_counter()
            if delay <= 0:
                return True
            time.sleep(min(delay, self.SLICE_S))


# -- the worker process --------------------------------------------------------------------
@dataclass(frozen=True)
class _WorkerLink:
    """The worker's side of the app: where its events go, the number of the job the app
    wants now, and the app process itself (to notice it is gone)."""

    events: multiprocessing.Queue[WorkerEvent]
    wanted: Any  # a shared int
    parent: Any  # multiprocessing.parent_process()

    def app_gone(self) -> bool:
        return self.parent is not None and not self.parent.is_alive()

    def stale(self, job: LiveJob) -> bool:
        """A newer job is wanted, or the app is gone (killed, it could not say so)."""
        return bool(self.wanted.value != job.job) or self.app_gone()


def worker_main(
    config: AppConfig,
    jobs: multiprocessing.Queue[LiveJob | None],
    events: multiprocessing.Queue[WorkerEvent],
    wanted: Any,
) -> None:
    """Runs in the spawned process: take the wanted job, drive it, send frames and results.

    It exits when told to (``None``) and also when the app is gone: a parent killed by a
    signal never says so, and an orphaned simulator would run on for ever.
    """
    # Ctrl-C in a terminal reaches the whole process group; the app stops this worker.
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    events.cancel_join_thread()  # frames nobody reads any more must not block the exit
    link = _WorkerLink(events, wanted, multiprocessing.parent_process())
    space = make_design_space(config)
    driven = 0  # the last job driven: a job queued twice is not driven twice
    with make_simulator(config, space) as simulator:
        events.put(WorkerReady())
        while not link.app_gone():
            try:
                queued = [jobs.get(timeout=1.0)]
            except queue.Empty:
                continue
            with contextlib.suppress(queue.Empty):
                while True:
                    queued.append(jobs.get_nowait())
            if None in queued:
                return
            # Only the job the app wants now is driven; the others were replaced.
            for job in queued:
                if job is not None and job.job == wanted.value and job.job > driven:
                    driven = job.job
                    _run_safely(simulator, config, job, link)
                    break


def _run_safely(simulator: Simulator, config: AppConfig, job: LiveJob, link: _WorkerLink) -> None:
    """A job that fails (a design PyBullet cannot load, a terrain too big) is reported as
    that job's error; the worker stays up for the next one."""
    try:
        if job.check:
            _check(simulator, job, link)
        else:
            _drive(simulator, config, job, link)
    except Exception as error:
        link.events.put(JobFailed(job.job, f"the simulation failed: {first_line(error)}"))


def _drive(simulator: Simulator, config: AppConfig, job: LiveJob, link: _WorkerLink) -> None:
    """Drive the job's trials, one rendered JPEG frame per control step, until done or
    stale."""
    width, height = config.explore.frame_size
    pacer = Pacer(config.sim.control_dt / config.explore.speed)
    design = simulator.space.parse(job.design or "")

    def stale() -> bool:
        return link.stale(job)

    link.events.put(JobStarted(job.job))
    for trial in range(job.trials):

        def on_step(body: int, step: int, distance: float, trial: int = trial) -> None:
            if stale():
                raise _StaleJobError(step)
            if step == 0:
                colorize(simulator, body)
                pacer.restart()  # the clock starts when the robot does, not at the build
            frame = jpeg(camera_frame(simulator, body, width, height))
            if not pacer.wait(step, stale):
                raise _StaleJobError(step)
            link.events.put(FrameRendered(job.job, trial, step, distance, frame, time.time()))

        try:
            result = simulator.simulate(design, job.height_map, 1, job.seed + trial, on_step)
        except _StaleJobError as stop:
            link.events.put(JobCancelled(job.job, trial, stop.args[0]))
            return
        outcome = result.trials[0]
        link.events.put(TrialFinished(job.job, trial, outcome.distance, outcome.failure))
    link.events.put(JobDone(job.job))


def _check(simulator: Simulator, job: LiveJob, link: _WorkerLink) -> None:
    """Simulate every valid design on the job's terrain, unrendered, sending each result."""

    def on_step(body: int, step: int, distance: float) -> None:
        if link.stale(job):
            raise _StaleJobError(step)

    designs = simulator.space.valid_designs()
    link.events.put(JobStarted(job.job))
    for index, design in enumerate(designs):
        try:
            result = simulator.simulate(design, job.height_map, job.trials, job.seed, on_step)
        except _StaleJobError as stop:
            link.events.put(JobCancelled(job.job, index, stop.args[0]))
            return
        figures = DesignFigures(result.mean, result.min, result.max)
        link.events.put(DesignSimulated(job.job, str(design), figures, index + 1, len(designs)))
    link.events.put(JobDone(job.job))
