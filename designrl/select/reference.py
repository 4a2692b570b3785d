"""The reference checkpoints shipped with the package: small network-only checkpoints, one
per design space that has one, used when a command gets no ``checkpoint``. The default
space's (``symmetric``, from a run of the default experiment) is ``reference_network/
q_network.pt``; another space's is ``reference_network/<space name>/q_network.pt``. Each
one's provenance (command, commit, config, training figures) sits beside it in
``provenance.json``."""

from __future__ import annotations

import json
import re
from pathlib import Path
from typing import Any

from designrl.config.schema import AppConfig, DesignSpaceConfig
from designrl.errors import UsageError
from designrl.rl.checkpoint import entry, load_checkpoint, save_checkpoint, trained_weights_key

REFERENCE_DIR = Path(__file__).resolve().parent / "reference_network"
NETWORK_FILE = "q_network.pt"
SPACE_NAME = re.compile(r"[A-Za-z0-9_-]{1,64}")
# The space whose reference sits at the top of REFERENCE_DIR: the default config's.
DEFAULT_SPACE = DesignSpaceConfig().name


def reference_path(space: str) -> Path:
    """Where the reference network of the design space named ``space`` is (or would be).
    The name becomes a folder, so it is one plain word: never a path."""
    if not SPACE_NAME.fullmatch(space):
        raise UsageError(
            f"design_space.name={space[:80]!r}: a space with a reference network is named "
            "by letters, digits, '_' and '-' only"
        )
    folder = REFERENCE_DIR if space == DEFAULT_SPACE else REFERENCE_DIR / space
    return folder / NETWORK_FILE


def shipped_references() -> list[str]:
    """The design spaces that have a reference network in the package."""
    others = sorted(p.parent.name for p in REFERENCE_DIR.glob(f"*/{NETWORK_FILE}"))
    return ([DEFAULT_SPACE] if reference_path(DEFAULT_SPACE).is_file() else []) + others


def reference_checkpoint(space: str = DEFAULT_SPACE) -> Path:
    """The reference network of the design space named ``space``, refused in one line when
    none ships."""
    path = reference_path(space)
    if not path.is_file():
        shipped = ", ".join(shipped_references()) or "none"
        raise UsageError(
            f"design_space={space}: no checkpoint given and no reference network ships for "
            f"this design space (reference networks: {shipped}; expected {path}); pass "
            "checkpoint=<file or MLflow run id>"
        )
    return path


def checkpoint_or_reference(config: AppConfig) -> str:
    """The configured checkpoint, or without one the reference network of its design space."""
    return config.checkpoint or str(reference_checkpoint(config.design_space.name))


def export_network(
    training_checkpoint: Path, destination: Path, provenance: dict[str, Any]
) -> Path:
    """Write a network-only checkpoint (no replay, no optimizer) with its provenance."""
    payload = load_checkpoint(training_checkpoint)
    small = {
        "config": payload["config"],
        "design_space": payload["design_space"],
        "observation": payload["observation"],
        "network": entry(payload, trained_weights_key(payload), dict, str(training_checkpoint)),
        "episodes": int(payload["counters"]["completed"]),
        "run_id": payload.get("run_id") or "",
        **({"uncertainty": payload["uncertainty"]} if "uncertainty" in payload else {}),
    }
    save_checkpoint(small, destination)
    (destination.parent / "provenance.json").write_text(json.dumps(provenance, indent=2) + "\n")
    return destination
