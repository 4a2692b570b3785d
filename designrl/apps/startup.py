"""Start-up a person can watch: one line per stage on stdout, with the seconds since the
process started, so the time before the first episode is never silent. Errors stay one line
on stderr; these lines are the run's log, not its diagnostics."""

from __future__ import annotations

import os
import re
import sys
import time
from pathlib import Path

_LOADED = time.monotonic()


def process_age() -> float:
    """Seconds since this process started (from /proc on Linux; elsewhere since this module
    was imported, which misses the interpreter's own start)."""
    try:
        fields = Path("/proc/self/stat").read_text().rsplit(")", 1)[1].split()
        started = int(fields[19]) / os.sysconf("SC_CLK_TCK")  # field 22: start, since boot
        uptime = float(Path("/proc/uptime").read_text().split()[0])
        return max(uptime - started, 0.0)
    except (OSError, ValueError, IndexError):
        return time.monotonic() - _LOADED


_STAGE_LINE = re.compile(r"^designrl: \[\s*([0-9.]+) s\] (.*)$")


class StageLog:
    """``stage("Ray: ...")`` prints ``designrl: [  2.9 s] Ray: ...``; silent when disabled."""

    def __init__(self, enabled: bool = True) -> None:
        self.enabled = enabled

    def __call__(self, message: str) -> None:
        if self.enabled:
            print(f"designrl: [{process_age():5.1f} s] {message}", file=sys.stdout, flush=True)


def parse_stage_lines(output: str) -> list[tuple[float, str]]:
    """(seconds, message) of every stage line in a command's output, in order."""
    return [
        (float(m.group(1)), m.group(2))
        for m in map(_STAGE_LINE.match, output.splitlines())
        if m is not None
    ]
