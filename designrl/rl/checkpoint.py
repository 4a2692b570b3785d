"""Checkpoints: written atomically, read without executing anything.

A checkpoint is a ``torch.save`` file of tensors, numbers, strings, lists and dicts only
(numpy arrays become tensors), so it loads with ``torch.load(weights_only=True)``: a file
carrying a pickled object is refused instead of run.
"""

from __future__ import annotations

import pickle
import warnings
import zipfile
from pathlib import Path
from typing import Any

import numpy as np
import torch

from designrl.errors import UsageError
from designrl.runtime.files import atomic_write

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
    """Written to a temporary file, then renamed: never half a checkpoint."""
    with atomic_write(path) as temporary:
        torch.save(to_safe({"format": FORMAT, **payload}), temporary)


def load_checkpoint(path: Path) -> dict[str, Any]:
    """Load a checkpoint or raise ``UsageError`` saying what is wrong with the file."""
    if not path.is_file():
        raise UsageError(f"checkpoint {path}: no such file")
    try:
        with warnings.catch_warnings():
            # A foreign pickle protocol is refused below; torch's warning about it is noise.
            warnings.simplefilter("ignore", UserWarning)
            payload = torch.load(path, map_location="cpu", weights_only=True)
    except pickle.UnpicklingError as error:
        # torch's text is long; what its unpickler refused sits after "Unpickler error:".
        text = str(error)
        detail = text.split("Unpickler error:", 1)[-1].split("Check the documentation")[0]
        detail = " ".join(detail.split()) or "unsafe content"
        raise UsageError(
            f"checkpoint {path}: refused without running it, it holds more than plain data "
            f"({detail[:200]})"
        ) from None
    except (RuntimeError, EOFError, zipfile.BadZipFile, OSError, ValueError) as error:
        raise UsageError(f"checkpoint {path}: unreadable or truncated ({error})") from None
    if not isinstance(payload, dict) or payload.get("format") != FORMAT:
        found = payload.get("format") if isinstance(payload, dict) else type(payload).__name__
        raise UsageError(f"checkpoint {path}: format {found!r}, expected {FORMAT!r}")
    return payload
