"""Where the machine's CPU time goes during a measurement: this process (the learner), the
rollout actors, Ray's own processes, and everything else. Read from Linux's /proc."""

from __future__ import annotations

import os
from pathlib import Path

PROC = Path("/proc")
ROLES = ("learner", "actors", "ray", "other")


def _role(pid: int, command: str) -> str:
    if pid == os.getpid():
        return "learner"
    if command.startswith("ray::_Actor"):
        return "actors"
    if "ray" in command:  # raylet, gcs_server, the dashboard and runtime-env agents, ...
        return "ray"
    return "other"


def cpu_seconds_by_role() -> dict[int, tuple[str, float]]:
    """Per process: its role and the CPU seconds (user + system) it has used so far."""
    tick = os.sysconf("SC_CLK_TCK")
    found: dict[int, tuple[str, float]] = {}
    if not PROC.is_dir():
        return found
    for entry in PROC.iterdir():
        if not entry.name.isdigit():
            continue
        try:
            stat = (entry / "stat").read_text()
            command = (entry / "cmdline").read_bytes().replace(b"\0", b" ").decode(errors="replace")
        except OSError:
            continue  # the process ended while we looked
        fields = stat[stat.rindex(")") + 2 :].split()
        seconds = (int(fields[11]) + int(fields[12])) / tick
        found[int(entry.name)] = (_role(int(entry.name), command), seconds)
    return found


def cores_by_role(
    before: dict[int, tuple[str, float]], after: dict[int, tuple[str, float]], seconds: float
) -> dict[str, float]:
    """Average cores each role used between two ``cpu_seconds_by_role`` snapshots."""
    used = dict.fromkeys(ROLES, 0.0)
    for pid, (role, total) in after.items():
        used[role] += total - before.get(pid, (role, 0.0))[1]
    return {role: round(value / max(seconds, 1e-9), 3) for role, value in used.items()}
