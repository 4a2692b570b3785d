"""The reference checkpoint shipped with the package: a small network-only checkpoint from a
run of the default experiment, used when ``select`` gets no ``checkpoint``. Its provenance
(command, commit, config, training figures) sits beside it in ``provenance.json``."""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

from designrl.errors import UsageError
from designrl.rl.checkpoint import load_checkpoint, save_checkpoint

REFERENCE_DIR = Path(__file__).resolve().parent / "reference_network"


def reference_checkpoint() -> Path:
    path = REFERENCE_DIR / "q_network.pt"
    if not path.is_file():
        raise UsageError(
            f"no checkpoint given and the reference checkpoint {path} is missing; pass "
            "checkpoint=<file or MLflow run id>"
        )
    return path


def export_network(
    training_checkpoint: Path, destination: Path, provenance: dict[str, Any]
) -> Path:
    """Write a network-only checkpoint (no replay, no optimizer) with its provenance."""
    payload = load_checkpoint(training_checkpoint)
    small = {
        "config": payload["config"],
        "design_space": payload["design_space"],
        "observation": payload["observation"],
        "network": payload["learner"]["online"],
        "episodes": int(payload["counters"]["completed"]),
        "run_id": payload.get("run_id") or "",
        **({"uncertainty": payload["uncertainty"]} if "uncertainty" in payload else {}),
    }
    save_checkpoint(small, destination)
    (destination.parent / "provenance.json").write_text(json.dumps(provenance, indent=2) + "\n")
    return destination
