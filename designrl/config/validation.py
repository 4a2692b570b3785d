"""Checking a composed config against its schema: every number within the range its field
declares (``schema.bounded``), every float finite, and the cross-field rules
(``schema.cross_field_problems``). The command line, the sweep planner (every job before the
first starts) and the explorer all come through here, by way of ``config.loading``."""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Iterator
from typing import Any

from designrl.config.schema import BOUNDS, AppConfig, Bounds, cross_field_problems
from designrl.errors import UsageError


def _shown(value: Any) -> str:
    return repr(value) if isinstance(value, str) else str(value)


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
    for problem in field_problems(config):
        raise UsageError(problem)
    for problem in cross_field_problems(config):
        raise UsageError(problem)
    return config
