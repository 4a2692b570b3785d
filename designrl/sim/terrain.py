"""Terrains as height maps: generated block courses, height-map files, the observation grid.

A ``HeightMap`` is the one representation: ``heights[i, j]`` is the ground height (m) of the
cell whose centre is at ``x = origin_x + (i + 0.5) * cell_size``,
``y = origin_y + (j + 0.5) * cell_size``. The simulator turns it into collision geometry;
the network sees a max-pooled grid of it.
"""

from __future__ import annotations

import hashlib
import io
import math
import os
import warnings
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import BinaryIO, Final

import numpy as np
from scipy import ndimage

from designrl.config.schema import ObservationConfig, TerrainConfig
from designrl.errors import UsageError, first_line
from designrl.runtime.files import describe_size, open_regular_file
from designrl.sim.elevation import GEOTIFF_SUFFIXES, read_geotiff
from designrl.sim.landforms import landform_ground
from designrl.sim.point_cloud import CLOUD_SUFFIXES, grid_points, read_points

# Grids made for this tool are taken as they are; elevation models and point clouds are
# measurements in a frame of their own, so they are shifted to 0 under the start.
GRID_SUFFIXES = (".npy", ".png", ".txt", ".csv")
FILE_SUFFIXES = GRID_SUFFIXES + GEOTIFF_SUFFIXES + CLOUD_SUFFIXES
# The ground under the start is the median height within this radius (m) of it.
START_RADIUS: Final = 0.25
MAX_FILE_CELLS = 4096 * 4096
# A 4096 x 4096 float64 .npy is 128 MiB and the same grid as CSV about 150 MiB: 256 MiB
# holds the largest map MAX_FILE_CELLS allows and refuses /dev/zero or a stray dump unread.
MAX_FILE_BYTES: Final = 256 << 20
ZIP_MAGIC = b"PK\x03\x04"  # .npz archives (and so any zip) start so
MAX_ABS_HEIGHT = 5.0


@dataclass(frozen=True, eq=False)
class HeightMap:
    """Ground heights on a regular grid (see the module docstring for the convention)."""

    heights: np.ndarray
    cell_size: float
    origin: tuple[float, float]
    # Collision boxes may merge cells within this many metres of each other (a measured
    # map's; a generated course is exact, 0). See ``height_map_to_boxes``.
    merge_tolerance: float = 0.0

    @property
    def shape(self) -> tuple[int, int]:
        return self.heights.shape[0], self.heights.shape[1]

    @property
    def x_range(self) -> tuple[float, float]:
        return self.origin[0], self.origin[0] + self.shape[0] * self.cell_size

    @property
    def y_range(self) -> tuple[float, float]:
        return self.origin[1], self.origin[1] + self.shape[1] * self.cell_size

    @property
    def max_height(self) -> float:
        return float(self.heights.max())

    def key(self) -> str:
        """Content hash: equal keys mean the simulator can keep the terrain it has built."""
        digest = hashlib.sha1(self.heights.tobytes())
        digest.update(np.array([self.cell_size, *self.origin, *self.shape]).tobytes())
        if self.merge_tolerance:  # an exact map's key is what it always was
            digest.update(np.array([self.merge_tolerance]).tobytes())
        return digest.hexdigest()

    def height_at(self, x: float, y: float) -> float:
        """Height of the cell under (x, y); 0 outside the map."""
        return float(self.heights_at(np.array(x), np.array(y), 0.0))

    def heights_at(self, x: np.ndarray, y: np.ndarray, outside: float) -> np.ndarray:
        """Heights of the cells under points (arrays of one shape); ``outside`` off the map."""
        i = np.floor((np.asarray(x) - self.origin[0]) / self.cell_size).astype(int)
        j = np.floor((np.asarray(y) - self.origin[1]) / self.cell_size).astype(int)
        inside = (i >= 0) & (i < self.shape[0]) & (j >= 0) & (j < self.shape[1])
        heights = np.full(np.shape(i), outside, dtype=float)
        heights[inside] = self.heights[i[inside], j[inside]]
        return heights


@dataclass(frozen=True)
class Box:
    """An axis-aligned block: centre (x, y) and size in the ground plane, from z0 to z1."""

    x: float
    y: float
    size_x: float
    size_y: float
    z0: float
    z1: float


