"""A route across a map, cut into courses.

A route is a polyline of waypoints in metres from the map's lower-left corner (x east along
the file's columns, y north), or a start, a heading and a length. It is cut into segments
of the distance a course runs ahead of its start (``terrain.length + terrain.x_start``,
15 m by default), the last one moved back to end at the route's end. Each segment's
window, rotated so the segment's chord runs along +x, is a course like any other:
``terrain.length`` x ``terrain.width`` with the start at x = 0.

Route files are YAML (``.yaml``/``.yml``) or GeoJSON (``.geojson``/``.json``), read as data
(``yaml.safe_load``, ``json``), never executed::

    waypoints: [[2, 3], [30, 3], [45, 20]]      # or:
    start: [2, 3]
    heading_deg: 30                             # counter-clockwise from +x (east)
    length: 40                                  # metres (default: one course)

GeoJSON: a ``LineString`` (a geometry, a Feature or the first in a FeatureCollection), or a
``Point`` with ``heading_deg`` (and ``length``) among its properties.
"""

from __future__ import annotations

import json
import math
import reprlib
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Final

import numpy as np
import yaml

from designrl.config.schema import TerrainConfig
from designrl.errors import UsageError, first_line
from designrl.runtime.files import open_regular_file
from designrl.sim.terrain import MAX_FILE_CELLS, FileMap, HeightMap, course_from

ROUTE_SUFFIXES: Final = (".yaml", ".yml", ".geojson", ".json")
MAX_ROUTE_BYTES: Final = 1 << 20
MAX_WAYPOINTS: Final = 10_000
MAX_ROUTE_M: Final = 100_000.0


@dataclass(frozen=True)
class Route:
    """Waypoints (n >= 2, in map metres) and where they came from."""

    waypoints: np.ndarray
    source: Path

    @property
    def length_m(self) -> float:
        return float(np.linalg.norm(np.diff(self.waypoints, axis=0), axis=1).sum())


@dataclass(frozen=True, eq=False)
class Segment:
    """One course of a route: where it starts on the map, which way it runs, how much of
    the route it covers, and its window as a course."""

    index: int
    start: tuple[float, float]
    end: tuple[float, float]
    heading_deg: float
    length_m: float
    height_map: HeightMap
    off_map: float  # fraction of the window beyond the map (edge heights extended)


def _refuse(path: Path, why: str) -> UsageError:
    return UsageError(f"route {path}: {why}")


_SHOWN = reprlib.Repr()
_SHOWN.maxstring = _SHOWN.maxother = 40
_SHOWN.maxlist = _SHOWN.maxdict = 4
_SHOWN.maxlevel = 2


def _shown(value: Any) -> str:
    """A value from the file, short: a YAML alias tree must not become a huge message."""
    return _SHOWN.repr(value)


def _point(value: Any, path: Path, what: str) -> list[float]:
    try:
        ok = (
            isinstance(value, list | tuple)
            and len(value) in (2, 3)
            and all(isinstance(v, int | float) and not isinstance(v, bool) for v in value)
            and all(math.isfinite(float(v)) for v in value)
        )
    except OverflowError:  # an integer of hundreds of digits
        ok = False
    if not ok:
        raise _refuse(path, f"{what} {_shown(value)} is not a point [x, y] of finite metres")
    return [float(value[0]), float(value[1])]


def _number(value: Any, path: Path, key: str, low: float, high: float) -> float:
    if isinstance(value, bool) or not isinstance(value, int | float) or not low <= value <= high:
        raise _refuse(path, f"{key}={_shown(value)}: expected a number in [{low:g}, {high:g}]")
    return float(value)


def _from_geojson(data: Any, path: Path) -> dict[str, Any]:
    """A GeoJSON geometry, Feature or FeatureCollection as the YAML form's keys."""
    if isinstance(data, dict) and data.get("type") == "FeatureCollection":
        features = data.get("features") or []
        if not isinstance(features, list) or not features:
            raise _refuse(path, "a FeatureCollection without features")
        data = next(
            (
                f
                for f in features
                if isinstance(f, dict) and _geometry(f).get("type") == "LineString"
            ),
            features[0],
        )
    properties = data.get("properties") or {} if isinstance(data, dict) else {}
    geometry = _geometry(data)
    kind = geometry.get("type")
    if kind == "LineString":
        return {"waypoints": geometry.get("coordinates")}
    if kind == "Point" and isinstance(properties, dict):
        return {"start": geometry.get("coordinates"), **properties}
    raise _refuse(
        path, f"GeoJSON {_shown(kind)}: expected a LineString, or a Point with heading_deg"
    )


def _geometry(data: Any) -> dict[str, Any]:
    if isinstance(data, dict) and data.get("type") == "Feature":
        data = data.get("geometry")
    return data if isinstance(data, dict) else {}


