"""SIGTERM (a batch scheduler preempting the job, ``kill``) stops training at the next result
instead of aborting the process.

Ray's driver installs a fatal-signal handler that aborts on SIGTERM (exit 134, no final
checkpoint, the MLflow run left RUNNING). While a training loop runs, the first SIGTERM
asks the trainer to stop: no new episode, the ones out on the pool left pending for the
resume (the signal reached the actors' process group too), a final checkpoint. Outside the
loop, or on a second signal, it interrupts like Ctrl-C, and the run ends KILLED from its
last periodic checkpoint.
"""

from __future__ import annotations

import contextlib
import signal
import threading
from collections.abc import Iterator
from types import FrameType

from designrl.rl.trainer import Trainer


class TermSignal:
    """What a SIGTERM does now: stop ``trainer`` gracefully, if one is in its loop."""

    def __init__(self) -> None:
        self.trainer: Trainer | None = None
        self.received = False

    def handle(self, signum: int, frame: FrameType | None) -> None:
        trainer = self.trainer
        if self.received or trainer is None or not trainer.in_loop:
            raise KeyboardInterrupt
        self.received = True
        trainer.request_stop()


@contextlib.contextmanager
def stopping_on_sigterm() -> Iterator[TermSignal]:
    """Handle SIGTERM with a ``TermSignal`` for the block (only in the main thread, where
    Python runs signal handlers: a sweep's parallel jobs keep the process's handler)."""
    term = TermSignal()
    if threading.current_thread() is not threading.main_thread():
        yield term
        return
    previous = signal.getsignal(signal.SIGTERM)
    signal.signal(signal.SIGTERM, term.handle)
    try:
        yield term
    finally:
        # A handler installed outside Python (Ray's) cannot be put back: the default then.
        signal.signal(signal.SIGTERM, previous if previous is not None else signal.SIG_DFL)
