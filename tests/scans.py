"""Scan-like samples made from known height maps: the fixtures of the real-terrain readers.

``scan_of`` turns a height map into what a scanner would return: points scattered over each
cell at its height with sensor noise, random dropouts and an occluded patch, tilted and
raised into a sensor frame. The writers put them in each format through the same kept
libraries that read them.
"""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np

from designrl.sim.terrain import HeightMap


def _tilt(degrees: float) -> np.ndarray:
    """A rotation by ``degrees`` about the horizontal axis (1, 1, 0) / sqrt(2)."""
    a = math.radians(degrees)
    k = np.array([1.0, 1.0, 0.0]) / math.sqrt(2)
    skew = np.array([[0, -k[2], k[1]], [k[2], 0, -k[0]], [-k[1], k[0], 0]])
    return np.asarray(np.eye(3) + math.sin(a) * skew + (1 - math.cos(a)) * (skew @ skew))


def scan_of(
    height_map: HeightMap,
    points_per_cell: int = 4,
    noise: float = 0.004,
    dropout: float = 0.1,
    tilt_deg: float = 4.0,
    sensor_height: float = 1.3,
    seed: int = 0,
) -> np.ndarray:
    """(N, 3) points of ``height_map`` as a tilted, noisy scan with holes."""
    rng = np.random.default_rng(seed)
    nx, ny = height_map.shape
    cell = height_map.cell_size
    i = np.repeat(np.arange(nx), ny * points_per_cell)
    j = np.tile(np.repeat(np.arange(ny), points_per_cell), nx)
    x = height_map.origin[0] + (i + rng.random(i.size)) * cell
    y = height_map.origin[1] + (j + rng.random(j.size)) * cell
    z = height_map.heights[i, j] + rng.normal(0, noise, i.size)
    keep = rng.random(i.size) >= dropout
    # An occluded patch, as behind a tall block: no return at all from 0.3 x 0.3 m.
    keep &= ~((np.abs(x - 3.0) < 0.15) & (np.abs(y - 1.0) < 0.15))
    points = np.column_stack([x, y, z])[keep]
    return np.asarray(points @ _tilt(tilt_deg).T + np.array([0.4, -0.7, sensor_height]))


def write_ply(points: np.ndarray, path: Path, text: bool = False) -> Path:
    from plyfile import PlyData, PlyElement

    vertex = np.empty(len(points), dtype=[("x", "f8"), ("y", "f8"), ("z", "f8")])
    vertex["x"], vertex["y"], vertex["z"] = points.T
    PlyData([PlyElement.describe(vertex, "vertex")], text=text).write(str(path))
    return path


def write_pcd(points: np.ndarray, path: Path) -> Path:
    from pypcd4.pypcd4 import PointCloud

    PointCloud.from_xyz_points(points.astype(np.float32)).save(path)
    return path


def write_las(points: np.ndarray, path: Path) -> Path:
    """``.las``, or ``.laz`` (compressed by lazrs) by the suffix."""
    import laspy

    header = laspy.LasHeader(point_format=3, version="1.2")
    header.offsets = points.min(axis=0)
    header.scales = np.array([0.0005, 0.0005, 0.0005])
    las = laspy.LasData(header)
    las.x, las.y, las.z = points.T
    las.write(str(path))
    return path


def write_geotiff(
    grid: np.ndarray,
    path: Path,
    pixel: float = 0.05,
    units: int = 9001,
    model: int = 1,
    nodata: float | None = None,
) -> Path:
    """A one-band float32 GeoTIFF (rows = y, top row north) in a projected CRS (UTM 33N)
    whose linear unit is the EPSG code ``units``; ``model=2`` declares a geographic one."""
    import tifffile

    geokeys = [1, 1, 0, 4, 1024, 0, 1, model, 1025, 0, 1, 1, 3072, 0, 1, 32633]
    geokeys += [3076, 0, 1, units]
    tags: list[tuple[int, str, int, object, bool]] = [
        (33550, "d", 3, (pixel, pixel, 0.0), False),
        (33922, "d", 6, (0.0, 0.0, 0.0, 500_000.0, 4_000_000.0, 0.0), False),
        (34735, "H", len(geokeys), geokeys, False),
    ]
    if nodata is not None:
        tags.append((42113, "s", 0, f"{nodata:g}", False))
    tifffile.imwrite(path, grid.astype(np.float32), extratags=tags)
    return path
