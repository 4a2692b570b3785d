"""``select`` and ``rank`` along a route: the ``terrain.file`` map cut into courses along
``route`` (``designrl.sim.route``), each answered as a course of its own, and the designs
ranked for the whole route by their worst segment (``designrl.select.route_ranking``)."""

from __future__ import annotations

import json
import sys
from collections.abc import Sequence
from pathlib import Path
from typing import Any

from designrl.apps.commands.common import check_writable, checked_trials
from designrl.config.schema import AppConfig, Output
from designrl.errors import UsageError
from designrl.evaluate.plots import save_route_plot
from designrl.evaluate.pooled_ranking import rank_on_pool
from designrl.rl.rollouts import make_ranking_pool
from designrl.rl.uncertainty import course_step, terminal_estimates
from designrl.select.route_ranking import ROUTE_RULE, RouteDesign, rank_route
from designrl.select.selector import TrainedSelector
from designrl.sim.factory import make_design_space
from designrl.sim.route import Route, Segment, load_route, route_segments
from designrl.sim.terrain import FileMap, observation_grid, read_file_map

# (design, value, std or None) per segment, best first.
SegmentAnswer = list[tuple[str, float, float | None]]


def _segments(config: AppConfig) -> tuple[FileMap, Route, list[Segment]]:
    if config.verify:
        raise UsageError(
            f"verify={config.verify}: not available with a route; verify a segment as a "
            "course of its own"
        )
    assert config.route is not None
    route = load_route(config.route, config.terrain.length + config.terrain.x_start)
    file_map = read_file_map(config.terrain)
    segments = route_segments(file_map, route, config.terrain)
    notes = "; ".join(file_map.notes)
    print(
        f"designrl: route {route.source}: {route.length_m:.1f} m in {len(segments)} segments"
        f" across the {file_map.size_m[0]:.1f} x {file_map.size_m[1]:.1f} m map"
        + (f" ({notes})" if notes else ""),
        file=sys.stderr,
    )
    return file_map, route, segments


def select_route(config: AppConfig, selector: TrainedSelector) -> int:
    """Every valid design's estimate (and std) on every segment; the route's ranking."""
    file_map, route, segments = _segments(config)
    valid = [str(d) for d in selector.space.valid_designs()]
    answers: list[SegmentAnswer] = []
    for segment in segments:
        grid = observation_grid(segment.height_map, config.terrain.observation)
        pairs = {
            str(d): p for d, p in terminal_estimates(selector.network, selector.space, grid).items()
        }
        step = course_step(grid)
        rows = [(d, pairs[d][0], selector.std(pairs[d][1], step)) for d in valid]
        answers.append(sorted(rows, key=lambda r: -r[1]))
    return _answer(config, file_map, route, segments, answers, "estimate", selector.source)


def rank_route_by_simulation(config: AppConfig) -> int:
    """Every valid design simulated on every segment; the route's ranking."""
    trials = checked_trials(config)
    if config.plot:
        check_writable(config.plot, "plot", ".png")
    file_map, route, segments = _segments(config)
    designs = [str(d) for d in make_design_space(config).valid_designs()]
    pool = make_ranking_pool(config, len(designs))
    answers: list[SegmentAnswer] = []
    try:
        for segment in segments:
            results = rank_on_pool(
                pool,
                designs,
                config.terrain,
                trials,
                config.seed,
                height_map=segment.height_map,
                progress=True,
            )
            answers.append([(r.design, r.mean, None) for r in results])
    finally:
        pool.close()
    return _answer(config, file_map, route, segments, answers, "mean", f"{trials} trials")


def _answer(
    config: AppConfig,
    file_map: FileMap,
    route: Route,
    segments: Sequence[Segment],
    answers: Sequence[SegmentAnswer],
    value: str,
    source: str,
) -> int:
    ranking = rank_route([{d: v for d, v, _ in answer} for answer in answers])
    if config.plot:
        save_route_plot(Path(config.plot), file_map, route, segments, ranking, value)
    if config.output is Output.json:
        print(json.dumps(_json(config, file_map, route, segments, answers, ranking, value)))
        return 0
    print(
        f"route {route.source} ({route.length_m:.1f} m, {len(segments)} segments) across "
        f"file {config.terrain.file}, by {value} from {source}"
    )
    for segment, answer in zip(segments, answers, strict=True):
        best = ", ".join(
            f"{d} {v:.2f}" + (f" ± {s:.2f}" if s is not None else "") for d, v, s in answer[:3]
        )
        beyond = (
            f", {100 * segment.off_map:.0f} % of the window beyond the map (edge extended)"
            if segment.off_map
            else ""
        )
        print(
            f"  segment {segment.index}: ({segment.start[0]:.1f}, {segment.start[1]:.1f}) m, "
            f"heading {segment.heading_deg:.0f} deg, {segment.length_m:.1f} m{beyond}: {best}"
        )
    print(f"designs for the whole route, by their worst segment ({ROUTE_RULE}), then mean:")
    print(f"{'rank':>4}  {'design':<8}{'worst m':>9}{'mean m':>9}")
    for rank, row in enumerate(ranking[: config.k], start=1):
        print(f"{rank:>4}  {row.design:<8}{row.worst:>9.2f}{row.mean:>9.2f}")
    if config.plot:
        print(f"plot written to {config.plot}")
    return 0


def _json(
    config: AppConfig,
    file_map: FileMap,
    route: Route,
    segments: Sequence[Segment],
    answers: Sequence[SegmentAnswer],
    ranking: Sequence[RouteDesign],
    value: str,
) -> dict[str, Any]:
    def design_entry(design: str, number: float, std: float | None) -> dict[str, Any]:
        entry: dict[str, Any] = {"design": design, value: round(number, 4)}
        if value == "estimate":
            entry["std"] = round(std, 4) if std is not None else None
        return entry

    return {
        "terrain": {
            "file": config.terrain.file,
            "size_m": [round(s, 3) for s in file_map.size_m],
            "cell_m": file_map.cell_size,
        },
        "route": {
            "file": str(route.source),
            "length_m": round(route.length_m, 3),
            "rule": ROUTE_RULE,
            "segments": [
                {
                    "index": segment.index,
                    "start": [round(c, 3) for c in segment.start],
                    "end": [round(c, 3) for c in segment.end],
                    "heading_deg": round(segment.heading_deg, 2),
                    "length_m": round(segment.length_m, 3),
                    "off_map": round(segment.off_map, 4),
                    "designs": [design_entry(*row) for row in answer[: config.k]],
                }
                for segment, answer in zip(segments, answers, strict=True)
            ],
            "designs": [
                {
                    "design": row.design,
                    "worst": round(row.worst, 4),
                    "mean": round(row.mean, 4),
                    "segments": [round(v, 4) for v in row.per_segment],
                }
                for row in ranking[: config.k]
            ],
        },
    }
