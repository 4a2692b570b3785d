"""Slider positions: checked against the allowed ranges and turned into a generated course."""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass
from typing import Any

from designrl.config.schema import ExploreConfig, TerrainConfig
from designrl.errors import UsageError

# Bridson's Poisson-disc sampling places about 0.65-0.75 points per r^2 (measured on the
# 16 x 4 m course for r = 0.25-1.5 m), so rho blocks per m^2 need spacing sqrt(0.7 / rho).
DISC_PACKING = 0.7
MAX_SEED = 2**31 - 1


@dataclass(frozen=True)
class TerrainControls:
    """The three controls of a generated course."""

    height: float  # tallest block (m)
    density: float  # blocks per square metre
    seed: int


def spacing_for(density: float) -> float:
    """Poisson-disc spacing (m) that gives about ``density`` blocks per square metre."""
    return math.sqrt(DISC_PACKING / density)


def density_for(spacing: float) -> float:
    return DISC_PACKING / spacing**2


def _number(payload: dict[str, Any], key: str) -> float:
    if key not in payload:
        raise UsageError(f"{key}: missing")
    value = payload[key]
    # bool is an int in Python; a JSON true is not a slider position. A 400-digit JSON
    # integer is an int too, and too big for a float.
    if isinstance(value, bool) or not isinstance(value, int | float):
        raise UsageError(f"{key}={value!r}: must be a finite number")
    if isinstance(value, int) and abs(value) > 2**53:
        raise UsageError(f"{key}={str(value)[:20]}...: out of range")
    if not math.isfinite(value):
        raise UsageError(f"{key}={value!r}: must be a finite number")
    return float(value)


def parse_controls(payload: dict[str, Any], config: ExploreConfig) -> TerrainControls:
    """Slider positions from a request body; out-of-range values are refused, not clamped."""
    height = _number(payload, "height")
    low, high = config.height_range
    if not low <= height <= high:
        raise UsageError(f"height={height:g}: must be between {low:g} and {high:g} m")
    density = _number(payload, "density")
    low, high = config.density_range
    if not low <= density <= high:
        raise UsageError(
            f"density={density:g}: must be between {low:g} and {high:g} blocks per square metre"
        )
    seed = _number(payload, "seed")
    if seed != int(seed) or not 0 <= seed <= MAX_SEED:
        raise UsageError(f"seed={payload['seed']!r}: must be a whole number from 0 to {MAX_SEED}")
    return TerrainControls(height, density, int(seed))


def course_config(controls: TerrainControls, base: TerrainConfig) -> TerrainConfig:
    """The course the controls describe: ``base`` with its height and spacing fixed.

    With the seed and density fixed the blocks stay where they are and only their height
    follows the height slider, so a user sees the same course grow.
    """
    spacing = spacing_for(controls.density)
    return dataclasses.replace(
        base,
        name="explorer",
        file=None,
        seed=controls.seed,
        max_block_height=[controls.height, controls.height],
        min_block_distance=[spacing, spacing],
    )