def poisson_disc(
    rng: np.random.Generator, width: float, height: float, radius: float, attempts: int = 30
) -> np.ndarray:
    """Bridson's Poisson-disc sampling: points in [0, width) x [0, height), pairwise >= radius.

    The ``attempts`` candidates around an active point are tested together against the
    5 x 5 grid neighbourhood, which keeps course generation cheap enough to run once per
    training episode.
    """
    cell = radius / np.sqrt(2)
    grid_w, grid_h = int(np.ceil(width / cell)), int(np.ceil(height / cell))
    # Two cells of padding on each side so neighbourhood slices never leave the grid.
    grid = -np.ones((grid_w + 4, grid_h + 4), dtype=np.int64)
    points = np.empty((grid_w * grid_h + 1, 2), dtype=np.float64)
    count = 0
    offsets = np.arange(-2, 3)

    def add(px: float, py: float) -> None:
        nonlocal count
        grid[int(px / cell) + 2, int(py / cell) + 2] = count
        points[count] = px, py
        active.append(count)
        count += 1

    active: list[int] = []
    add(rng.uniform(0, width), rng.uniform(0, height))
    while active:
        pick = int(rng.integers(len(active)))
        cx, cy = points[active[pick]]
        angle = rng.uniform(0, 2 * np.pi, attempts)
        distance = rng.uniform(radius, 2 * radius, attempts)
        px = cx + distance * np.cos(angle)
        py = cy + distance * np.sin(angle)
        inside = (px >= 0) & (px < width) & (py >= 0) & (py < height)
        px, py = px[inside], py[inside]
        if px.size:
            gx = (px / cell).astype(np.int64) + 2
            gy = (py / cell).astype(np.int64) + 2
            near = grid[
                gx[:, None, None] + offsets[None, :, None],
                gy[:, None, None] + offsets[None, None, :],
            ].reshape(px.size, -1)
            taken = near >= 0
            neighbours = points[np.where(taken, near, 0)]
            d2 = (neighbours[..., 0] - px[:, None]) ** 2 + (neighbours[..., 1] - py[:, None]) ** 2
            ok = ~np.any(taken & (d2 < radius * radius), axis=1)
            if ok.any():
                first = int(np.argmax(ok))
                add(float(px[first]), float(py[first]))
                continue
        active.pop(pick)
    return points[:count].copy()


def _check_range(name: str, values: list[float], low: float, high: float) -> tuple[float, float]:
    if len(values) != 2 or not values[0] <= values[1]:
        raise UsageError(f"terrain.{name}={values}: expected [low, high] with low <= high")
    if values[0] < low or values[1] > high:
        raise UsageError(f"terrain.{name}={values}: values must lie in [{low}, {high}]")
    return float(values[0]), float(values[1])


def generate_height_map(config: TerrainConfig) -> HeightMap:
    """A block course drawn deterministically from ``config.seed``, on the ground of a
    landform for a ``terrain.landform.share`` of the seeds (``designrl.sim.landforms``)."""
    h_low, h_high = _check_range("max_block_height", config.max_block_height, 0.0, 2.0)
    d_low, d_high = _check_range("min_block_distance", config.min_block_distance, 0.05, 50.0)
    s_low, s_high = _check_range("block_size", config.block_size, 0.01, 20.0)
    f_low, f_high = _check_range("block_height_fraction", config.block_height_fraction, 0.0, 1.0)
    if config.cell_size <= 0 or config.length <= 0 or config.width <= 0:
        raise UsageError("terrain.cell_size, length and width must be positive")
    nx = round(config.length / config.cell_size)
    ny = round(config.width / config.cell_size)
    origin = (config.x_start, -ny * config.cell_size / 2)
    heights = np.zeros((nx, ny), dtype=np.float32)
    rng = np.random.default_rng(config.seed)
    max_height = rng.uniform(h_low, h_high)
    min_distance = rng.uniform(d_low, d_high)
    landform = landform_ground(config.landform, config.seed, (nx, ny), config.cell_size, origin)
    if max_height <= 0:
        return _on_ground(heights, landform, config.cell_size, origin)
    centres = poisson_disc(rng, nx * config.cell_size, ny * config.cell_size, min_distance)
    centres += np.array(origin)
    cell = config.cell_size
    for cx, cy in centres:
        size_x, size_y = rng.uniform(s_low, s_high, size=2)
        height = max_height * rng.uniform(f_low, f_high)
        # Blocks touching the start disc are dropped so every trial starts on the floor.
        near_x = max(abs(cx) - size_x / 2, 0.0)
        near_y = max(abs(cy) - size_y / 2, 0.0)
        if near_x**2 + near_y**2 < config.start_clearance**2:
            continue
        # Cells whose centres lie inside the block.
        i0 = max(int(np.ceil((cx - size_x / 2 - origin[0]) / cell - 0.5)), 0)
        i1 = min(int(np.floor((cx + size_x / 2 - origin[0]) / cell - 0.5)) + 1, nx)
        j0 = max(int(np.ceil((cy - size_y / 2 - origin[1]) / cell - 0.5)), 0)
        j1 = min(int(np.floor((cy + size_y / 2 - origin[1]) / cell - 0.5)) + 1, ny)
        if i0 < i1 and j0 < j1:
            block = heights[i0:i1, j0:j1]
            np.maximum(block, height, out=block)
    return _on_ground(heights, landform, config.cell_size, origin)


