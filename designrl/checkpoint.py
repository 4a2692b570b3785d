"""Checkpoints: written atomically, read without executing anything.

A checkpoint is a ``torch.save`` file of tensors, numbers, strings, lists and dicts only
(numpy arrays become tensors), so it loads with ``torch.load(weights_only=True)``: a file
carrying a pickled object is refused instead of run.
"""

from __future__ import annotations

import os
import pickle
import tempfile
import zipfile
from pathlib import Path
from typing import Any

import numpy as np
import torch

from designrl.errors import UsageError

FORMAT = "designrl/checkpoint/1"


def to_safe(value: Any) -> Any:
    """Numpy arrays -> tensors, recursively, so the whole tree is weights-only loadable."""
    if isinstance(value, np.ndarray):
        return torch.from_numpy(np.ascontiguousarray(value))
    if isinstance(value, np.generic):
        return value.item()
    if isinstance(value, dict):
        return {k: to_safe(v) for k, v in value.items()}
    if isinstance(value, list | tuple):
        return [to_safe(v) for v in value]
    return value


def save_checkpoint(payload: dict[str, Any], path: Path) -> None:
    """Write to a temporary file in the same folder, then rename: never half a checkpoint."""
    path.parent.mkdir(parents=True, exist_ok=True)
    handle, temporary = tempfile.mkstemp(prefix=f".{path.name}.", dir=path.parent)
    os.close(handle)
    try:
        torch.save(to_safe({"format": FORMAT, **payload}), temporary)
        os.replace(temporary, path)
    finally:
        if os.path.exists(temporary):
            os.unlink(temporary)


def load_checkpoint(path: Path) -> dict[str, Any]:
    """Load a checkpoint or raise ``UsageError`` saying what is wrong with the file."""
    if not path.is_file():
        raise UsageError(f"checkpoint {path}: no such file")
    try:
        payload = torch.load(path, map_location="cpu", weights_only=True)
    except pickle.UnpicklingError as error:
        first = str(error).splitlines()[0] if str(error) else "unsafe content"
        raise UsageError(
            f"checkpoint {path}: refused, it holds more than plain data ({first})"
        ) from None
    except (RuntimeError, EOFError, zipfile.BadZipFile, OSError, ValueError) as error:
        raise UsageError(f"checkpoint {path}: unreadable or truncated ({error})") from None
    if not isinstance(payload, dict) or payload.get("format") != FORMAT:
        found = payload.get("format") if isinstance(payload, dict) else type(payload).__name__
        raise UsageError(f"checkpoint {path}: format {found!r}, expected {FORMAT!r}")
    return payload
