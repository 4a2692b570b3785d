"""Point clouds (a depth camera's or a lidar's scan) to a height grid.

Read (``.ply`` by plyfile, ``.pcd`` by pypcd4, ``.las`` by laspy, ``.laz`` by laspy with
the lazrs codec in a child process, ``designrl.sim.laz``: all read the file's bytes as data,
no network, no pickle), optionally levelled (a ground plane fitted to the lowest points, or
a given up vector, rotated onto +z), cropped, then gridded: each cell takes the ``max`` or a
percentile of the heights of its points. A cell with no point is NaN:
``designrl.sim.terrain`` fills it and reports how many there were.

The grid comes back in the course convention of ``designrl.sim.terrain``: ``heights[i, j]``
with ``i`` along x and ``j`` along y, from the cloud's lowest x and y.
"""

from __future__ import annotations

import math
import os
import re
import struct
import warnings
from dataclasses import dataclass
from pathlib import Path
from typing import BinaryIO, Final

import numpy as np

from designrl.config.schema import CloudAlign, CloudConfig, CloudStatistic
from designrl.errors import UsageError, first_line
from designrl.sim.laz import read_laz_points

CLOUD_SUFFIXES: Final = (".ply", ".pcd", ".las", ".laz")
# 20 million points is 480 MB as float64 coordinates: beyond that a scan is cropped first.
MAX_POINTS: Final = 20_000_000
# A header's claim is checked against the file's size before anything is allocated for it;
# LAZ and compressed PCD shrink points by a few times, never by more than this.
MAX_COMPRESSION: Final = 64
MAX_PCD_HEADER: Final = 65536
LAS_HEADER_BYTES: Final = 375  # the LAS 1.4 header, the largest
VLR_HEADER_BYTES: Final = 54
EVLR_HEADER_BYTES: Final = 60
# The ground-plane fit looks at the lowest points of each GROUND_CELL x GROUND_CELL metre
# patch (what stands on the ground is above them): measured on generated courses scanned
# with a 4 deg tilt, with blocks on up to 70 % of the ground, it recovers the tilt within
# 0.03 deg (under 1 cm over a 16 m course); a plane fitted to the points nearest it, the
# usual trimmed fit, was off by up to 0.45 deg where blocks cover most of the ground.
GROUND_CELL: Final = 0.5
GROUND_QUANTILE: Final = 0.05  # the patch's "lowest" point, robust to sensor noise
GROUND_MIN_POINTS: Final = 10  # a patch with fewer points says nothing of the ground
PLANE_ROUNDS: Final = 5
SLIVER: Final = 0.05


@dataclass(frozen=True)
class GriddedCloud:
    """A cloud's height grid and what was done to make it."""

    heights: np.ndarray  # (nx, ny) float64, i along x, j along y; NaN: no point
    points: int  # points read
    points_used: int  # points inside the crop
    tilt_deg: float  # the levelling rotation (0 without one)

    def describe(self, cell_size: float) -> str:
        nx, ny = self.heights.shape
        return (
            f"{self.points_used:,} of {self.points:,} points gridded to {nx} x {ny} cells at "
            f"{cell_size:g} m, levelled by {self.tilt_deg:.1f} deg"
        )


def _refuse(path: Path, kind: str, error: BaseException) -> UsageError:
    return UsageError(
        f"terrain file {path}: not a readable {kind} point cloud "
        f"({type(error).__name__}: {first_line(error)})"
    )


def _xyz(columns: dict[str, np.ndarray], path: Path, kind: str) -> np.ndarray:
    missing = [c for c in "xyz" if c not in columns]
    if missing:
        raise UsageError(f"terrain file {path}: the {kind} cloud has no {'/'.join(missing)} field")
    return np.column_stack([np.asarray(columns[c], dtype=np.float64) for c in "xyz"])


def read_points(handle: BinaryIO, path: Path) -> np.ndarray:
    """The (N, 3) float64 coordinates of a point cloud file; ``UsageError`` in one line for
    anything that is not one (the readers' warnings on a damaged file are held: the line,
    or the non-finite points check after, says what is wrong)."""
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        return _read_points(handle, path)