def _on_ground(
    blocks: np.ndarray,
    landform: tuple[np.ndarray, str] | None,
    cell: float,
    origin: tuple[float, float],
) -> HeightMap:
    """Blocks standing on a landform's ground (each block's top follows the ground)."""
    heights = blocks if landform is None else blocks + landform[0]
    return HeightMap(heights.astype(np.float32), cell, origin)


def _read_npy(handle: BinaryIO, path: Path, size: int, max_cells: int) -> np.ndarray:
    """An ``.npy`` array, refused by its header (dtype, cell count, data size) before the
    data is read."""

    def refuse(reason: str) -> UsageError:
        return UsageError(f"terrain file {path}: not a plain numeric .npy array ({reason})")

    if handle.read(len(ZIP_MAGIC)) == ZIP_MAGIC:
        raise UsageError(f"terrain file {path}: an .npz archive, not a single .npy array")
    handle.seek(0)
    try:
        version = np.lib.format.read_magic(handle)
        if version == (1, 0):
            shape, _, dtype = np.lib.format.read_array_header_1_0(handle)
        elif version == (2, 0):
            shape, _, dtype = np.lib.format.read_array_header_2_0(handle)
        else:
            raise refuse(f"format version {version[0]}.{version[1]} is not supported")
    except UsageError:
        raise
    except Exception as error:
        # The header is a Python literal that numpy tokenizes and evaluates: on garbage that
        # raises ValueError, SyntaxError, tokenize.TokenError, ...: named by type.
        raise refuse(
            f"{type(error).__name__}: {first_line(error)}" if size else "empty file"
        ) from None
    if dtype.hasobject or dtype.fields is not None or dtype.kind not in "fiub":
        raise refuse(f"dtype {dtype} is not numeric")
    if any(side < 0 for side in shape):
        raise refuse(f"shape {shape}")
    cells = math.prod(shape)
    if cells > max_cells:
        raise UsageError(f"terrain file {path}: {cells} cells is over the limit of {max_cells}")
    data = size - handle.tell()
    if data < cells * dtype.itemsize:
        raise refuse(
            f"truncated: its header describes {shape} of {dtype}, {cells * dtype.itemsize} "
            f"bytes, the file holds {data}"
        )
    handle.seek(0)
    try:
        grid = np.lib.format.read_array(handle, allow_pickle=False)
    except Exception as error:  # numpy's reader on a hostile file: named by type
        raise refuse(f"{type(error).__name__}: {first_line(error)}") from None
    return np.asarray(grid, dtype=np.float64)


def _read_png(handle: BinaryIO, path: Path, max_cells: int) -> np.ndarray:
    """A grayscale reading of a PNG image in [0, 1], refused by its header's size first."""
    from PIL import Image, UnidentifiedImageError

    try:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")  # DecompressionBombWarning: the size is checked
            with Image.open(handle, formats=["PNG"]) as image:
                if image.width * image.height > max_cells:
                    raise UsageError(
                        f"terrain file {path}: {image.width}x{image.height} pixels is over the "
                        f"limit of {max_cells} cells"
                    )
                pixels = np.asarray(image.convert("L"), dtype=np.float64)
    except UsageError:
        raise
    except UnidentifiedImageError:
        raise UsageError(f"terrain file {path}: not a readable PNG image (not PNG data)") from None
    except Exception as error:
        # PIL on a hostile file raises UnidentifiedImageError, OSError, SyntaxError,
        # ValueError, struct.error, DecompressionBombError (a tiny file whose header claims
        # billions of pixels), ...: named by type.
        raise UsageError(
            f"terrain file {path}: not a readable PNG image ({type(error).__name__}: "
            f"{first_line(error)})"
        ) from None
    return pixels / 255.0


