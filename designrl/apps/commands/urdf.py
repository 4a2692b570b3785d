"""``designrl urdf [DIR] [key=value ...]``: the URDF of every valid design of the configured
space (by default the paper's 12, into the checked-in ``urdf/``)."""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path

from designrl.config.loading import load_config
from designrl.errors import UsageError
from designrl.sim.factory import make_design_space
from designrl.sim.robot import write_urdfs


def run(argv: Sequence[str]) -> int:
    folders = [a for a in argv if "=" not in a]
    if len(folders) > 1:
        raise UsageError(f"designrl urdf: one folder, got {len(folders)}: {' '.join(folders)}")
    directory = Path(folders[0]) if folders else Path("urdf")
    config = load_config([a for a in argv if "=" in a])
    for path in write_urdfs(make_design_space(config), config.robot, directory):
        print(path)
    return 0