def _read_points(handle: BinaryIO, path: Path) -> np.ndarray:
    suffix = path.suffix.lower()
    if suffix == ".ply":
        from plyfile import PlyData

        _check_ply_header(handle, path)
        try:
            data = PlyData.read(handle)
            vertex = data["vertex"]
            names = {p.name for p in vertex.properties}
            return _xyz({c: vertex[c] for c in "xyz" if c in names}, path, "PLY")
        except UsageError:
            raise
        except Exception as error:  # plyfile on a hostile file: named by type
            raise _refuse(path, "PLY", error) from None
    if suffix == ".pcd":
        from pypcd4.pypcd4 import PointCloud

        _check_pcd_header(handle, path)
        try:
            cloud = PointCloud.from_fileobj(handle)  # type: ignore[arg-type]
            columns = {c: cloud.numpy((c,))[:, 0] for c in "xyz" if c in cloud.fields}
        except Exception as error:
            raise _refuse(path, "PCD", error) from None
        return _xyz(columns, path, "PCD")
    import laspy

    _check_las_header(handle, path)
    try:
        with laspy.open(handle, closefd=False) as reader:
            header = reader.header
            count = int(header.point_count)
            claimed = count * int(header.point_format.size)
            if count > MAX_POINTS:
                raise UsageError(
                    f"terrain file {path}: {count:,} points is over the limit of {MAX_POINTS:,}"
                    " (crop the scan first)"
                )
            if claimed > _file_size(handle) * (
                MAX_COMPRESSION if header.are_points_compressed else 1
            ):
                raise UsageError(
                    f"terrain file {path}: the header claims {count:,} points, more than the "
                    "file holds"
                )
            if header.are_points_compressed:
                return read_laz_points(handle, path)
            points = reader.read()
        return np.column_stack([np.asarray(points[c], dtype=np.float64) for c in "xyz"])
    except UsageError:
        raise
    except Exception as error:
        raise _refuse(path, "LAS/LAZ", error) from None


def _file_size(handle: BinaryIO) -> int:
    return os.fstat(handle.fileno()).st_size


def _check_ply_header(handle: BinaryIO, path: Path) -> None:
    """Refuse a PLY header whose element counts the file cannot hold (every row takes at
    least a byte), before plyfile allocates a row for each (a claim of 10^9 vertices in a
    150-byte file); the handle is left at the start."""
    header = handle.read(MAX_PCD_HEADER)
    handle.seek(0)
    size = _file_size(handle)
    for match in re.finditer(rb"^element\s+(\S+)\s+(\d+)", header, flags=re.MULTILINE):
        name, count = match.group(1).decode("ascii", "replace"), int(match.group(2))
        if count > size or (name == "vertex" and count > MAX_POINTS):
            raise UsageError(
                f"terrain file {path}: the PLY header claims {count:,} {name} rows, more than "
                f"the {size:,}-byte file holds (or over {MAX_POINTS:,} points)"
            )


def _check_las_header(handle: BinaryIO, path: Path) -> None:
    """Refuse a LAS/LAZ header whose record counts the file cannot hold, before laspy
    reads them (a hostile count of variable-length records had it allocate tens of GB);
    the handle is left at the start. Offsets from the ASPRS LAS 1.0-1.4 header."""
    header = handle.read(LAS_HEADER_BYTES)
    handle.seek(0)
    size = _file_size(handle)
    if len(header) < 104 or header[:4] != b"LASF":
        raise UsageError(
            f"terrain file {path}: not a readable LAS/LAZ point cloud (no LASF header)"
        )
    header_size, point_offset, vlrs = struct.unpack_from("<HII", header, 94)
    evlrs, evlr_start = 0, size
    if header[24:26] >= bytes([1, 4]) and len(header) >= 247:
        evlr_start, evlrs = struct.unpack_from("<QI", header, 235)
    room = point_offset - header_size  # the variable-length records sit in between
    if (
        not header_size <= point_offset <= size
        or vlrs * VLR_HEADER_BYTES > room
        or (evlrs and (evlr_start > size or evlrs * EVLR_HEADER_BYTES > size - evlr_start))
    ):
        raise UsageError(
            f"terrain file {path}: the LAS header claims {vlrs:,} records and point data at "
            f"byte {point_offset:,}, more than the {size:,}-byte file holds"
        )


