"""``designrl urdf [DIR]``: the URDF of every valid design (the checked-in ``urdf/``)."""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path

from designrl.config.loading import load_config
from designrl.sim.factory import make_design_space
from designrl.sim.robot import write_urdfs


def run(argv: Sequence[str]) -> int:
    directory = Path(argv[0]) if argv and "=" not in argv[0] else Path("urdf")
    config = load_config([a for a in argv if "=" in a])
    for path in write_urdfs(make_design_space(config), config.robot, directory):
        print(path)
    return 0
