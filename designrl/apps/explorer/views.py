"""What the explorer page receives: each JSON answer of the web app as a frozen record.

``to_json()`` gives the exact object the page's script (``static/explorer.js``) and the
browser test read, keys in the order they always had; the keys and value formats are that
script's contract, so a key renamed here is renamed there too. Records hold values as the
page shows them: the session rounds when it makes them.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

from designrl.apps.explorer.messages import JobCancelled

Pair = tuple[float, float]


def pair(values: Sequence[float]) -> Pair:
    """A ``[low, high]`` config list as a pair (configs keep lists: OmegaConf has no tuples)."""
    low, high = values
    return low, high


# -- the network and the page's settings (/api/info, /api/checkpoint) ----------------------
@dataclass(frozen=True)
class TrainedRanges:
    """The courses the network was trained on, in the sliders' terms.

    Attributes:
        height: tallest block, low to high (m).
        density: blocks per square metre, low to high.
    """

    height: Pair
    density: Pair

    def to_json(self) -> dict[str, Any]:
        return {"height": list(self.height), "density": list(self.density)}


@dataclass(frozen=True)
class NetworkInfo:
    """The loaded network.

    Attributes:
        source: where it was loaded from (``checkpoint <path>``, a run, a model URI).
        episodes: training episodes behind it.
        run_id: the MLflow run that trained it, if known.
        trained_on: its training courses, if recorded.
    """

    source: str
    episodes: int
    run_id: str | None
    trained_on: TrainedRanges | None

    def to_json(self) -> dict[str, Any]:
        return {
            "source": self.source,
            "episodes": self.episodes,
            "run_id": self.run_id,
            "trained_on": None if self.trained_on is None else self.trained_on.to_json(),
        }


@dataclass(frozen=True)
class Slider:
    """A slider's range (low, high) and its starting value."""

    range: Pair
    value: float

    def to_json(self) -> dict[str, Any]:
        return {"range": list(self.range), "value": self.value}


@dataclass(frozen=True)
class Controls:
    """The page's terrain controls: two sliders and the course seed's starting value."""

    height: Slider
    density: Slider
    seed: int

    def to_json(self) -> dict[str, Any]:
        return {
            "height": self.height.to_json(),
            "density": self.density.to_json(),
            "seed": {"value": self.seed},
        }


@dataclass(frozen=True)
class UploadSettings:
    """What an uploaded height map may be, and the defaults the page's upload form shows.

    Attributes:
        formats: allowed file suffixes (``.npy``, ...).
        max_mb: largest file (MB).
        cell_size: default metres per cell.
        height_scale: default metres per unit.
    """

    formats: tuple[str, ...]
    max_mb: float
    cell_size: float
    height_scale: float

    def to_json(self) -> dict[str, Any]:
        return {
            "formats": list(self.formats),
            "max_mb": self.max_mb,
            "cell_size": self.cell_size,
            "height_scale": self.height_scale,
        }


@dataclass(frozen=True)
class MountSketch:
    """A chassis mount as the page draws it: x forward, y left (m), and its module kind."""

    x: float
    y: float
    kind: str

    def to_json(self) -> dict[str, Any]:
        return {"x": self.x, "y": self.y, "kind": self.kind}


@dataclass(frozen=True)
class DesignSketch:
    """A design for the page's robot sketch.

    Attributes:
        design: its module letters (``lwl``).
        slots: the module kind in each slot (``leg``, ``wheel``, ``none``).
        mounts: every chassis mount with the kind of module it carries.
    """

    design: str
    slots: tuple[str, ...]
    mounts: tuple[MountSketch, ...]

    def to_json(self) -> dict[str, Any]:
        return {
            "design": self.design,
            "slots": list(self.slots),
            "mounts": [mount.to_json() for mount in self.mounts],
        }


@dataclass(frozen=True)
class ExplorerInfo:
    """What the page needs before its first request (``/api/info``).

    Attributes:
        network: the loaded network.
        controls: the terrain sliders.
        height_scale_m: top of the height map's colour scale (m).
        height_colours: the colour scale's stops, (fraction, (r, g, b)), for its legend.
        designs: every valid design.
        samples: samples of the sampling tree per selection.
        trials: trials per live drive.
        control_steps: control steps per trial.
        control_dt: seconds per control step.
        upload: the upload form's limits and defaults.
    """

    network: NetworkInfo
    controls: Controls
    height_scale_m: float
    height_colours: tuple[tuple[float, tuple[int, int, int]], ...]
    designs: tuple[DesignSketch, ...]
    samples: int
    trials: int
    control_steps: int
    control_dt: float
    upload: UploadSettings

    def to_json(self) -> dict[str, Any]:
        return {
            "network": self.network.to_json(),
            "controls": self.controls.to_json(),
            "height_scale_m": self.height_scale_m,
            "height_colours": [[stop, list(rgb)] for stop, rgb in self.height_colours],
            "designs": [design.to_json() for design in self.designs],
            "samples": self.samples,
            "trials": self.trials,
            "control_steps": self.control_steps,
            "control_dt": self.control_dt,
            "upload": self.upload.to_json(),
        }


