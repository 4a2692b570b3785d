"""Routes: read from YAML or GeoJSON, cut into course windows that are the map's own cells
turned into the course frame, and ranked by their worst segment."""

from __future__ import annotations

import dataclasses
import json
from pathlib import Path

import numpy as np
import pytest

from designrl.config.schema import TerrainConfig
from designrl.errors import UsageError
from designrl.select.route_ranking import rank_route
from designrl.sim.route import load_route, route_segments
from designrl.sim.terrain import FileMap

pytestmark = pytest.mark.unit

CELL = 0.05
TERRAIN = TerrainConfig()  # 16 x 4 m courses starting 1 m behind the start: 15 m a segment


def _map(heights: np.ndarray) -> FileMap:
    return FileMap(heights, CELL, False, (), Path("map.npy"))


def _write(tmp_path: Path, name: str, text: str) -> str:
    path = tmp_path / name
    path.write_text(text)
    return str(path)


def test_a_route_is_waypoints_a_start_and_heading_or_geojson(tmp_path: Path) -> None:
    yaml_route = load_route(_write(tmp_path, "r.yaml", "waypoints: [[1, 2], [11, 2]]\n"), 15)
    heading = load_route(
        _write(tmp_path, "h.yml", "start: [1, 2]\nheading_deg: 90\nlength: 10\n"), 15
    )
    line = {"type": "LineString", "coordinates": [[1, 2], [11, 2]]}
    feature = {"type": "Feature", "geometry": line, "properties": {}}
    collection = {"type": "FeatureCollection", "features": [feature]}
    point = {
        "type": "Feature",
        "geometry": {"type": "Point", "coordinates": [1, 2]},
        "properties": {"heading_deg": 0, "length": 10},
    }
    np.testing.assert_allclose(yaml_route.waypoints, [[1, 2], [11, 2]])
    np.testing.assert_allclose(heading.waypoints, [[1, 2], [1, 12]], atol=1e-12)
    for index, data in enumerate((line, feature, collection, point)):
        route = load_route(_write(tmp_path, f"g{index}.geojson", json.dumps(data)), 15)
        np.testing.assert_allclose(route.waypoints, [[1, 2], [11, 2]], atol=1e-12)
    # Without a length, a start and heading is one course of route.
    one = load_route(_write(tmp_path, "o.yaml", "start: [0, 0]\nheading_deg: 0\n"), 15)
    assert one.length_m == pytest.approx(15)


@pytest.mark.parametrize(
    ("name", "text", "expected"),
    [
        ("r.txt", "waypoints: []", "unknown format '.txt'"),
        ("r.yaml", "waypoints: [[1, 2]]", "expected a list of 2 to 10000 points"),
        ("r.yaml", "waypoints: [[1, 2], [1, 2]]", "all waypoints are the same point"),
        ("r.yaml", "waypoints: [[1, 2], [.nan, 2]]", "is not a point [x, y] of finite metres"),
        ("r.yaml", "waypoints: [[1, 2], ['a', 2]]", "is not a point [x, y]"),
        ("r.yaml", "start: [0, 0]", "expected waypoints, or start and heading_deg"),
        ("r.yaml", "start: [0, 0]\nheading_deg: east", "heading_deg='east': expected a number"),
        ("r.yaml", "waypoints: [[0, 0], [1000000, 0]]", "1000000 m long; at most 100000 m"),
        ("r.yaml", "waypoints: [[0, 0], [1, 0]\n", "not readable (ParserError"),
        ("r.yaml", "!!python/object/apply:os.system ['touch PWNED']", "not readable"),
        ("r.geojson", '{"type": "Polygon", "coordinates": []}', "GeoJSON 'Polygon': expected"),
        ("r.geojson", "{", "not readable (JSONDecodeError"),
        ("r.yaml", "waypoints: [[0, 0], [1" + "0" * 400 + ", 0]]", "is not a point [x, y]"),
        (
            "r.yaml",  # an alias tree: its repr would be megabytes; the message stays short
            "a: &a [x, x, x, x, x, x, x, x]\nb: &b [*a, *a, *a, *a, *a, *a, *a, *a]\n"
            "c: &c [*b, *b, *b, *b, *b, *b, *b, *b]\nd: &d [*c, *c, *c, *c, *c, *c, *c, *c]\n"
            "start: [0, 0]\nheading_deg: *d",
            "heading_deg=[[[...]",
        ),
    ],
)
def test_a_bad_route_file_is_refused_in_one_line(
    tmp_path: Path, name: str, text: str, expected: str
) -> None:
    with pytest.raises(UsageError) as refused:
        load_route(_write(tmp_path, name, text), 15)
    assert expected in str(refused.value) and "\n" not in str(refused.value)
    assert len(str(refused.value)) < 400
    assert not (tmp_path / "PWNED").exists()


