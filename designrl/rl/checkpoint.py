"""Checkpoints: written atomically, read without executing anything, checked before use.

A checkpoint is a ``torch.save`` zip file of tensors, numbers, strings, lists and dicts only
(numpy arrays become tensors), so it loads with ``torch.load(weights_only=True)``: a file
carrying a pickled object is refused instead of run.

Reading refuses, each in one line (``UsageError``): a path that is not a regular file (see
``designrl.runtime.files``), a file over ``MAX_CHECKPOINT_BYTES``, anything that is not a
torch zip archive, and anything torch cannot read back. What a reader needs from the payload
it checks with ``entry`` and ``check_like``, so a checkpoint with the right ``format`` but a
missing key, a wrong type, a wrong tensor shape or dtype, or NaN weights is refused by name.
"""

from __future__ import annotations

import pickle
import re
import warnings
from collections.abc import Mapping
from pathlib import Path
from typing import Any, BinaryIO, Final, TypeVar

import numpy as np
import torch

from designrl.errors import UsageError, first_line
from designrl.runtime.files import atomic_write, open_regular_file

FORMAT = "designrl/checkpoint/1"
# The default run's checkpoint is a few MB and a full replay of 10^7 transitions under
# 2 GiB: 4 GiB leaves room and still refuses a disk image or a stray dump before reading.
MAX_CHECKPOINT_BYTES: Final = 4 << 30
ZIP_MAGIC = b"PK\x03\x04"
# MLflow run ids are 32 hex digits; letters, digits, '-' and '_' are all a run id may hold.
RUN_ID: Final = re.compile(r"[A-Za-z0-9_-]{1,64}")
# A template value that accepts anything (``check_like``).
ANY: Final = object()

T = TypeVar("T")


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


class _KeepWriteError:
    """A binary file that keeps the first ``OSError`` of its writes.

    torch reports a failed write (``ENOSPC``, ``EFBIG``) as a ``RuntimeError`` about stream
    positions; the ``OSError`` behind it is what says the disk is full."""

    def __init__(self, handle: BinaryIO) -> None:
        self.handle = handle
        self.error: OSError | None = None

    def write(self, data: bytes) -> int:
        try:
            return self.handle.write(data)
        except OSError as error:
            self.error = self.error or error
            raise

    def flush(self) -> None:
        self.handle.flush()


def save_checkpoint(payload: dict[str, Any], path: Path) -> None:
    """Written to a temporary file, flushed, then renamed: never half a checkpoint.

    A failed write raises the ``OSError`` (``ENOSPC``, ``EFBIG``, ...) with ``path``
    untouched and the temporary file gone."""
    with atomic_write(path) as temporary, temporary.open("wb") as handle:
        writer = _KeepWriteError(handle)
        try:
            torch.save(to_safe({"format": FORMAT, **payload}), writer)  # type: ignore[arg-type]
        except RuntimeError:
            if writer.error is not None:
                raise writer.error from None
            raise


def _refusal(path: Path, error: pickle.UnpicklingError) -> UsageError:
    """torch's text is long; what its unpickler refused sits after "Unpickler error:"."""
    text = str(error)
    detail = text.split("Unpickler error:", 1)[-1].split("Check the documentation")[0]
    detail = " ".join(detail.split()).split(" Please use ")[0] or "unsafe content"
    if "Unsupported operand" in detail:  # not a pickle at all: garbage in the archive
        return UsageError(
            f"checkpoint {path}: not a designrl checkpoint (a zip archive whose data is not a "
            f"pickle: {detail[:200]})"
        )
    return UsageError(
        f"checkpoint {path}: refused without running it, it holds more than plain data "
        f"({detail[:200]})"
    )


def _first_sentence(error: BaseException) -> str:
    """torch's messages go on for lines; the first sentence says what failed."""
    return first_line(error).split(". ")[0][:200]


def _torch_load(handle: BinaryIO, path: Path) -> Any:
    if handle.read(len(ZIP_MAGIC)) != ZIP_MAGIC:
        # Never handed to torch's legacy (pre-zip) reader: its unpickler fails on garbage
        # with IndexError, KeyError, struct.error, ... and designrl never wrote that format.
        raise UsageError(
            f"checkpoint {path}: not a designrl checkpoint (not a torch zip archive; designrl "
            "writes checkpoints with torch.save)"
        )
    handle.seek(0)
    try:
        with warnings.catch_warnings():
            # A foreign pickle protocol is refused below; torch's warning about it is noise.
            warnings.simplefilter("ignore", UserWarning)
            return torch.load(handle, map_location="cpu", weights_only=True)
    except pickle.UnpicklingError as error:
        raise _refusal(path, error) from None
    except Exception as error:
        # torch's zip reader and weights-only unpickler on a hostile archive raise
        # RuntimeError, EOFError, IndexError, KeyError, TypeError, AttributeError,
        # UnicodeDecodeError, struct.error, AssertionError, MemoryError, ...: all mean
        # "not a checkpoint" and are named by type, so nothing is hidden.
        raise UsageError(
            f"checkpoint {path}: not a designrl checkpoint: unreadable or truncated "
            f"({type(error).__name__}: {_first_sentence(error)})"
        ) from None


