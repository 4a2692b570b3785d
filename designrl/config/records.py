"""Comparing a recorded config (a checkpoint's JSON) with a current one: a setting the
record lacks was added after the run, and counts at the current value (its default, which
keeps the old behaviour)."""

from __future__ import annotations

from typing import Any


def merged_over(defaults: dict[str, Any], found: dict[str, Any]) -> dict[str, Any]:
    """``found`` over ``defaults``, nested dicts merged key by key."""
    merged = dict(defaults)
    for key, value in found.items():
        base = merged.get(key)
        nested = isinstance(base, dict) and isinstance(value, dict)
        merged[key] = merged_over(base, value) if nested else value  # type: ignore[arg-type]
    return merged


def differences(a: dict[str, Any], b: dict[str, Any], prefix: str = "") -> list[str]:
    """Dotted keys where two nested configs differ."""
    keys = sorted(set(a) | set(b))
    found: list[str] = []
    for key in keys:
        x, y = a.get(key), b.get(key)
        if isinstance(x, dict) and isinstance(y, dict):
            found += differences(x, y, f"{prefix}{key}.")
        elif x != y:
            found.append(f"{prefix}{key}")
    return found
