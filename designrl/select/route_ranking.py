"""Designs for a whole route from their answers on its segments.

A design's route score is its worst segment: a robot that stalls on one course of a route
has not driven the route, however far it gets on the others. The mean over segments is
reported beside it and breaks ties.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass

import numpy as np

ROUTE_RULE = "min"  # named in every answer, so a reader knows which aggregate ranks


@dataclass(frozen=True)
class RouteDesign:
    """One design on a route: its worst segment, its mean, and each segment's value."""

    design: str
    worst: float
    mean: float
    per_segment: tuple[float, ...]


def rank_route(per_segment: Sequence[Mapping[str, float]]) -> list[RouteDesign]:
    """Every design answered on all segments, best first by its worst segment, then mean."""
    if not per_segment:
        return []
    designs = set(per_segment[0]).intersection(*per_segment[1:])
    ranked = [
        RouteDesign(
            design,
            float(min(values)),
            float(np.mean(values)),
            tuple(float(v) for v in values),
        )
        for design in designs
        for values in [[segment[design] for segment in per_segment]]
    ]
    return sorted(ranked, key=lambda r: (-r.worst, -r.mean, r.design))
