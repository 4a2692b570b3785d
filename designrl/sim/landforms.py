"""Ground shapes under a generated course's blocks (``terrain.landform``): smooth hills, a
ramp to a plateau, terraces and cell-scale roughness, the features of real terrain that a
block course on a flat floor lacks.

Each course draws whether it has one, which kind and how tall from its own random stream
(``[seed, LANDFORM_STREAM]``), apart from the blocks' stream, so that turning landforms on
leaves every course's blocks where they were, and ``share`` 0 leaves every course exactly
as it was. The ground is shifted to 0 under the start, like a measured map's.
"""

from __future__ import annotations

import math

import numpy as np
from scipy import ndimage

from designrl.config.schema import Landform, LandformConfig
from designrl.errors import UsageError

LANDFORM_STREAM = 0x4C414E44  # "LAND"
START_RADIUS = 0.25  # the ground within this of the start is what the shift makes 0


def _hills(rng: np.random.Generator, shape: tuple[int, int], cell: float) -> np.ndarray:
    feature_m = rng.uniform(0.5, 2.0)
    field = ndimage.gaussian_filter(rng.normal(size=shape), feature_m / cell, mode="reflect")
    return np.asarray(field)


def _ramp(
    rng: np.random.Generator, x: np.ndarray, relief: float, max_slope_deg: float
) -> np.ndarray:
    """Up (or down) at a slope to a plateau ``relief`` above, and back; along x only."""
    slope = math.tan(math.radians(rng.uniform(min(3.0, max_slope_deg), max_slope_deg)))
    rise = relief / slope
    start = rng.uniform(1.0, 6.0)
    plateau = rng.uniform(1.0, 4.0)
    up = np.clip((x - start) / rise, 0.0, 1.0)
    down = np.clip((x - start - rise - plateau) / rise, 0.0, 1.0)
    sign = 1.0 if rng.random() < 0.5 else -1.0
    return np.asarray(sign * (up - down))


def _steps(rng: np.random.Generator, x: np.ndarray) -> np.ndarray:
    """2-4 terraces across the course, each edge a step up or down."""
    edges = np.sort(rng.uniform(1.0, float(x.max()), size=int(rng.integers(2, 5))))
    rises = rng.uniform(0.3, 1.0, size=edges.size) * rng.choice([-1.0, 1.0], size=edges.size)
    return np.asarray(np.sum(rises[None, :] * (x[:, None] >= edges[None, :]), axis=1))


def landform_ground(
    config: LandformConfig,
    seed: int,
    shape: tuple[int, int],
    cell: float,
    origin: tuple[float, float],
) -> tuple[np.ndarray, str] | None:
    """The ground under a course of ``shape`` cells from ``origin``, and its kind; None for
    a course without a landform."""
    if config.share <= 0:
        return None
    if not config.kinds:
        raise UsageError("terrain.landform.kinds=[]: give at least one kind when share > 0")
    rng = np.random.default_rng([seed, LANDFORM_STREAM])
    if rng.random() >= config.share:
        return None
    kind = Landform(config.kinds[int(rng.integers(len(config.kinds)))])
    relief = rng.uniform(config.relief[0], config.relief[1])
    x = origin[0] + (np.arange(shape[0]) + 0.5) * cell
    y = origin[1] + (np.arange(shape[1]) + 0.5) * cell
    if kind is Landform.hills:
        raw = _hills(rng, shape, cell)
    elif kind is Landform.ramp:
        raw = np.repeat(_ramp(rng, x, relief, config.max_slope_deg)[:, None], shape[1], axis=1)
    elif kind is Landform.steps:
        raw = np.repeat(_steps(rng, x)[:, None], shape[1], axis=1)
    else:
        raw = rng.uniform(-1.0, 1.0, size=shape) * 0.1
    if kind in (Landform.hills, Landform.steps):
        spread = float(np.ptp(raw))
        raw = raw / spread if spread > 0 else raw
    ground = raw * relief
    near = x[:, None] ** 2 + y[None, :] ** 2 <= max(START_RADIUS, cell) ** 2
    ground = ground - (float(np.median(ground[near])) if near.any() else 0.0)
    return ground.astype(np.float32), kind.value