def _check_pcd_header(handle: BinaryIO, path: Path) -> None:
    """Refuse a PCD header that claims more data than the file holds, before pypcd4 sizes
    its arrays from it (a hostile ``SIZE`` or ``POINTS`` would make it allocate gigabytes);
    the handle is left at the start."""
    fields: dict[str, list[str]] = {}
    header = handle.read(MAX_PCD_HEADER)
    handle.seek(0)
    end = 0
    for line in header.split(b"\n"):
        end += len(line) + 1
        words = line.decode("ascii", "replace").split()
        if words and not words[0].startswith("#"):
            fields[words[0].upper()] = words[1:]
        if words and words[0].upper() == "DATA":
            break
    else:
        raise UsageError(f"terrain file {path}: not a readable PCD point cloud (no DATA line)")

    def numbers(key: str) -> list[int]:
        try:
            return [int(w) for w in fields.get(key, [])]
        except ValueError:
            raise UsageError(
                f"terrain file {path}: PCD header {key} {' '.join(fields[key])!r} is not integers"
            ) from None

    sizes, counts, points = numbers("SIZE"), numbers("COUNT"), numbers("POINTS")
    counts = counts or [1] * len(sizes)
    if not points or len(counts) != len(sizes) or not sizes:
        raise UsageError(f"terrain file {path}: not a readable PCD point cloud (header incomplete)")
    if any(size not in (1, 2, 4, 8) for size in sizes) or any(not 1 <= c <= 4096 for c in counts):
        raise UsageError(
            f"terrain file {path}: PCD header SIZE {sizes} / COUNT {counts}: sizes are 1, 2, 4 "
            "or 8 bytes and counts 1 to 4096"
        )
    row = sum(size * count for size, count in zip(sizes, counts, strict=True))
    data = (fields.get("DATA") or ["?"])[0].lower()
    # ASCII: at least 2 bytes a value; compressed: at most MAX_COMPRESSION times smaller.
    ratio = {"binary": 1, "ascii": 1, "binary_compressed": MAX_COMPRESSION}.get(data, 1)
    per_point = 2 * sum(counts) if data == "ascii" else row
    if points[0] > MAX_POINTS or points[0] * per_point > (_file_size(handle) - end) * ratio:
        raise UsageError(
            f"terrain file {path}: the header claims {points[0]:,} points, more than the file holds"
        )
    if data == "binary_compressed":
        # pypcd4 decompresses to the size the file states: it must be what POINTS says.
        stated = header[end : end + 8]
        compressed, uncompressed = struct.unpack("<II", stated) if len(stated) == 8 else (-1, -1)
        if uncompressed != points[0] * row or not 0 <= compressed <= _file_size(handle) - end - 8:
            raise UsageError(
                f"terrain file {path}: the compressed PCD states {uncompressed:,} bytes of "
                f"points where POINTS {points[0]:,} makes {points[0] * row:,}"
            )


def _rotation_onto_z(up: np.ndarray) -> np.ndarray:
    """The rotation taking the unit vector ``up`` onto +z (Rodrigues)."""
    up = up / np.linalg.norm(up)
    z = np.array([0.0, 0.0, 1.0])
    axis = np.cross(up, z)
    sin, cos = float(np.linalg.norm(axis)), float(up @ z)
    if sin < 1e-12:
        return np.eye(3) if cos > 0 else np.diag([1.0, -1.0, -1.0])
    k = axis / sin
    skew = np.array([[0, -k[2], k[1]], [k[2], 0, -k[0]], [-k[1], k[0], 0]])
    return np.asarray(np.eye(3) + sin * skew + (1 - cos) * (skew @ skew))