# -- a selection (/api/select, /api/upload) ------------------------------------------------
@dataclass(frozen=True)
class GeneratedCourse:
    """A course made from the sliders.

    Attributes:
        height: the height slider (m).
        density: the density slider (blocks per square metre).
        spacing_m: the Poisson-disc spacing that density asks for (m).
        seed: the course seed.
        max_height_m: the course's tallest block (m).
        outside_training: each slider set outside the network's training courses, in words.
    """

    height: float
    density: float
    spacing_m: float
    seed: int
    max_height_m: float
    outside_training: tuple[str, ...] = ()

    @property
    def label(self) -> str:
        return f"generated course, seed {self.seed}"

    def to_json(self) -> dict[str, Any]:
        return {
            "source": "generated",
            "label": self.label,
            "height": self.height,
            "density": self.density,
            "spacing_m": self.spacing_m,
            "seed": self.seed,
            "max_height_m": self.max_height_m,
            "outside_training": list(self.outside_training),
        }


@dataclass(frozen=True)
class UploadedMap:
    """A height map the page uploaded.

    Attributes:
        file: the name it was uploaded under.
        cells: its grid's shape, cells along x then y.
        cell_size_m: metres per cell (a GeoTIFF's own, or the form's).
        max_height_m: its tallest point (m).
        notes: what was done to a scan or an elevation model to make it a course.
    """

    file: str
    cells: tuple[int, int]
    cell_size_m: float
    max_height_m: float
    notes: str = ""

    @property
    def label(self) -> str:
        return f"uploaded {self.file}"

    def to_json(self) -> dict[str, Any]:
        return {
            "source": "upload",
            "label": self.label,
            "file": self.file,
            "cells": list(self.cells),
            "cell_size_m": self.cell_size_m,
            "max_height_m": self.max_height_m,
            "notes": self.notes,
            # No sliders made it, so there is nothing to compare with the training courses.
            "outside_training": [],
        }


TerrainDescription = GeneratedCourse | UploadedMap


@dataclass(frozen=True)
class RankedDesign:
    """A design the sampling tree picked, with the network's estimate (m), the estimate's
    standard deviation (m; None for a checkpoint without a calibrated uncertainty model)
    and how many of the samples it was."""

    sketch: DesignSketch
    estimate: float
    count: int
    std: float | None = None

    @property
    def design(self) -> str:
        return self.sketch.design

    def to_json(self) -> dict[str, Any]:
        return {
            **self.sketch.to_json(),
            "estimate": self.estimate,
            "std": self.std,
            "count": self.count,
        }


@dataclass(frozen=True)
class SelectionTiming:
    """Where a selection's time went (ms): making the course, the sampling tree, the image."""

    course: float
    select: float
    image: float

    def to_json(self) -> dict[str, Any]:
        return {"course": self.course, "select": self.select, "image": self.image}


@dataclass(frozen=True)
class SelectionView:
    """The page's view of a terrain.

    Attributes:
        terrain: what the terrain is.
        heightmap: the height map from above, as a PNG data URL.
        height_scale_m: top of the image's colour scale (m).
        course_m: the course's x range and y range (m).
        designs: the designs shown, best first.
        samples: samples drawn by the sampling tree.
        distinct_designs: distinct valid designs among them.
        invalid_samples: samples that were invalid designs.
        timing_ms: where the time went.
    """

    terrain: TerrainDescription
    heightmap: str
    height_scale_m: float
    course_m: tuple[Pair, Pair]
    designs: tuple[RankedDesign, ...]
    samples: int
    distinct_designs: int
    invalid_samples: int
    timing_ms: SelectionTiming

    @property
    def top_design(self) -> str | None:
        """The best design, the one a released slider drives; None when none was sampled."""
        return self.designs[0].design if self.designs else None

    def to_json(self) -> dict[str, Any]:
        return {
            "terrain": self.terrain.to_json(),
            "heightmap": self.heightmap,
            "height_scale_m": self.height_scale_m,
            "course_m": [list(self.course_m[0]), list(self.course_m[1])],
            "designs": [design.to_json() for design in self.designs],
            "samples": self.samples,
            "distinct_designs": self.distinct_designs,
            "invalid_samples": self.invalid_samples,
            "timing_ms": self.timing_ms.to_json(),
        }


