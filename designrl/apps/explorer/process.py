"""``designrl explore`` as a child process, as a user runs it: for the benchmark and tests."""

from __future__ import annotations

import subprocess
import sys
import threading
from pathlib import Path
from typing import IO, Any


def start_explorer(
    args: list[str],
    cwd: Path | None = None,
    env: dict[str, str] | None = None,
    stderr: IO[Any] | int | None = None,
    timeout: float = 120,
) -> tuple[subprocess.Popen[str], str | None]:
    """Start ``designrl explore explore.port=0 ARGS`` in its own process group; returns the
    process and the URL it printed, or None (and the process ended) if it printed none
    within ``timeout`` seconds."""
    process = subprocess.Popen(
        [sys.executable, "-m", "designrl", "explore", "explore.port=0", *args],
        cwd=cwd,
        env=env,
        stdout=subprocess.PIPE,
        stderr=stderr,
        text=True,
        start_new_session=True,
    )
    assert process.stdout is not None
    # The first line is the URL, printed once the app listens; a hung start is killed.
    watchdog = threading.Timer(timeout, process.kill)
    watchdog.start()
    line = process.stdout.readline()
    watchdog.cancel()
    if "http://" not in line:
        process.kill()
        process.wait(timeout=30)
        return process, None
    return process, "http://" + line.split("http://", 1)[1].split()[0]
