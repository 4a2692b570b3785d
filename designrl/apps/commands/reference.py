"""``designrl reference checkpoint=PATH [train_command='...']``: ship a training checkpoint's
network as the package's reference network of its design space, with its provenance."""

from __future__ import annotations

import json
import time
from collections.abc import Sequence
from pathlib import Path

from designrl.config.loading import load_config
from designrl.config.schema import LoggerName
from designrl.errors import UsageError
from designrl.rl.checkpoint import check_training_checkpoint, load_checkpoint
from designrl.runtime.tracking import git_commit, run_git_commit
from designrl.select.reference import export_network, reference_path

COMMAND_KEY = "train_command="


def run(overrides: Sequence[str]) -> int:
    command = [o for o in overrides if o.startswith(COMMAND_KEY)]
    config = load_config([o for o in overrides if not o.startswith(COMMAND_KEY)])
    if not config.checkpoint:
        raise UsageError("checkpoint=None: give a training checkpoint file")
    # The file rules (a regular file under the size limit, a designrl checkpoint) and the
    # training checkpoint's layout, each refused in one line before anything is written.
    payload = load_checkpoint(Path(config.checkpoint))
    check_training_checkpoint(payload, f"checkpoint {config.checkpoint}")
    training_commit = "unknown"
    if payload.get("run_id") and config.logger.name is LoggerName.mlflow:
        training_commit = run_git_commit(config.logger, str(payload["run_id"]))
    provenance = {
        "train_command": command[0].split("=", 1)[1] if command else "designrl train",
        "training_commit": training_commit,
        "export_commit": git_commit(),
        "exported": time.strftime("%Y-%m-%d %H:%M:%S %Z"),
        "episodes": int(payload["counters"]["completed"]),
        "training_run_id": payload.get("run_id"),
        "config": json.loads(payload["config"]),
    }
    destination = reference_path(str(payload["design_space"]["name"]))
    destination.parent.mkdir(exist_ok=True)
    path = export_network(Path(config.checkpoint), destination, provenance)
    print(f"reference checkpoint written to {path} ({path.stat().st_size / 1e6:.2f} MB)")
    return 0