def _read_text(handle: BinaryIO, path: Path, suffix: str, max_cells: int) -> np.ndarray:
    """A text grid; refused by a count of its rows and columns before it is parsed."""
    data = handle.read(MAX_FILE_BYTES + 1)
    if len(data) > MAX_FILE_BYTES:  # it grew after it was checked
        raise UsageError(
            f"terrain file {path}: over the {describe_size(MAX_FILE_BYTES)} limit for a "
            "height-map file"
        )
    text = data.decode(errors="replace")
    del data
    delimiter = "," if suffix == ".csv" or ("," in text) else None
    first = next((line for line in io.StringIO(text) if line.strip()), "")
    # At least the grid's rows (blank lines aside; comment lines count).
    rows = text.count("\n") + (not text.endswith("\n")) - text.count("\n\n")
    columns = len(first.split(delimiter))
    if rows * columns > max_cells:
        raise UsageError(
            f"terrain file {path}: about {rows} rows of {columns} values is over the limit of "
            f"{max_cells} cells"
        )
    try:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")  # an empty file: reported below as no grid
            return np.loadtxt(io.StringIO(text), delimiter=delimiter, dtype=np.float64, ndmin=2)
    except ValueError as error:  # numpy's own words: "could not convert string ..."
        raise UsageError(f"terrain file {path}: not a numeric grid ({first_line(error)})") from None
    except Exception as error:  # anything else numpy's parser raises on garbage, by type
        raise UsageError(
            f"terrain file {path}: not a numeric grid ({type(error).__name__}: {first_line(error)})"
        ) from None


def _read_grid(handle: BinaryIO, path: Path, size: int, max_cells: int) -> np.ndarray:
    """Read a file into a float grid, rows = y (top row = largest y), columns = x."""
    suffix = path.suffix.lower()
    if suffix == ".npy":
        return _read_npy(handle, path, size, max_cells)
    if suffix == ".png":
        return _read_png(handle, path, max_cells)
    return _read_text(handle, path, suffix, max_cells)


@dataclass(frozen=True, eq=False)
class FileMap:
    """A terrain file read as a whole map, before it is made a course: ``heights[i, j]``
    with ``i`` along x (east, the file's columns) and ``j`` along y (north), both from the
    map's lower-left corner, holes filled and ``file_height_scale`` applied."""

    heights: np.ndarray
    cell_size: float
    measured: bool  # an elevation model or a point cloud: heights in a frame of their own
    notes: tuple[str, ...]  # what was done to make it a grid
    path: Path

    @property
    def size_m(self) -> tuple[float, float]:
        return self.heights.shape[0] * self.cell_size, self.heights.shape[1] * self.cell_size


def read_file_map(config: TerrainConfig, max_cells: int = MAX_FILE_CELLS) -> FileMap:
    """Read ``config.file`` as a whole map; rejects anything that is not a finite 2-D grid,
    grids over ``max_cells`` (``.npy``, ``.png`` and GeoTIFF by their headers, text by its
    rows and columns, clouds by their extent, before decoding or gridding), and, from
    ``os.stat`` before reading, anything that is not a regular file (a directory, FIFO,
    device or a symlink to one) or is over ``MAX_FILE_BYTES``."""
    assert config.file is not None
    path = Path(config.file).expanduser()
    suffix = path.suffix.lower()
    if suffix not in FILE_SUFFIXES:
        raise UsageError(
            f"terrain file {path}: unknown format {path.suffix!r} "
            f"(allowed: {', '.join(FILE_SUFFIXES)})"
        )
    if config.file_cell_size <= 0:
        raise UsageError(f"terrain.file_cell_size={config.file_cell_size}: must be positive")
    cell = config.file_cell_size
    notes: list[str] = []
    holes: np.ndarray | None = None
    with open_regular_file(path, "terrain file", "height-map file", MAX_FILE_BYTES) as handle:
        if suffix in CLOUD_SUFFIXES:
            gridded = grid_points(read_points(handle, path), cell, config.cloud, path, max_cells)
            notes.append(gridded.describe(cell))
            heights = gridded.heights
            _check_shape(heights, path)
            holes = np.isnan(heights)
        elif suffix in GEOTIFF_SUFFIXES:
            model = read_geotiff(handle, path, max_cells)
            if model.cell_size is not None:
                cell = model.cell_size
            notes.append(
                f"{model.grid.shape[1]} x {model.grid.shape[0]} elevation cells of {cell:g} m"
                + (" (from the file)" if model.cell_size is not None else "")
            )
            _check_shape(model.grid, path)
            heights, holes = np.flipud(model.grid).T, np.flipud(model.holes).T
        else:
            size = os.fstat(handle.fileno()).st_size
            grid = _read_grid(handle, path, size, max_cells)
            _check_shape(grid, path)
            heights = np.flipud(grid).T
    if heights.size > max_cells:
        raise UsageError(
            f"terrain file {path}: {heights.size} cells is over the limit of {max_cells}"
        )
    if holes is not None:
        heights = _fill_holes(heights, holes, config.file_max_holes, path, notes)
    heights = heights * config.file_height_scale
    if not np.all(np.isfinite(heights)):
        raise UsageError(f"terrain file {path}: contains non-finite heights (NaN or inf)")
    return FileMap(heights, cell, holes is not None, tuple(notes), path)


