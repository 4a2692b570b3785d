"""Keeping stdout for the JSON of commands that run Ray."""

from __future__ import annotations

import contextlib
import sys
from collections.abc import Iterator

from designrl.runtime.ray_pool import disconnect


@contextlib.contextmanager
def stdout_for_json_only() -> Iterator[None]:
    """While the work runs, anything printed to stdout goes to stderr: Ray prints its
    worker-death notices to stdout from a thread of its own. Ray is left before the JSON
    is printed, so nothing can follow it."""
    with contextlib.redirect_stdout(sys.stderr):
        try:
            yield
        finally:
            disconnect()