def load_route(path_text: str, default_length: float) -> Route:
    """Read a route file (see the module docstring); one line for anything else."""
    path = Path(path_text).expanduser()
    suffix = path.suffix.lower()
    if suffix not in ROUTE_SUFFIXES:
        raise _refuse(
            path, f"unknown format {path.suffix!r} (allowed: {', '.join(ROUTE_SUFFIXES)})"
        )
    with open_regular_file(path, "route", "route file", MAX_ROUTE_BYTES) as handle:
        text = handle.read()
    try:
        data = json.loads(text) if suffix in (".geojson", ".json") else yaml.safe_load(text)
    except (ValueError, yaml.YAMLError) as error:
        raise _refuse(path, f"not readable ({type(error).__name__}: {first_line(error)})") from None
    if suffix in (".geojson", ".json") or (isinstance(data, dict) and "type" in data):
        data = _from_geojson(data, path)
    if not isinstance(data, dict):
        raise _refuse(path, "expected waypoints, or start and heading_deg")
    if "waypoints" in data:
        waypoints = data["waypoints"]
        if not isinstance(waypoints, list) or not 2 <= len(waypoints) <= MAX_WAYPOINTS:
            raise _refuse(path, f"waypoints: expected a list of 2 to {MAX_WAYPOINTS} points")
        points = np.array([_point(p, path, "waypoint") for p in waypoints])
    elif "start" in data and "heading_deg" in data:
        start = np.array(_point(data["start"], path, "start"))
        heading = math.radians(_number(data["heading_deg"], path, "heading_deg", -360, 360))
        length = _number(data.get("length", default_length), path, "length", 0.01, MAX_ROUTE_M)
        points = np.array(
            [start, start + length * np.array([math.cos(heading), math.sin(heading)])]
        )
    else:
        raise _refuse(path, "expected waypoints, or start and heading_deg")
    # A waypoint repeated in place adds no direction.
    keep = np.r_[True, np.linalg.norm(np.diff(points, axis=0), axis=1) > 1e-9]
    points = points[keep]
    route = Route(points, path)
    if len(points) < 2:
        raise _refuse(path, "all waypoints are the same point")
    if route.length_m > MAX_ROUTE_M:
        raise _refuse(path, f"{route.length_m:.0f} m long; at most {MAX_ROUTE_M:.0f} m")
    return route


def _along(points: np.ndarray, cumulative: np.ndarray, s: float) -> np.ndarray:
    """The point at arc length ``s`` along the polyline."""
    k = int(np.clip(np.searchsorted(cumulative, s, side="right") - 1, 0, len(points) - 2))
    span = cumulative[k + 1] - cumulative[k]
    t = 0.0 if span == 0 else (s - cumulative[k]) / span
    return np.asarray(points[k] + t * (points[k + 1] - points[k]))


def route_segments(file_map: FileMap, route: Route, config: TerrainConfig) -> list[Segment]:
    """Cut ``route`` across ``file_map`` into courses of ``config``'s size (see the module
    docstring); a window part beyond the map takes the heights of the map's edge, and a
    window more than ``config.file_max_holes`` beyond it is refused."""
    step = config.length + config.x_start
    if step <= 0:
        raise UsageError(
            f"terrain.x_start={config.x_start}: a course must run ahead of its start to "
            "follow a route"
        )
    cell = file_map.cell_size
    lengths = np.linalg.norm(np.diff(route.waypoints, axis=0), axis=1)
    cumulative = np.r_[0.0, np.cumsum(lengths)]
    total = float(cumulative[-1])
    nu = max(2, round(config.length / cell))
    nv = max(2, round(config.width / cell))
    if nu * nv > MAX_FILE_CELLS:
        raise UsageError(
            f"terrain.length={config.length:g} x terrain.width={config.width:g} m at the map's "
            f"{cell:g} m cells is {nu * nv:,} cells a course, over the limit of {MAX_FILE_CELLS:,}"
        )
    u = config.x_start + (np.arange(nu) + 0.5) * cell
    v = -nv * cell / 2 + (np.arange(nv) + 0.5) * cell
    nx, ny = file_map.heights.shape
    segments = []
    for index in range(max(1, math.ceil(total / step - 1e-9))):
        s0, s1 = index * step, min((index + 1) * step, total)
        if s1 - s0 < step and total >= step:
            # The last, short piece: moved back to end at the route's end (overlapping the
            # one before), so every segment is a whole course of route.
            s0, s1 = total - step, total
        start, end = (
            _along(route.waypoints, cumulative, s0),
            _along(route.waypoints, cumulative, s1),
        )
        chord = end - start
        heading = math.atan2(chord[1], chord[0])
        d = np.array([math.cos(heading), math.sin(heading)])
        n = np.array([-d[1], d[0]])  # the course's +y: left of the heading
        x = start[0] + u[:, None] * d[0] + v[None, :] * n[0]
        y = start[1] + u[:, None] * d[1] + v[None, :] * n[1]
        i, j = np.floor(x / cell).astype(np.int64), np.floor(y / cell).astype(np.int64)
        off = (i < 0) | (i >= nx) | (j < 0) | (j >= ny)
        off_map = float(off.mean())
        where = f"segment {index + 1} from ({start[0]:.1f}, {start[1]:.1f}) m"
        if off_map > config.file_max_holes:
            raise _refuse(
                route.source,
                f"{where}: {100 * off_map:.0f} % of its {config.length:g} x {config.width:g} m "
                f"window is beyond the {file_map.size_m[0]:.1f} x {file_map.size_m[1]:.1f} m "
                f"map (allowed: terrain.file_max_holes={config.file_max_holes})",
            )
        heights = file_map.heights[np.clip(i, 0, nx - 1), np.clip(j, 0, ny - 1)]
        notes: list[str] = []
        height_map = course_from(file_map, heights, config, notes)
        segments.append(
            Segment(
                index + 1,
                (float(start[0]), float(start[1])),
                (float(end[0]), float(end[1])),
                math.degrees(heading),
                s1 - s0,
                height_map,
                off_map,
            )
        )
    return segments