def course_from(
    file_map: FileMap, heights: np.ndarray, config: TerrainConfig, notes: list[str]
) -> HeightMap:
    """A course of ``heights`` (cut from ``file_map``, or all of it) with the file's cell:
    x from ``config.x_start``, y centred, a measured map shifted to 0 under the start."""
    cell = file_map.cell_size
    origin = (config.x_start, -heights.shape[1] * cell / 2)
    if file_map.measured:
        ground = ground_under_start(heights, cell, origin)
        heights = heights - ground
        notes.append(f"shifted by {-ground:+.3f} m so the ground under the start is 0")
    path = file_map.path
    if np.abs(heights).max() > MAX_ABS_HEIGHT:
        raise UsageError(
            f"terrain file {path}: heights up to {np.abs(heights).max():.3g} m; allowed |h| <= "
            f"{MAX_ABS_HEIGHT} m (check terrain.file_height_scale)"
        )
    height_map = HeightMap(
        np.ascontiguousarray(heights, dtype=np.float32),
        cell,
        origin,
        merge_tolerance=config.file_merge_tolerance,
    )
    x0, x1 = height_map.x_range
    if not x0 < 0 < x1:
        raise UsageError(
            f"terrain file {path}: course spans x in [{x0:.2f}, {x1:.2f}] m, which does not "
            f"contain the start x=0 (terrain.x_start={config.x_start})"
        )
    return height_map


def load_height_map(
    config: TerrainConfig,
    max_cells: int = MAX_FILE_CELLS,
    report: Callable[[str], None] | None = None,
) -> HeightMap:
    """The course of ``config.file`` (see ``read_file_map`` for what is refused): the whole
    map from ``x_start``. ``report`` hears what was done to a measured map (gridding,
    holes filled, the shift to the start)."""
    file_map = read_file_map(config, max_cells)
    notes = list(file_map.notes)
    height_map = course_from(file_map, file_map.heights, config, notes)
    if report is not None and notes:
        report(f"terrain file {file_map.path}: {'; '.join(notes)}")
    return height_map


def _check_shape(grid: np.ndarray, path: Path) -> None:
    if grid.ndim != 2 or min(grid.shape) < 2:
        raise UsageError(
            f"terrain file {path}: shape {grid.shape} is not a 2-D grid of at least 2 x 2 cells"
        )


def _fill_holes(
    heights: np.ndarray, holes: np.ndarray, allowed: float, path: Path, notes: list[str]
) -> np.ndarray:
    """Each hole takes the height of the nearest known cell; refused over ``allowed``."""
    fraction = float(holes.mean())
    if fraction > allowed or holes.all():
        raise UsageError(
            f"terrain file {path}: {100 * fraction:.0f} % of the cells have no height "
            f"(allowed: terrain.file_max_holes={allowed}); use larger cells or a crop"
        )
    notes.append(f"{100 * fraction:.1f} % of the cells had no height (filled from the nearest)")
    if fraction == 0:
        return heights
    nearest = ndimage.distance_transform_edt(holes, return_distances=False, return_indices=True)
    return np.asarray(heights[nearest[0], nearest[1]])


def ground_under_start(heights: np.ndarray, cell: float, origin: tuple[float, float]) -> float:
    """The median height of the cells within ``START_RADIUS`` of the start (0, 0)."""
    x = origin[0] + (np.arange(heights.shape[0]) + 0.5) * cell
    y = origin[1] + (np.arange(heights.shape[1]) + 0.5) * cell
    near = x[:, None] ** 2 + y[None, :] ** 2 <= max(START_RADIUS, cell) ** 2
    if not near.any():  # the start lies off the map: refused by the caller's x check
        return 0.0
    return float(np.median(heights[near]))


