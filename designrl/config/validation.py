"""Checking a composed config against its schema: every value of its field's type, every
number within the range its field declares (``schema.bounded``), every float finite, and the
cross-field rules (``schema.cross_field_problems``). The command line, the sweep planner
(every job before the first starts) and the explorer all come through here, by way of
``config.loading``."""

from __future__ import annotations

import dataclasses
import enum
import math
import types
import typing
from collections.abc import Iterator
from typing import Any

from designrl.config.docs import type_name
from designrl.config.schema import BOUNDS, AppConfig, Bounds, cross_field_problems
from designrl.errors import UsageError

SHOWN_CHARS = 80  # a value interpolated from a whole section would fill the screen


def _shown(value: Any) -> str:
    try:
        text = repr(value) if isinstance(value, str) else str(value)
    except ValueError:  # an int past Python's 4300-digit limit for str()
        return f"<an integer of {value.bit_length()} bits>"
    return text if len(text) <= SHOWN_CHARS else f"{text[: SHOWN_CHARS - 3]}..."


_HINTS: dict[type, dict[str, Any]] = {}


def _hints(cls: type) -> dict[str, Any]:
    """A dataclass's resolved field annotations (resolved once per class)."""
    if cls not in _HINTS:
        _HINTS[cls] = typing.get_type_hints(cls)
    return _HINTS[cls]


def _is_instance(value: Any, annotation: Any) -> bool:
    """Whether ``value`` has the annotated type, element by element for lists and dicts."""
    origin = typing.get_origin(annotation)
    if origin in (typing.Union, types.UnionType):
        return any(_is_instance(value, a) for a in typing.get_args(annotation))
    if origin is list:
        (item,) = typing.get_args(annotation)
        return isinstance(value, list) and all(_is_instance(v, item) for v in value)
    if origin is dict:
        key, item = typing.get_args(annotation)
        return isinstance(value, dict) and all(
            _is_instance(k, key) and _is_instance(v, item) for k, v in value.items()
        )
    if annotation is type(None):
        return value is None
    if annotation is bool or (isinstance(annotation, type) and issubclass(annotation, enum.Enum)):
        return isinstance(value, annotation)
    if annotation is float:  # OmegaConf stores floats, an int is as good
        return isinstance(value, int | float) and not isinstance(value, bool)
    if annotation is int:
        return isinstance(value, int) and not isinstance(value, bool)
    if isinstance(annotation, type):
        return isinstance(value, annotation)
    return True


def type_problems(node: Any, prefix: str = "") -> Iterator[str]:
    """``key=value: must be <type>`` for every field that does not hold its declared type.

    OmegaConf checks the type of a value given on the command line, but not always that of a
    value an interpolation points at (``train.terrain=${dqn}``) nor the items of a nested
    list (``dqn.conv_channels=[[1]]``); everything below the command line relies on it.
    """
    hints = _hints(type(node))
    for field in dataclasses.fields(node):
        value = getattr(node, field.name)
        key = f"{prefix}{field.name}"
        annotation = hints[field.name]
        if not _is_instance(value, annotation):
            yield f"{key}={_shown(value)}: must be {type_name(annotation)}"
            continue
        if dataclasses.is_dataclass(value) and not isinstance(value, type):
            yield from type_problems(value, f"{key}.")
        elif isinstance(value, list):
            for i, item in enumerate(value):
                if dataclasses.is_dataclass(item) and not isinstance(item, type):
                    yield from type_problems(item, f"{key}[{i}].")
        elif isinstance(value, dict):
            for name, item in value.items():
                if dataclasses.is_dataclass(item) and not isinstance(item, type):
                    yield from type_problems(item, f"{key}.{name}.")


def field_problems(node: Any, prefix: str = "") -> Iterator[str]:
    """``key=value: why`` for every field of a config dataclass (recursively) that breaks
    its declared bounds or is a non-finite float."""
    for field in dataclasses.fields(node):
        value = getattr(node, field.name)
        key = f"{prefix}{field.name}"
        if dataclasses.is_dataclass(value) and not isinstance(value, type):
            yield from field_problems(value, f"{key}.")
            continue
        if isinstance(value, list) and value and dataclasses.is_dataclass(value[0]):
            for i, item in enumerate(value):
                yield from field_problems(item, f"{key}[{i}].")
            continue
        if isinstance(value, dict):
            for name, item in value.items():
                if dataclasses.is_dataclass(item) and not isinstance(item, type):
                    yield from field_problems(item, f"{key}.{name}.")
            continue
        bounds: Bounds | None = field.metadata.get(BOUNDS)
        problem = bounds.problem(value) if bounds is not None else None
        if problem is None and isinstance(value, float) and not math.isfinite(value):
            problem = "must be a finite number"
        if problem is not None:
            yield f"{key}={_shown(value)}: {problem}"


def validate(config: AppConfig) -> AppConfig:
    """The config itself, or ``UsageError`` naming the first key that breaks a rule."""
    for problem in type_problems(config):
        raise UsageError(problem)
    for problem in field_problems(config):
        raise UsageError(problem)
    for problem in cross_field_problems(config):
        raise UsageError(problem)
    return config