def load_checkpoint(path: Path, max_bytes: int = MAX_CHECKPOINT_BYTES) -> dict[str, Any]:
    """Load a checkpoint or raise ``UsageError`` saying what is wrong with the file.

    The file checks (regular file, at most ``max_bytes``) come from ``os.stat`` before it
    is opened; torch only ever sees a regular file that starts as a zip archive."""
    with open_regular_file(path, "checkpoint", "checkpoint file", max_bytes) as handle:
        payload = _torch_load(handle, path)
    if not isinstance(payload, dict) or payload.get("format") != FORMAT:
        found = payload.get("format") if isinstance(payload, dict) else type(payload).__name__
        raise UsageError(f"checkpoint {path}: format {found!r}, expected {FORMAT!r}")
    if not all(isinstance(key, str) for key in payload):
        raise UsageError(f"checkpoint {path}: not a designrl checkpoint (non-text keys)")
    return payload


# -- what a payload must hold ------------------------------------------------------------
def _malformed(source: str, key: str, problem: str) -> UsageError:
    return UsageError(f"{source}: not a usable designrl checkpoint: {key!r} {problem}")


def _type_name(kind: type) -> str:
    return {dict: "mapping", list: "list", str: "text", int: "integer", float: "number"}.get(
        kind, kind.__name__
    )


def check_value(value: Any, kind: type[T], key: str, source: str) -> T:
    """``value`` (found at ``key``) as a ``kind``: see ``entry``."""
    if kind is float and isinstance(value, int) and not isinstance(value, bool):
        value = float(value)
    if not isinstance(value, kind) or (kind in (int, float) and isinstance(value, bool)):
        raise _malformed(source, key, f"is {type(value).__name__}, expected {_type_name(kind)}")
    if isinstance(value, float) and not np.isfinite(value):
        raise _malformed(source, key, f"is {value}, expected a finite number")
    return value


def entry(tree: Any, key: str, kind: type[T], source: str, at: str = "") -> T:
    """``tree[a][b]`` for ``key`` ``"a.b"``, which must be a ``kind`` (``float`` takes ints
    too, neither takes a bool); else ``UsageError`` naming the key, as ``at.key`` when
    ``tree`` itself sits at ``at`` in the checkpoint."""
    name = f"{at}.{key}" if at else key
    value = tree
    for part in key.split("."):
        if not isinstance(value, Mapping) or part not in value:
            raise _malformed(source, name, "is missing")
        value = value[part]
    return check_value(value, kind, name, source)


def int_list(
    tree: Any, key: str, source: str, length: int | None = None, at: str = ""
) -> list[int]:
    """A list of integers (of ``length`` entries, if given); see ``entry``."""
    values = entry(tree, key, list, source, at)
    key = f"{at}.{key}" if at else key
    if length is not None and len(values) != length:
        raise _malformed(source, key, f"has {len(values)} entries, expected {length}")
    for index, value in enumerate(values):
        if not isinstance(value, int) or isinstance(value, bool):
            raise _malformed(
                source, f"{key}[{index}]", f"is {type(value).__name__}, expected integer"
            )
    return values


def _check_tensor(found: Any, template: torch.Tensor, key: str, source: str) -> None:
    if not isinstance(found, torch.Tensor):
        raise _malformed(source, key, f"is {type(found).__name__}, expected a tensor")
    if found.dtype != template.dtype:
        raise _malformed(source, key, f"has dtype {found.dtype}, expected {template.dtype}")
    if found.dim() != template.dim() or any(
        want not in (0, got) for got, want in zip(found.shape, template.shape, strict=True)
    ):
        wanted = ", ".join(str(side) if side else "any" for side in template.shape)
        raise _malformed(source, key, f"has shape {list(found.shape)}, expected [{wanted}]")
    if found.is_floating_point() and not bool(torch.isfinite(found).all()):
        raise _malformed(source, key, "holds non-finite values (NaN or inf)")


def check_weights(
    found: Any, expected: Mapping[str, torch.Tensor], key: str, source: str
) -> dict[str, torch.Tensor]:
    """A network's weights: exactly the names of ``expected`` (a ``state_dict()``, meta
    tensors will do), each with its shape and dtype, all finite."""
    if not isinstance(found, Mapping):
        raise _malformed(source, key, f"is {type(found).__name__}, expected the network weights")
    missing = [name for name in expected if name not in found]
    if missing:
        raise _malformed(source, key, f"lacks the weights {missing[:3]} this network needs")
    unexpected = [str(name) for name in found if name not in expected]
    if unexpected:
        raise _malformed(source, key, f"has weights {unexpected[:3]} this network does not")
    for name, template in expected.items():
        _check_tensor(found[name], template, f"{key}.{name}", source)
    return dict(found)