def make_height_map(
    config: TerrainConfig, report: Callable[[str], None] | None = None
) -> HeightMap:
    """The terrain a config names: its file when set (``report``: see ``load_height_map``),
    else a generated course."""
    return load_height_map(config, report=report) if config.file else generate_height_map(config)


def height_map_to_boxes(height_map: HeightMap) -> tuple[list[Box], float]:
    """Box decomposition: greedy maximal rectangles of heights within the map's
    ``merge_tolerance`` of the rectangle's first cell, each box as high as the middle of its
    cells' range, so every cell lies within the tolerance of its box's top (0: exact, equal
    heights only).

    Returns the boxes and the floor level (the lowest height, at most 0); the floor itself
    is one slab the simulator adds separately, and cells within the tolerance of it are left
    to it.
    """
    heights = height_map.heights
    tolerance = height_map.merge_tolerance
    floor = min(float(heights.min()), 0.0)
    nx, ny = heights.shape
    used = heights <= floor + tolerance
    boxes: list[Box] = []
    cell = height_map.cell_size
    ox, oy = height_map.origin
    for i in range(nx):
        row_used = used[i]
        if row_used.all():
            continue
        for j in np.flatnonzero(~row_used):
            if used[i, j]:
                continue
            value = heights[i, j]
            low, high = value - tolerance, value + tolerance
            j_end = j
            while (
                j_end + 1 < ny and not used[i, j_end + 1] and low <= heights[i, j_end + 1] <= high
            ):
                j_end += 1
            i_end = i
            while i_end + 1 < nx:
                span = heights[i_end + 1, j : j_end + 1]
                if used[i_end + 1, j : j_end + 1].any() or np.any((span < low) | (span > high)):
                    break
                i_end += 1
            used[i : i_end + 1, j : j_end + 1] = True
            block = heights[i : i_end + 1, j : j_end + 1]
            top = float(value) if tolerance == 0 else float(block.min() + block.max()) / 2
            boxes.append(
                Box(
                    x=ox + (i + i_end + 1) * cell / 2,
                    y=oy + (j + j_end + 1) * cell / 2,
                    size_x=(i_end - i + 1) * cell,
                    size_y=(j_end - j + 1) * cell,
                    z0=floor,
                    z1=top,
                )
            )
    return boxes, floor


def observation_grid(height_map: HeightMap, config: ObservationConfig) -> np.ndarray:
    """The network's fixed-size view: the maximum height in each observation cell.

    Max-pooling keeps a thin tall block visible however coarse the grid; area outside the
    height map reads as floor (0).
    """
    nx, ny = config.shape
    x0, x1 = config.x_range
    y0, y1 = config.y_range
    if nx < 1 or ny < 1 or not x0 < x1 or not y0 < y1:
        raise UsageError(f"terrain.observation {config}: needs a positive shape and ranges")
    cell = height_map.cell_size
    centres_x = height_map.origin[0] + (np.arange(height_map.shape[0]) + 0.5) * cell
    centres_y = height_map.origin[1] + (np.arange(height_map.shape[1]) + 0.5) * cell
    bin_x = np.floor((centres_x - x0) / (x1 - x0) * nx).astype(np.int64)
    bin_y = np.floor((centres_y - y0) / (y1 - y0) * ny).astype(np.int64)
    keep_x = (bin_x >= 0) & (bin_x < nx)
    keep_y = (bin_y >= 0) & (bin_y < ny)
    grid = np.full((nx, ny), -np.inf, dtype=np.float32)
    sub = height_map.heights[np.ix_(keep_x, keep_y)]
    bx, by = np.meshgrid(bin_x[keep_x], bin_y[keep_y], indexing="ij")
    np.maximum.at(grid, (bx.ravel(), by.ravel()), sub.ravel())
    # Cells that no map cell falls in (a grid finer than the map, or off the map) read the
    # height under their centre.
    for i, j in zip(*np.nonzero(np.isneginf(grid)), strict=True):
        grid[i, j] = height_map.height_at(
            x0 + (i + 0.5) * (x1 - x0) / nx, y0 + (j + 0.5) * (y1 - y0) / ny
        )
    return grid