def test_an_east_running_window_is_the_maps_own_cells(tmp_path: Path) -> None:
    heights = np.random.default_rng(0).random((800, 200)) * 0.1
    route = load_route(_write(tmp_path, "r.yaml", "waypoints: [[2.0, 5.0], [32.0, 5.0]]"), 15)
    segments = route_segments(_map(heights), route, TERRAIN)
    assert [s.index for s in segments] == [1, 2]
    first = segments[0].height_map
    # The window runs from 1 m behind the start (x = 1 m: cell 20) for 16 m, and 2 m to
    # either side of y = 5 m (cells 60 to 140).
    np.testing.assert_array_equal(first.heights, heights[20:340, 60:140].astype(np.float32))
    assert first.origin == (-1.0, -2.0) and segments[1].start == pytest.approx((17.0, 5.0))


def test_a_north_running_route_on_the_turned_map_gives_the_same_windows(tmp_path: Path) -> None:
    heights = np.random.default_rng(1).random((800, 200)) * 0.1
    east = load_route(_write(tmp_path, "e.yaml", "waypoints: [[2.0, 5.0], [32.0, 5.0]]"), 15)
    # The map turned a quarter counter-clockwise: x' = W - y, y' = x; the route with it.
    turned = np.rot90(heights, k=1)  # (200, 800): turned[i', j'] = heights[j', 199 - i']
    north = load_route(_write(tmp_path, "n.yaml", "waypoints: [[5.0, 2.0], [5.0, 32.0]]"), 15)
    a = route_segments(_map(heights), east, TERRAIN)
    b = route_segments(_map(np.ascontiguousarray(turned)), north, TERRAIN)
    assert [s.heading_deg for s in b] == pytest.approx([90.0, 90.0])
    for x, y in zip(a, b, strict=True):
        np.testing.assert_array_equal(x.height_map.heights, y.height_map.heights)


def test_the_last_short_piece_ends_at_the_routes_end(tmp_path: Path) -> None:
    heights = np.zeros((1000, 200))
    route = load_route(_write(tmp_path, "r.yaml", "waypoints: [[2, 5], [22, 5]]"), 15)
    segments = route_segments(_map(heights), route, TERRAIN)
    assert [(s.start[0], s.end[0]) for s in segments] == [(2.0, 17.0), (7.0, 22.0)]
    assert all(s.length_m == pytest.approx(15) for s in segments)


def test_a_window_mostly_beyond_the_map_is_refused_and_an_edge_is_extended(
    tmp_path: Path,
) -> None:
    heights = np.zeros((400, 100))  # 20 x 5 m
    near = load_route(_write(tmp_path, "a.yaml", "waypoints: [[2, 1.5], [17, 1.5]]"), 15)
    (segment,) = route_segments(_map(heights), near, TERRAIN)
    assert segment.off_map == pytest.approx(0.5 / 4, abs=0.02)  # 0.5 m of 4 m off the side
    far = load_route(_write(tmp_path, "b.yaml", "waypoints: [[2, -1.5], [17, -1.5]]"), 15)
    with pytest.raises(UsageError, match=r"segment 1 from \(2.0, -1.5\) m: 88 % of its"):
        route_segments(_map(heights), far, TERRAIN)
    allowed = dataclasses.replace(TERRAIN, file_max_holes=0.9)
    assert route_segments(_map(heights), far, allowed)[0].off_map > 0.85


def test_the_route_ranking_is_by_the_worst_segment_then_the_mean() -> None:
    ranked = rank_route(
        [{"lll": 5.0, "www": 9.0, "wlw": 5.0}, {"lll": 4.0, "www": 1.0, "wlw": 4.0}]
    )
    assert [(r.design, r.worst, r.mean) for r in ranked] == [
        ("lll", 4.0, 4.5),
        ("wlw", 4.0, 4.5),
        ("www", 1.0, 5.0),
    ]
