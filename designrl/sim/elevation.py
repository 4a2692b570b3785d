"""GeoTIFF elevation models to a height grid, read by tifffile.

tifffile is a pure-Python reader of the file's bytes with numpy only (rasterio would bring
GDAL and PROJ, tens of MB, for the two things needed here: the pixel size and its unit,
which the GeoTIFF keys state). A projected model in metres gives its own cell size; one
in degrees (a geographic CRS) or in feet is refused, naming the unit, so nobody drives a
robot across a map scaled by 111 km per cell. A model without georeferencing is a plain
grid at ``terrain.file_cell_size``. GDAL's no-data value marks holes.
"""

from __future__ import annotations

import contextlib
import logging
import math
import warnings
from collections.abc import Iterator
from dataclasses import dataclass
from pathlib import Path
from typing import Any, BinaryIO, Final

import numpy as np

from designrl.errors import UsageError, first_line

GEOTIFF_SUFFIXES: Final = (".tif", ".tiff")
GDAL_NODATA_TAG: Final = 42113
METRE: Final = 9001  # EPSG unit code of the metre (GeoTIFF linear and vertical units)
GEOGRAPHIC: Final = 2  # GTModelTypeGeoKey of a latitude/longitude model
# Pixel sizes read from a file, as terrain.file_cell_size allows them from the config.
PIXEL_RANGE_M: Final = (0.001, 10.0)


@dataclass(frozen=True)
class ElevationModel:
    """A GeoTIFF's heights (rows = y, top row = north) and what the file says of them."""

    grid: np.ndarray
    cell_size: float | None  # metres per pixel, if georeferenced
    holes: np.ndarray  # no-data (or non-finite) cells


@contextlib.contextmanager
def _quiet() -> Iterator[None]:
    """tifffile logs what it skips in a damaged file; the one line a refusal gives (or the
    map) is the answer, so its log and warnings are held while it reads."""
    logger = logging.getLogger("tifffile")
    disabled, logger.disabled = logger.disabled, True
    try:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            yield
    finally:
        logger.disabled = disabled


def _unit(value: Any) -> tuple[int, str]:
    """An EPSG unit code and its name from a tifffile GeoKey value (an enum or an int)."""
    return int(value), getattr(value, "name", str(int(value)))


def read_geotiff(handle: BinaryIO, path: Path, max_cells: int) -> ElevationModel:
    """Read the first band of a GeoTIFF; ``UsageError`` in one line for a file that is not
    one, a grid over ``max_cells`` (from the header, before decoding) and a CRS whose
    horizontal or vertical unit is not the metre."""
    import tifffile

    try:
        with _quiet(), tifffile.TiffFile(handle, name=path.name) as tiff:
            page = tiff.pages.first
            shape = tuple(int(n) for n in page.shape)
            if len(shape) == 3 and shape[-1] == 1:
                shape = shape[:2]
            if len(shape) != 2:
                raise UsageError(
                    f"terrain file {path}: a {'x'.join(map(str, shape))} raster; an elevation "
                    "model has one band"
                )
            if math.prod(shape) > max_cells:
                raise UsageError(
                    f"terrain file {path}: {shape[0]}x{shape[1]} pixels is over the limit of "
                    f"{max_cells} cells"
                )
            keys = tiff.geotiff_metadata or {}
            nodata_tag = page.tags.get(GDAL_NODATA_TAG)
            grid = np.asarray(page.asarray(), dtype=np.float64).reshape(shape)
    except UsageError:
        raise
    except Exception as error:  # tifffile on a hostile file: named by type
        raise UsageError(
            f"terrain file {path}: not a readable GeoTIFF ({type(error).__name__}: "
            f"{first_line(error)})"
        ) from None
    try:
        cell_size = _metric_pixel_size(keys, path)
    except (TypeError, ValueError, IndexError) as error:  # keys of the wrong kind or length
        raise UsageError(
            f"terrain file {path}: unreadable GeoTIFF keys ({type(error).__name__}: "
            f"{first_line(error)})"
        ) from None
    holes = ~np.isfinite(grid)
    if nodata_tag is not None:
        try:
            nodata = float(str(nodata_tag.value).strip().rstrip("\x00"))
        except ValueError:
            raise UsageError(
                f"terrain file {path}: no-data value {nodata_tag.value!r} is not a number"
            ) from None
        holes |= grid == nodata
    return ElevationModel(grid, cell_size, holes)


def _metric_pixel_size(keys: dict[str, Any], path: Path) -> float | None:
    model = keys.get("GTModelTypeGeoKey")
    if model is not None and int(model) == GEOGRAPHIC:
        raise UsageError(
            f"terrain file {path}: a geographic CRS (pixel size in degrees); reproject it to "
            "a projected CRS in metres"
        )
    for key, what in (("ProjLinearUnitsGeoKey", "horizontal"), ("VerticalUnitsGeoKey", "height")):
        if key in keys:
            code, name = _unit(keys[key])
            if code != METRE:
                raise UsageError(
                    f"terrain file {path}: {what} unit {name} (EPSG {code}); only metres "
                    f"(EPSG {METRE}) are read"
                )
    scale = keys.get("ModelPixelScale")
    if scale is None:
        if keys.get("ModelTransformation") is not None:
            raise UsageError(
                f"terrain file {path}: georeferenced by a transformation matrix; only a pixel "
                "scale (ModelPixelScale) is read"
            )
        return None
    sx, sy = float(scale[0]), float(scale[1])
    low, high = PIXEL_RANGE_M
    if not (low <= sx <= high and math.isclose(sx, sy, rel_tol=1e-6)):
        raise UsageError(
            f"terrain file {path}: pixels of {sx:g} x {sy:g} m; square pixels of "
            f"{low:g} to {high:g} m are read"
        )
    return sx
