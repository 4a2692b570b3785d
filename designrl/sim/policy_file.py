"""A learned controller on disk: one small JSON file (no pickle, nothing executed), holding
the policy's shape, its parameters, the scripted gait it corrects, and where it came from.

Its SHA-256 names it: the simulation cache and every DQN checkpoint record it, so results
of one policy are never taken for another's.
"""

from __future__ import annotations

import dataclasses
import hashlib
import json
import math
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from designrl.config.schema import ControllerConfig
from designrl.config.validation import field_problems
from designrl.errors import UsageError
from designrl.sim.modular_policy import PolicyShape

FORMAT = "designrl-controller"
VERSION = 1
MAX_POLICY_BYTES = 4 << 20
MAX_HIDDEN = 256
# The scripted gait's constants a policy file carries (``ControllerConfig`` minus what
# names the controller rather than shapes the gait).
_NOT_GAIT = ("name", "checkpoint", "factory", "options")


@dataclass(frozen=True)
class PolicyFile:
    """A policy as read from (or to be written to) its file."""

    shape: PolicyShape
    parameters: np.ndarray
    base: ControllerConfig
    provenance: dict[str, Any]
    sha256: str = ""


def gait_constants(config: ControllerConfig) -> dict[str, float]:
    return {key: value for key, value in dataclasses.asdict(config).items() if key not in _NOT_GAIT}


def encode_policy(policy: PolicyFile) -> bytes:
    """The file's bytes: the same policy always gives the same bytes (and hash)."""
    document = {
        "format": FORMAT,
        "version": VERSION,
        "hidden": policy.shape.hidden,
        "gait": gait_constants(policy.base),
        # repr of a float reads back to the same float: the file is exact.
        "parameters": [float(p) for p in policy.parameters],
        "provenance": policy.provenance,
    }
    return (json.dumps(document, indent=1, sort_keys=True) + "\n").encode()


def write_policy(policy: PolicyFile, path: Path) -> str:
    """Write atomically (a reader never sees half a file); returns the file's SHA-256."""
    data = encode_policy(policy)
    path.parent.mkdir(parents=True, exist_ok=True)
    partial = path.with_name(path.name + ".partial")
    partial.write_bytes(data)
    partial.replace(path)
    return hashlib.sha256(data).hexdigest()


def _refuse(path: Path, problem: str) -> UsageError:
    return UsageError(f"controller.checkpoint={str(path)!r}: {problem}")


def read_policy(path: Path) -> PolicyFile:
    """Read and check a policy file; anything wrong is one line naming the file and key."""
    if not path.is_file():
        raise _refuse(path, "no such policy file")
    if path.stat().st_size > MAX_POLICY_BYTES:
        raise _refuse(path, f"is over {MAX_POLICY_BYTES >> 20} MB; a policy file is a few kB")
    data = path.read_bytes()
    try:
        document = json.loads(data)
    except (UnicodeDecodeError, json.JSONDecodeError) as error:
        raise _refuse(path, f"is not a policy file (not JSON: {error})") from None
    if not isinstance(document, dict) or document.get("format") != FORMAT:
        raise _refuse(path, f'is not a policy file (no "format": {FORMAT!r})')
    if document.get("version") != VERSION:
        raise _refuse(path, f"version {document.get('version')!r}; this designrl reads {VERSION}")
    hidden = document.get("hidden")
    if type(hidden) is not int or not 0 <= hidden <= MAX_HIDDEN:
        raise _refuse(path, f"hidden={hidden!r}: must be an integer in 0..{MAX_HIDDEN}")
    shape = PolicyShape(hidden)
    values = document.get("parameters")
    if not isinstance(values, list) or not all(
        type(v) in (int, float) and math.isfinite(v) for v in values
    ):
        raise _refuse(path, "parameters: must be a list of finite numbers")
    if len(values) != shape.size:
        raise _refuse(
            path,
            f"parameters: {len(values)} numbers; a policy with hidden={hidden} has {shape.size}",
        )
    gait = document.get("gait")
    known = {f.name for f in dataclasses.fields(ControllerConfig)} - set(_NOT_GAIT)
    if not isinstance(gait, dict) or set(gait) != known:
        raise _refuse(path, f"gait: must hold exactly {sorted(known)}")
    if not all(type(v) in (int, float) for v in gait.values()):
        raise _refuse(path, "gait: every constant must be a number")
    constants: dict[str, Any] = {k: float(v) for k, v in gait.items()}
    base = dataclasses.replace(ControllerConfig(name="learned"), **constants)
    for problem in field_problems(base, "gait."):
        raise _refuse(path, problem)
    provenance = document.get("provenance", {})
    if not isinstance(provenance, dict):
        raise _refuse(path, "provenance: must be an object")
    return PolicyFile(
        shape, np.array(values, dtype=float), base, provenance, hashlib.sha256(data).hexdigest()
    )
