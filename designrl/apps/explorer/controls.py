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


def check_explore_config(config: ExploreConfig) -> None:
    """Refuse slider ranges and settings the explorer cannot use, before anything starts."""
    for name, values, low, high in (
        ("height_range", config.height_range, 0.0, 2.0),
        ("density_range", config.density_range, 0.01, 100.0),
    ):
        if len(values) != 2 or not low <= values[0] < values[1] <= high:
            raise UsageError(
                f"explore.{name}={values}: expected [low, high] with {low} <= low < high <= {high}"
            )
    if not config.height_range[0] <= config.height <= config.height_range[1]:
        raise UsageError(f"explore.height={config.height}: must lie in {config.height_range}")
    if not config.density_range[0] <= config.density <= config.density_range[1]:
        raise UsageError(f"explore.density={config.density}: must lie in {config.density_range}")
    if config.port is not None and not 0 <= config.port <= 65535:
        raise UsageError(f"explore.port={config.port}: must be between 0 and 65535 (0: any)")
    checks = (
        ("samples", config.samples, 1, 100_000),
        ("shown", config.shown, 1, 1000),
        ("trials", config.trials, 1, 100),
    )
    for name, value, low, high in checks:
        if not low <= value <= high:
            raise UsageError(f"explore.{name}={value}: must be between {low} and {high}")
    if not 0.1 <= config.speed <= 20:
        raise UsageError(f"explore.speed={config.speed}: must be between 0.1 and 20")
    width, height = [*config.frame_size, 0, 0][:2]
    if len(config.frame_size) != 2 or not (16 <= width <= 1920 and 16 <= height <= 1080):
        raise UsageError(
            f"explore.frame_size={config.frame_size}: expected [width, height] within "
            "16-1920 x 16-1080 pixels"
        )
    if not 0 < config.max_upload_mb <= 1024:
        raise UsageError(f"explore.max_upload_mb={config.max_upload_mb}: must be in (0, 1024]")
    if config.max_seconds is not None and config.max_seconds <= 0:
        raise UsageError(f"explore.max_seconds={config.max_seconds}: must be positive or null")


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
