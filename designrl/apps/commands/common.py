"""What several commands share: checks of trials and output paths, the terrain."""

from __future__ import annotations

import os
import sys
from pathlib import Path

from designrl.config.schema import AppConfig, TerrainConfig
from designrl.errors import UsageError
from designrl.sim.terrain import HeightMap, make_height_map

MAX_TRIALS = 1000


def checked_trials(config: AppConfig) -> int:
    """Trials per design for a command, refused outside 1..1000."""
    trials = config.trials_per_design()
    if not 1 <= trials <= MAX_TRIALS:
        raise UsageError(f"trials={trials}: must be between 1 and {MAX_TRIALS}")
    return int(trials)


def check_writable(path_text: str, key: str, suffix: str) -> None:
    """Refuse an output path before any work is done, not after."""
    path = Path(path_text)
    if path.suffix.lower() != suffix:
        raise UsageError(f"{key}={path_text!r}: must end in {suffix}")
    folder = path.parent
    while not folder.exists() and folder != folder.parent:
        folder = folder.parent
    if not folder.is_dir() or not os.access(folder, os.W_OK) or path.is_dir():
        raise UsageError(
            f"{key}={path_text!r}: cannot write there ({folder} is not a writable folder)"
        )


def load_terrain(config: TerrainConfig) -> HeightMap:
    """The command's terrain; what was done to a scan or an elevation model to make it a
    course (gridding, holes filled, the shift to the start) goes to stderr, one line."""
    return make_height_map(config, report=lambda line: print(f"designrl: {line}", file=sys.stderr))
