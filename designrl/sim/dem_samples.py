"""Real terrain for held-out checks: patches of the digital elevation models that ship with
matplotlib as sample data (installed with it, no download), made into courses.

A patch is a window of a DEM whose ground size has the course's aspect (16 m x 4 m: about
4 to 1). It is detrended (the least-squares plane through it removed: a course is level on
average), resampled bilinearly onto the course's grid, and its heights scaled so that the
spread between its 1st and 99th percentile is ``relief`` metres. Scaling heights by the
same factor as the ground (a 3 km window onto 16 m) would keep the real slopes, up to 30
degrees here, which no design in this space climbs; ``relief`` sets how rough the patch is
for the robot instead, and each patch reports its steepest slope after scaling.

The files are read with ``numpy.load(allow_pickle=False)``. None of these patches is used
in training (which sees generated block courses only).
"""

from __future__ import annotations

import sys
from dataclasses import dataclass
from pathlib import Path

import numpy as np
from scipy import ndimage

from designrl.config.schema import TerrainConfig
from designrl.sim.terrain import FileMap, HeightMap, course_from

EARTH_M_PER_DEGREE = 111_320.0
MAX_RELIEF = 2.0


@dataclass(frozen=True)
class DemSource:
    """A sample DEM: its file in matplotlib's sample data, the array of heights in it, and
    its cell size in degrees of longitude and latitude at its centre latitude."""

    file: str
    array: str
    cell_deg: tuple[float, float]
    latitude: float
    credit: str

    def cell_m(self) -> tuple[float, float]:
        """Ground size of a cell (east, north) in metres."""
        east = self.cell_deg[0] * EARTH_M_PER_DEGREE * np.cos(np.radians(self.latitude))
        return float(east), float(self.cell_deg[1] * EARTH_M_PER_DEGREE)


SOURCES = {
    # USGS 3 arc-second DEM of the Jacksboro fault, Tennessee (rows run north to south).
    "jacksboro": DemSource(
        "jacksboro_fault_dem.npz", "elevation", (1 / 1200, 1 / 1200), 36.6, "USGS via matplotlib"
    ),
    # Topography and bathymetry off Vancouver Island (rows run south to north); the patches
    # below lie on land in the Coast Mountains.
    "topobathy": DemSource(
        "topobathy.npz", "topo", (1 / 30, 0.02229), 49.0, "ETOPO-like grid via matplotlib"
    ),
}


@dataclass(frozen=True)
class DemPatch:
    """A window of a sample DEM: ``rows`` x ``cols`` cells from (row, col)."""

    name: str
    source: str
    row: int
    col: int
    rows: int
    cols: int


# Windows of about 4:1 on the ground (jacksboro: 40 x 8 cells of 74 m x 93 m; topobathy:
# 24 x 6 cells of 2.4 km x 2.5 km), spread over the maps and disjoint.
PATCHES = (
    DemPatch("jacksboro-nw", "jacksboro", 40, 40, 8, 40),
    DemPatch("jacksboro-ne", "jacksboro", 40, 320, 8, 40),
    DemPatch("jacksboro-c", "jacksboro", 160, 180, 8, 40),
    DemPatch("jacksboro-sw", "jacksboro", 280, 40, 8, 40),
    DemPatch("jacksboro-se", "jacksboro", 280, 320, 8, 40),
    DemPatch("coast-mountains", "topobathy", 70, 94, 6, 24),
)


def sample_path(source: DemSource) -> Path:
    """The sample file, as installed with matplotlib."""
    import matplotlib  # only here: the simulator does not need it otherwise

    return Path(matplotlib.get_data_path()) / "sample_data" / source.file