# -- the app's answers ---------------------------------------------------------------------
@dataclass(frozen=True)
class SelectAnswer:
    """``/api/select``: the selection; with ``released``, the live-view job it started
    (None: a newer request drives); and the page's ``request`` number echoed back, so the
    page can drop answers older than the one it shows."""

    view: SelectionView
    released: bool
    live_job: int | None
    request: Any  # whatever JSON value the page sent

    def to_json(self) -> dict[str, Any]:
        answer = self.view.to_json()
        if self.released:  # a drag's preview starts nothing, and says nothing about it
            answer["live_job"] = self.live_job
        answer["request"] = self.request
        return answer


@dataclass(frozen=True)
class UploadAnswer:
    """``/api/upload``: the uploaded map's selection and the live-view job it started (None:
    a newer request drives)."""

    view: SelectionView
    live_job: int | None

    def to_json(self) -> dict[str, Any]:
        return {**self.view.to_json(), "live_job": self.live_job}


@dataclass(frozen=True)
class RouteSegmentView:
    """One course window of a route: where it starts (map metres), its heading and length,
    how much of it lies beyond the map, and the network's best design on it."""

    index: int
    start_m: Pair
    heading_deg: float
    length_m: float
    off_map: float
    best_design: str
    best_estimate: float

    def to_json(self) -> dict[str, Any]:
        return {
            "index": self.index,
            "start_m": list(self.start_m),
            "heading_deg": self.heading_deg,
            "length_m": self.length_m,
            "off_map": self.off_map,
            "best_design": self.best_design,
            "best_estimate": self.best_estimate,
        }


@dataclass(frozen=True)
class RouteDesignView:
    """A design on the whole route: its worst segment's estimate (what ranks it), its mean
    over the segments, and each segment's (m)."""

    design: str
    worst: float
    mean: float
    per_segment: tuple[float, ...]

    def to_json(self) -> dict[str, Any]:
        return {
            "design": self.design,
            "worst": self.worst,
            "mean": self.mean,
            "per_segment": list(self.per_segment),
        }


@dataclass(frozen=True)
class RouteAnswer:
    """``/api/route``: the uploaded map cut along an uploaded route, selected per segment.

    Attributes:
        route: the route file's name.
        map_file: the map it runs over (the last upload).
        length_m: the route's length.
        rule: how the route ranks designs (``min``: by the worst segment).
        segments: the course windows, in order along the route.
        designs: every valid design, best for the whole route first.
        image: the map with the route and the numbered windows, over the route's
            ranking, as a PNG data URL.
    """

    route: str
    map_file: str
    length_m: float
    rule: str
    segments: tuple[RouteSegmentView, ...]
    designs: tuple[RouteDesignView, ...]
    image: str

    def to_json(self) -> dict[str, Any]:
        return {
            "route": self.route,
            "map_file": self.map_file,
            "length_m": self.length_m,
            "rule": self.rule,
            "segments": [segment.to_json() for segment in self.segments],
            "designs": [design.to_json() for design in self.designs],
            "image": self.image,
        }


@dataclass(frozen=True)
class SimulateAnswer:
    """``/api/simulate``: the design to drive, as parsed, and its live-view job (None: a
    newer request drives)."""

    live_job: int | None
    design: str

    def to_json(self) -> dict[str, Any]:
        return {"live_job": self.live_job, "design": self.design}


@dataclass(frozen=True)
class CheckAnswer:
    """``/api/check``: the check's live-view job (None: a newer request drives) and how many
    designs it simulates."""

    live_job: int | None
    designs: int

    def to_json(self) -> dict[str, Any]:
        return {"live_job": self.live_job, "designs": self.designs}


@dataclass(frozen=True)
class Health:
    """``/api/health``: the live view's simulator process and what it has been through.

    Attributes:
        simulator_pid: the worker process, if running.
        restarts: times a dead worker was replaced.
        cancelled: jobs stopped early because a newer one replaced them.
        last_cancel: the last of those, and where it stopped.
    """

    simulator_pid: int | None
    restarts: int
    cancelled: int
    last_cancel: JobCancelled | None

    def to_json(self) -> dict[str, Any]:
        return {
            "ok": True,
            "simulator_pid": self.simulator_pid,
            "restarts": self.restarts,
            "cancelled": self.cancelled,
            "last_cancel": None if self.last_cancel is None else self.last_cancel.to_json(),
        }