def check_like(found: Any, template: Any, key: str, source: str) -> None:
    """``found`` has the structure of ``template`` (what this program writes): every key of
    a mapping (extra keys allowed), the same types, tensors of the same dtype and shape,
    where a template dimension of 0 takes any length (a replay's rows) and the others must
    match (a layer's weights), floating tensors finite. A mapping of tensors (a
    ``state_dict``) must have exactly the template's names; ``ANY`` and ``None`` in the
    template take anything; a non-empty template list takes a list of its length."""
    if template is ANY or template is None:
        return
    if isinstance(template, torch.Tensor):
        _check_tensor(found, template, key, source)
    elif isinstance(template, Mapping):
        if template and all(isinstance(v, torch.Tensor) for v in template.values()):
            check_weights(found, template, key, source)
            return
        if not isinstance(found, Mapping):
            raise _malformed(source, key, f"is {type(found).__name__}, expected mapping")
        for name, value in template.items():
            inner = f"{key}.{name}" if key else str(name)
            if name not in found:
                raise _malformed(source, inner, "is missing")
            check_like(found[name], value, inner, source)
    elif isinstance(template, list | tuple):
        if not isinstance(found, list | tuple):
            raise _malformed(source, key, f"is {type(found).__name__}, expected list")
        if template and len(found) != len(template):
            raise _malformed(source, key, f"has {len(found)} entries, expected {len(template)}")
        for index, (value, want) in enumerate(zip(found, template, strict=False)):
            check_like(value, want, f"{key}[{index}]", source)
    else:
        check_value(found, type(template), key, source)


def check_optimizer_state(
    found: Any, optimizer: torch.optim.Optimizer, key: str, source: str
) -> None:
    """A ``torch.optim`` state dict for ``optimizer``: as many parameter groups of as many
    parameters, and per-parameter state tensors shaped like their parameters, finite."""
    groups = entry(found, "param_groups", list, source, at=key)
    entry(found, "state", dict, source, at=key)
    mine = optimizer.param_groups
    if len(groups) != len(mine):
        raise _malformed(
            source, f"{key}.param_groups", f"has {len(groups)} groups, expected {len(mine)}"
        )
    shapes: dict[int, torch.Size] = {}
    for index, (group, own) in enumerate(zip(groups, mine, strict=True)):
        ids = int_list(group, "params", source, at=f"{key}.param_groups[{index}]")
        if len(ids) != len(own["params"]):
            raise _malformed(
                source,
                f"{key}.param_groups[{index}].params",
                f"has {len(ids)} parameters, expected {len(own['params'])}",
            )
        shapes.update({i: p.shape for i, p in zip(ids, own["params"], strict=True)})
    for parameter_id, values in found["state"].items():
        inner = f"{key}.state[{parameter_id!r}]"
        if parameter_id not in shapes or not isinstance(values, Mapping):
            raise _malformed(source, inner, "is not the state of one of this network's weights")
        for name, value in values.items():
            if not isinstance(value, torch.Tensor):
                continue  # plain numbers (a step count in some optimizers)
            shape = shapes[parameter_id] if value.dim() else torch.Size()
            template = torch.empty(shape, dtype=value.dtype, device="meta")
            _check_tensor(value, template, f"{inner}.{name}", source)


def trained_weights_key(payload: Mapping[str, Any]) -> str:
    """Where a checkpoint keeps the network its run hands on: a training checkpoint's
    weight average (``dqn.weight_average``) if it has one, else its online network; a
    network-only file's ``network``."""
    learner = payload.get("learner")
    if learner is None:
        return "network"
    if isinstance(learner, Mapping) and "averaged" in learner:
        return "learner.averaged"
    return "learner.online"


def check_training_checkpoint(payload: Mapping[str, Any], source: str) -> None:
    """The parts every reader of a training checkpoint uses (``train resume=``, ``designrl
    reference``), so the reference network or another network-only file is refused by
    name; ``Trainer.load`` checks the rest against its own state."""
    if "learner" not in payload:
        raise UsageError(
            f"{source}: not a training checkpoint (no 'learner': a network-only checkpoint, "
            "such as the reference network, holds no training state)"
        )
    entry(payload, "config", str, source)
    entry(payload, "learner.online", dict, source)
    entry(payload, "replay", dict, source)
    entry(payload, "counters.completed", int, source)
    entry(payload, "design_space", dict, source)
    entry(payload, "observation", dict, source)
    run_id = payload.get("run_id")
    if run_id is not None and not isinstance(run_id, str):
        raise _malformed(source, "run_id", f"is {type(run_id).__name__}, expected text")
    if run_id and not RUN_ID.fullmatch(run_id):  # it names a lock file: no paths
        raise _malformed(source, "run_id", f"is {run_id[:80]!r}, not an MLflow run id")