def ground_normal(points: np.ndarray, path: Path) -> np.ndarray:
    """The upward normal of the ground plane: a plane through the lowest point of each
    ``GROUND_CELL`` patch, refitted ``PLANE_ROUNDS`` times without the patches that stand
    more than 2.5 robust deviations above it (a patch entirely on a block)."""
    low = points[:, :2].min(axis=0)
    ij = ((points[:, :2] - low) // GROUND_CELL).astype(np.int64)
    patch = ij[:, 0] * (int(ij[:, 1].max()) + 1) + ij[:, 1]
    order = np.lexsort((points[:, 2], patch))
    patch, ordered = patch[order], points[order]
    starts = np.flatnonzero(np.r_[True, patch[1:] != patch[:-1]])
    counts = np.diff(np.r_[starts, len(patch)])
    dense = counts >= GROUND_MIN_POINTS
    if dense.sum() < 3:
        raise UsageError(
            f"terrain file {path}: too few points to fit a ground plane (fewer than 3 patches "
            f"of {GROUND_CELL} m with {GROUND_MIN_POINTS} points); use terrain.cloud.align=up "
            "or none"
        )
    picks = starts[dense] + np.floor(GROUND_QUANTILE * (counts[dense] - 1)).astype(np.int64)
    ground = ordered[picks]
    keep = np.ones(len(ground), dtype=bool)
    normal = np.array([0.0, 0.0, 1.0])
    for _ in range(PLANE_ROUNDS):
        centre = ground[keep].mean(axis=0)
        # The plane's normal is the direction of least spread.
        normal = np.linalg.svd(ground[keep] - centre, full_matrices=False)[2][-1]
        normal = normal if normal[2] >= 0 else -normal
        distance = (ground - centre) @ normal
        middle = float(np.median(distance[keep]))
        spread = 1.4826 * float(np.median(np.abs(distance[keep] - middle))) + 1e-4
        keep = distance <= middle + 2.5 * spread
        if keep.sum() < 3:
            break
    return np.asarray(normal)


def level(points: np.ndarray, config: CloudConfig, path: Path) -> tuple[np.ndarray, float]:
    """The cloud rotated so its ground (``plane``) or its ``up`` vector is +z, and the
    rotation's angle in degrees."""
    if config.align is CloudAlign.none:
        return points, 0.0
    up = ground_normal(points, path) if config.align is CloudAlign.plane else np.array(config.up)
    rotation = _rotation_onto_z(np.asarray(up, dtype=np.float64))
    angle = math.degrees(math.acos(max(-1.0, min(1.0, float(rotation[2, 2])))))
    return points @ rotation.T, angle


def _check_extent(
    points: np.ndarray, cell_size: float, path: Path, max_cells: int
) -> tuple[np.ndarray, tuple[int, int]]:
    """The cloud's lowest x, y and its grid size; refused over ``max_cells``."""
    low = points[:, :2].min(axis=0)
    with np.errstate(over="ignore", invalid="ignore"):  # told below, in one line
        span = points[:, :2].max(axis=0) - low
    if not np.all(np.isfinite(span)):
        raise UsageError(f"terrain file {path}: coordinates too large to grid")
    # A sliver under SLIVER of a cell past the last whole cell (the far edge of a scan, or
    # coordinates quantised by the file format) is folded into it, not given a row of its own.
    nx, ny = (max(1, math.ceil(s / cell_size - SLIVER)) for s in span)
    if nx * ny > max_cells:
        raise UsageError(
            f"terrain file {path}: the cloud spans {span[0]:.4g} x {span[1]:.4g} m, "
            f"{nx * ny:,} cells at terrain.file_cell_size={cell_size:g} m, over the limit of "
            f"{max_cells:,} (use larger cells or terrain.cloud.crop)"
        )
    return low, (nx, ny)


def grid_points(
    points: np.ndarray, cell_size: float, config: CloudConfig, path: Path, max_cells: int
) -> GriddedCloud:
    """Level, crop and grid a cloud (see the module docstring); refuses too few points,
    non-finite coordinates and a grid over ``max_cells`` (before it is allocated)."""
    read = len(points)
    if read < config.min_points:
        raise UsageError(
            f"terrain file {path}: {read} points; at least terrain.cloud.min_points="
            f"{config.min_points} are needed"
        )
    if not np.all(np.isfinite(points)):
        bad = int((~np.isfinite(points)).any(axis=1).sum())
        raise UsageError(f"terrain file {path}: {bad} points with non-finite coordinates")
    if config.crop is None:  # before levelling: no work for a cloud that cannot fit
        _check_extent(points, cell_size, path, max_cells)
    points, tilt = level(points, config, path)
    if config.crop is not None:
        x0, x1, y0, y1 = config.crop
        inside = (
            (points[:, 0] >= x0) & (points[:, 0] < x1) & (points[:, 1] >= y0) & (points[:, 1] < y1)
        )
        points = points[inside]
        if len(points) < config.min_points:
            raise UsageError(
                f"terrain file {path}: {len(points)} points inside terrain.cloud.crop="
                f"{list(config.crop)}; at least {config.min_points} are needed"
            )
    low, (nx, ny) = _check_extent(points, cell_size, path, max_cells)
    i = np.minimum(((points[:, 0] - low[0]) // cell_size).astype(np.int64), nx - 1)
    j = np.minimum(((points[:, 1] - low[1]) // cell_size).astype(np.int64), ny - 1)
    cell = i * ny + j
    order = np.lexsort((points[:, 2], cell))  # by cell, then by height within the cell
    cell, z = cell[order], points[order, 2]
    starts = np.flatnonzero(np.r_[True, cell[1:] != cell[:-1]])
    counts = np.diff(np.r_[starts, len(cell)])
    if config.statistic is CloudStatistic.max:
        picks = starts + counts - 1
    else:  # the nearest-rank percentile of each cell's sorted heights
        picks = starts + np.floor(config.percentile / 100 * (counts - 1)).astype(np.int64)
    heights = np.full(nx * ny, np.nan)
    heights[cell[starts]] = z[picks]
    return GriddedCloud(heights.reshape(nx, ny), read, len(points), tilt)