def read_window(patch: DemPatch) -> tuple[np.ndarray, tuple[float, float], Path]:
    """The patch's raw heights as ``[i, j]`` = (east, north) in metres, its cell size
    (east, north) in metres, and the file it came from."""
    source = SOURCES[patch.source]
    path = sample_path(source)
    with np.load(path, allow_pickle=False) as archive:
        grid = np.asarray(archive[source.array], dtype=np.float64)
    window = grid[patch.row : patch.row + patch.rows, patch.col : patch.col + patch.cols]
    if window.shape != (patch.rows, patch.cols):
        raise ValueError(f"patch {patch.name}: window outside the {grid.shape} grid")
    if patch.source == "jacksboro":  # rows north to south: make j run north
        window = window[::-1]
    return window.T, source.cell_m(), path


def detrend(heights: np.ndarray, cell: tuple[float, float]) -> np.ndarray:
    """Heights less their least-squares plane."""
    i, j = np.meshgrid(
        np.arange(heights.shape[0]) * cell[0], np.arange(heights.shape[1]) * cell[1], indexing="ij"
    )
    design = np.column_stack([i.ravel(), j.ravel(), np.ones(i.size)])
    coefficients, *_ = np.linalg.lstsq(design, heights.ravel(), rcond=None)
    plane = (design @ coefficients).reshape(heights.shape)
    return np.asarray(heights - plane)


def patch_course(
    patch: DemPatch, terrain: TerrainConfig, relief: float
) -> tuple[HeightMap, dict[str, float]]:
    """The patch as a course of ``terrain``'s length, width and cell size, with ``relief``
    metres between its 1st and 99th height percentile; and what it is like (the ground
    size it was cut from, its steepest slope and its largest height above the start)."""
    if not 0 < relief <= MAX_RELIEF:  # NaN fails too
        raise ValueError(f"relief={relief}: must be above 0 and at most {MAX_RELIEF:g} m")
    raw, cell_m, path = read_window(patch)
    flat = detrend(raw, cell_m)
    nx = max(2, round(terrain.length / terrain.cell_size))
    ny = max(2, round(terrain.width / terrain.cell_size))
    # Course cell centres in the window's cell coordinates (window cell centres at 0..n-1).
    u = (np.arange(nx) + 0.5) / nx * raw.shape[0] - 0.5
    v = (np.arange(ny) + 0.5) / ny * raw.shape[1] - 0.5
    uu, vv = np.meshgrid(u, v, indexing="ij")
    resampled = ndimage.map_coordinates(flat, [uu, vv], order=1, mode="nearest")
    spread = float(np.percentile(resampled, 99) - np.percentile(resampled, 1))
    heights = resampled * (relief / spread) if spread > 0 else resampled
    file_map = FileMap(heights, terrain.cell_size, True, (), path)
    course = course_from(file_map, heights, terrain, [])
    gx, gy = np.gradient(course.heights.astype(np.float64), course.cell_size)
    about = {
        "window_m": round(raw.shape[0] * cell_m[0]),
        "max_slope_deg": round(float(np.degrees(np.arctan(np.hypot(gx, gy).max()))), 1),
        "max_height_m": round(float(course.heights.max()), 3),
        "min_height_m": round(float(course.heights.min()), 3),
    }
    return course, about


def main(argv: list[str]) -> int:
    """``python -m designrl.sim.dem_samples <patch> <relief> <out.npy>``: write a patch as
    a height grid that ``terrain.file`` reads (rows are y, the top row the largest y)."""
    names = {p.name: p for p in PATCHES}
    if len(argv) != 3 or argv[0] not in names:
        print(
            "usage: python -m designrl.sim.dem_samples <patch> <relief m> <out.npy>; "
            f"patches: {', '.join(names)}",
            file=sys.stderr,
        )
        return 2
    try:
        relief = float(argv[1])
    except ValueError:
        print(f"relief={argv[1]!r}: not a number (metres, above 0)", file=sys.stderr)
        return 2
    try:
        course, about = patch_course(names[argv[0]], TerrainConfig(), relief)
    except ValueError as error:
        print(error, file=sys.stderr)
        return 2
    np.save(argv[2], np.flipud(course.heights.T))
    print(f"{argv[2]}: {argv[0]} at {relief:g} m relief, {about}")
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
