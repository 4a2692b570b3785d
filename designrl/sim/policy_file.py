"""A learned controller on disk: one small JSON file (no pickle, nothing executed), holding
the policy's shape, its parameters, the scripted gait it corrects, and where it came from.

The SHA-256 of its shape, gait and parameters names it: the simulation cache and every DQN
checkpoint record it, so results of one policy are never taken for another's.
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

from designrl.config.schema import CONTROLLER_CHOICE_KEYS, ControllerConfig
from designrl.config.validation import field_problems
from designrl.errors import UsageError
from designrl.sim.modular_policy import PolicyShape

FORMAT = "designrl-controller"
VERSION = 1
MAX_POLICY_BYTES = 4 << 20
MAX_HIDDEN = 256
# The scripted gait's constants a policy file carries (``ControllerConfig`` minus what
# names the controller rather than shapes the gait).
_NOT_GAIT = ("name", *CONTROLLER_CHOICE_KEYS)
# Beyond this a JSON integer is no parameter (and past 4300 digits Python refuses it).
LARGEST_NUMBER = 1e300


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
    """Write atomically (a reader never sees half a file); returns the policy's digest."""
    data = encode_policy(policy)
    path.parent.mkdir(parents=True, exist_ok=True)
    partial = path.with_name(path.name + ".partial")
    partial.write_bytes(data)
    partial.replace(path)
    return policy_digest(policy.shape, policy.base, policy.parameters)


def _refuse(path: Path, problem: str) -> UsageError:
    return UsageError(f"controller.checkpoint={str(path)!r}: {problem}")


def is_number(value: Any) -> bool:
    """A finite JSON number of sane size (``bool`` is not one)."""
    if type(value) is int:
        return abs(value) < LARGEST_NUMBER
    return type(value) is float and math.isfinite(value)


def read_json_document(path: Path, max_bytes: int, what: str) -> Any:
    """A JSON file's content, or ``ValueError`` with a one-line reason (unreadable, too
    large, not JSON, nested too deep, an integer of too many digits)."""
    try:
        if not path.is_file():
            raise ValueError(f"no such {what}")
        if path.stat().st_size > max_bytes:
            raise ValueError(f"is over {max_bytes >> 20} MB; not a {what}")
        data = path.read_bytes()
    except OSError as error:
        raise ValueError(f"cannot be read ({error.strerror})") from None
    try:
        return json.loads(data)
    except (UnicodeDecodeError, json.JSONDecodeError) as error:
        raise ValueError(f"is not a {what} (not JSON: {error})") from None
    except (ValueError, RecursionError) as error:
        raise ValueError(f"is not a {what} ({type(error).__name__})") from None


def read_policy(path: Path) -> PolicyFile:
    """Read and check a policy file; anything wrong is one line naming the file and key."""
    try:
        document = read_json_document(path, MAX_POLICY_BYTES, "policy file")
    except ValueError as error:
        raise _refuse(path, str(error)) from None
    if not isinstance(document, dict) or document.get("format") != FORMAT:
        raise _refuse(path, f'is not a policy file (no "format": {FORMAT!r})')
    version = document.get("version")
    if type(version) is not int or version != VERSION:
        raise _refuse(path, f"version {str(version)[:20]}; this designrl reads {VERSION}")
    hidden = document.get("hidden")
    if type(hidden) is not int or not 0 <= hidden <= MAX_HIDDEN:
        raise _refuse(path, f"hidden={hidden!r}: must be an integer in 0..{MAX_HIDDEN}")
    shape = PolicyShape(hidden)
    values = document.get("parameters")
    if not isinstance(values, list) or not all(is_number(v) for v in values):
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
    if not all(is_number(v) for v in gait.values()):
        raise _refuse(path, "gait: every constant must be a number")
    constants: dict[str, Any] = {k: float(v) for k, v in gait.items()}
    base = dataclasses.replace(ControllerConfig(name="learned"), **constants)
    for problem in field_problems(base, "gait."):
        raise _refuse(path, problem)
    provenance = document.get("provenance", {})
    if not isinstance(provenance, dict):
        raise _refuse(path, "provenance: must be an object")
    parameters = np.array(values, dtype=float)
    return PolicyFile(shape, parameters, base, provenance, policy_digest(shape, base, parameters))


def policy_digest(shape: PolicyShape, base: ControllerConfig, parameters: np.ndarray) -> str:
    """What names a policy: its shape, gait and parameters (SHA-256), not its provenance,
    so the same policy resumed or copied keeps its name."""
    canonical = {
        "hidden": shape.hidden,
        "gait": gait_constants(base),
        "parameters": [float(p) for p in parameters],
    }
    return hashlib.sha256(json.dumps(canonical, sort_keys=True).encode()).hexdigest()
