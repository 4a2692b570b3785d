"""The model behind the explorer page: the loaded network, the current terrain, and one
selection per slider change.

Everything here is plain Python and returns the page's views as records (``views``) that
the web app turns into JSON, so it only moves bytes. A selection (course generation, the
sampling tree, the height-map image) takes milliseconds and runs in the request;
simulation does not (see ``live``).
"""

from __future__ import annotations

import base64
import os
import tempfile
import threading
import time
from collections import OrderedDict
from dataclasses import dataclass, replace
from pathlib import Path

import numpy as np

from designrl.apps.explorer.controls import (
    TerrainControls,
    course_config,
    density_for,
    spacing_for,
)
from designrl.apps.explorer.images import HEIGHT_COLOURS, height_map_png
from designrl.apps.explorer.views import (
    Controls,
    DesignSketch,
    ExplorerInfo,
    GeneratedCourse,
    MountSketch,
    NetworkInfo,
    RankedDesign,
    RouteAnswer,
    RouteDesignView,
    RouteSegmentView,
    SelectionTiming,
    SelectionView,
    Slider,
    TerrainDescription,
    TrainedRanges,
    UploadedMap,
    UploadSettings,
    pair,
)
from designrl.config.schema import AppConfig, TerrainConfig
from designrl.errors import UsageError
from designrl.evaluate.plots import save_route_plot
from designrl.rl.uncertainty import course_step, terminal_estimates
from designrl.select.route_ranking import ROUTE_RULE, rank_route
from designrl.select.sampling import sampling_tree
from designrl.select.selector import TrainedSelector, check_compatible, selector_from_checkpoint
from designrl.sim.design import Design, DesignSpace
from designrl.sim.route import ROUTE_SUFFIXES, load_route, route_segments
from designrl.sim.terrain import (
    FILE_SUFFIXES,
    FileMap,
    HeightMap,
    course_from,
    generate_height_map,
    read_file_map,
)
from designrl.sim.terrain import observation_grid as make_observation_grid

TERRAIN_CACHE = 64  # generated courses kept, so dragging back and forth costs nothing
# The live view builds a box per plateau of an uploaded map (about 10 us per cell on a
# noisy map), so uploads are held to sizes it builds in seconds; `designrl rank
# terrain.file=...` takes maps up to the terrain module's own limit.
MAX_UPLOAD_CELLS = 512 * 512
CELL_SIZE_RANGE = (0.005, 5.0)
HEIGHT_SCALE_MAX = 100.0


@dataclass(frozen=True)
class UploadedSite:
    """The last uploaded map, whole, for a route over it: the name it came under, the map
    and the terrain settings it was read with."""

    name: str
    file_map: FileMap
    terrain: TerrainConfig


@dataclass(frozen=True)
class Terrain:
    """The terrain a selection was made for, how it is described on the page, and how long
    it took to make (generate or read)."""

    height_map: HeightMap
    description: TerrainDescription
    build_ms: float = 0.0


def _trained_ranges(selector: TrainedSelector) -> TrainedRanges | None:
    """The height and density ranges of the courses the network was trained on (None: not
    recorded, or not as a [low, high] pair each)."""
    recorded = selector.training_terrain
    if not recorded:
        return None
    try:
        heights = pair([float(v) for v in recorded["max_block_height"]])
        spacing = pair([float(v) for v in recorded["min_block_distance"]])
    except (KeyError, TypeError, ValueError):
        return None
    # The widest spacing makes the sparsest course: the density range runs the other way.
    return TrainedRanges(heights, (density_for(spacing[1]), density_for(spacing[0])))


class ExplorerSession:
    """One explorer: a selector for a design space, and the terrain last released."""

    def __init__(self, config: AppConfig, space: DesignSpace, selector: TrainedSelector):
        check_compatible(selector, space, config.terrain.observation, config.controller)
        self.config = config
        self.space = space
        self.selector = selector
        self.current: Terrain | None = None
        self._lock = threading.Lock()  # requests arrive on a thread pool
        self._courses: OrderedDict[TerrainControls, HeightMap] = OrderedDict()
        self._upload: UploadedSite | None = None

    # -- the network -----------------------------------------------------------------
    def load_checkpoint(self, source: str) -> NetworkInfo:
        """Swap in another network from a checkpoint file on this machine; a file that is not
        one, or one trained for another design space or observation grid, is refused and the
        current one kept.

        Files only: an MLflow model URI would be loaded with MLflow's pickle-based loader,
        and a run id would open (or create) a tracking store; both stay command-line
        choices (``designrl explore checkpoint=...``)."""
        source = source.strip()
        if not source:
            raise UsageError("checkpoint: give the path of a checkpoint file on this machine")
        path = Path(source).expanduser()
        if not os.path.lexists(path):
            raise UsageError(
                f"checkpoint={source!r}: no such file (the page loads checkpoint files; for an "
                "MLflow run or model start designrl explore checkpoint=<run id or models:/...>)"
            )
        # A directory, FIFO, device or symlink to one, a file over the size limit, and
        # anything that is not a designrl checkpoint are refused there, never read.
        selector = selector_from_checkpoint(path)
        check_compatible(
            selector, self.space, self.config.terrain.observation, self.config.controller
        )
        with self._lock:
            self.selector = selector
        return self.network_info()

    def network_info(self) -> NetworkInfo:
        """The network selections are made with now."""
        selector = self.selector
        return NetworkInfo(
            selector.source, selector.episodes, selector.run_id, _trained_ranges(selector)
        )

    def info(self) -> ExplorerInfo:
        """What the page needs before the first request: ranges, defaults, designs."""
        explore = self.config.explore
        return ExplorerInfo(
            network=self.network_info(),
            controls=Controls(
                height=Slider(pair(explore.height_range), explore.height),
                density=Slider(pair(explore.density_range), explore.density),
                seed=self.config.terrain.seed,
            ),
            height_scale_m=explore.height_range[1],
            height_colours=HEIGHT_COLOURS,
            designs=tuple(self.describe(d) for d in self.space.valid_designs()),
            samples=explore.samples,
            trials=explore.trials,
            control_steps=self.config.sim.control_steps,
            control_dt=self.config.sim.control_dt,
            upload=UploadSettings(
                formats=tuple(FILE_SUFFIXES),
                max_mb=explore.max_upload_mb,
                cell_size=self.config.terrain.file_cell_size,
                height_scale=self.config.terrain.file_height_scale,
            ),
        )

    def describe(self, design: Design) -> DesignSketch:
        """A design with the module on each chassis mount, for the page's robot sketches
        (x forward, y left, in metres)."""
        mounts = self.config.robot.chassis.mounts
        kinds = self.space.mount_kinds(design)
        return DesignSketch(
            design=str(design),
            slots=tuple(self.space.module_kinds[m] for m in design.modules),
            mounts=tuple(
                MountSketch(m.x, m.y, kinds.get(name, "none")) for name, m in mounts.items()
            ),
        )

    # -- terrains --------------------------------------------------------------------
    def generated(self, controls: TerrainControls) -> Terrain:
        """The course the sliders ask for (kept: the same positions again cost nothing)."""
        started = time.perf_counter()
        with self._lock:
            height_map = self._courses.get(controls)
            if height_map is not None:
                self._courses.move_to_end(controls)
        if height_map is None:
            # Generated outside the lock: a slow dense course holds up nobody else.
            height_map = generate_height_map(course_config(controls, self.config.terrain))
            with self._lock:
                self._courses[controls] = height_map
                if len(self._courses) > TERRAIN_CACHE:
                    self._courses.popitem(last=False)
        trained = _trained_ranges(self.selector)
        outside = []
        if trained is not None:
            low, high = trained.height
            if not low - 1e-9 <= controls.height <= high + 1e-9:
                outside.append(f"height {controls.height:.3f} m (trained on {low:g}-{high:g} m)")
            low, high = trained.density
            if not low * 0.999 <= controls.density <= high * 1.001:
                outside.append(
                    f"density {controls.density:.2f} /m² (trained on {low:.2f}-{high:.2f} /m²)"
                )
        return Terrain(
            height_map,
            GeneratedCourse(
                height=controls.height,
                density=controls.density,
                spacing_m=round(spacing_for(controls.density), 4),
                seed=controls.seed,
                max_height_m=round(height_map.max_height, 4),
                outside_training=tuple(outside),
            ),
            (time.perf_counter() - started) * 1000,
        )

    def uploaded(self, name: str, data: bytes, cell_size: float, height_scale: float) -> Terrain:
        """A height-map file sent by the page, read by the terrain module's own checks."""
        suffix = Path(name).suffix.lower()
        if suffix not in FILE_SUFFIXES:
            raise UsageError(
                f"uploaded file {name!r}: unknown format {suffix or '(none)'!r} "
                f"(allowed: {', '.join(FILE_SUFFIXES)})"
            )
        if not data:
            raise UsageError(f"uploaded file {name!r}: empty")
        low, high = CELL_SIZE_RANGE
        if not low <= cell_size <= high:
            raise UsageError(f"cell_size={cell_size:g}: must be between {low:g} and {high:g} m")
        if not 0 < height_scale <= HEIGHT_SCALE_MAX:
            raise UsageError(
                f"height_scale={height_scale:g}: must be above 0 and at most {HEIGHT_SCALE_MAX:g}"
            )
        with tempfile.TemporaryDirectory(prefix="designrl-upload-") as folder:
            path = Path(folder) / f"upload{suffix}"
            path.write_bytes(data)
            terrain_config = replace(
                self.config.terrain,
                file=str(path),
                file_cell_size=cell_size,
                file_height_scale=height_scale,
            )
            started = time.perf_counter()
            try:
                file_map = read_file_map(terrain_config, max_cells=MAX_UPLOAD_CELLS)
                notes = list(file_map.notes)
                height_map = course_from(file_map, file_map.heights, terrain_config, notes)
            except UsageError as error:
                # The message names the temporary copy; the user knows the file by its name.
                raise UsageError(str(error).replace(str(path), repr(name))) from None
        with self._lock:
            self._upload = UploadedSite(name, file_map, terrain_config)
        return Terrain(
            height_map,
            UploadedMap(
                file=name,
                cells=height_map.shape,
                cell_size_m=height_map.cell_size,
                max_height_m=round(height_map.max_height, 4),
                notes="; ".join(notes),
            ),
            (time.perf_counter() - started) * 1000,
        )

    def route(self, name: str, data: bytes) -> RouteAnswer:
        """A route file sent by the page, over the last uploaded map: the map cut into
        course windows along it (``designrl.sim.route``), the network's estimates on each,
        and the designs ranked for the whole route by their worst segment."""
        with self._lock:
            site = self._upload
        if site is None:
            raise UsageError("no uploaded map yet: upload the site's map first, then its route")
        suffix = Path(name).suffix.lower()
        if suffix not in ROUTE_SUFFIXES:
            raise UsageError(
                f"route file {name!r}: unknown format {suffix or '(none)'!r} "
                f"(allowed: {', '.join(ROUTE_SUFFIXES)})"
            )
        terrain = site.terrain
        with tempfile.TemporaryDirectory(prefix="designrl-route-") as folder:
            path = Path(folder) / f"route{suffix}"
            path.write_bytes(data)
            try:
                route = load_route(str(path), terrain.length + terrain.x_start)
                segments = route_segments(site.file_map, route, terrain)
            except UsageError as error:
                raise UsageError(str(error).replace(str(path), repr(name))) from None
            route = replace(route, source=Path(name))
            selector = self.selector
            valid = [str(d) for d in self.space.valid_designs()]
            per_segment = []
            for segment in segments:
                grid = make_observation_grid(segment.height_map, selector.observation)
                both = terminal_estimates(selector.network, self.space, grid)
                per_segment.append(
                    {str(d): mean for d, (mean, _) in both.items() if str(d) in valid}
                )
            ranking = rank_route(per_segment)
            picture = Path(folder) / "route.png"
            save_route_plot(picture, site.file_map, route, segments, ranking, "estimate")
            image = base64.b64encode(picture.read_bytes()).decode()
        return RouteAnswer(
            route=name,
            map_file=site.name,
            length_m=round(route.length_m, 3),
            rule=ROUTE_RULE,
            segments=tuple(
                RouteSegmentView(
                    segment.index,
                    (round(segment.start[0], 3), round(segment.start[1], 3)),
                    round(segment.heading_deg, 2),
                    round(segment.length_m, 3),
                    round(segment.off_map, 4),
                    best,
                    round(estimates[best], 3),
                )
                for segment, estimates in zip(segments, per_segment, strict=True)
                for best in [max(estimates, key=lambda d: (estimates[d], d))]
            ),
            designs=tuple(
                RouteDesignView(
                    r.design,
                    round(r.worst, 3),
                    round(r.mean, 3),
                    tuple(round(v, 3) for v in r.per_segment),
                )
                for r in ranking
            ),
            image=f"data:image/png;base64,{image}",
        )

    # -- selection -------------------------------------------------------------------
    def make_current(self, terrain: Terrain) -> None:
        """The terrain a clicked design drives on: the last one released (one assignment,
        atomic: no lock, so the event loop never waits for a course being generated)."""
        self.current = terrain

    def select(self, terrain: Terrain, seed: int) -> SelectionView:
        """The page's view of a terrain: its image, the ranked designs and timings."""
        started = time.perf_counter()
        explore = self.config.explore
        selector = self.selector
        grid = make_observation_grid(terrain.height_map, selector.observation)
        ranked, invalid = sampling_tree(
            selector.network,
            self.space,
            grid,
            explore.samples,
            rng=np.random.default_rng(seed),
        )
        spread = {
            d: s for d, (_, s) in terminal_estimates(selector.network, self.space, grid).items()
        }
        step = course_step(grid)
        selected = time.perf_counter()
        scale = max(explore.height_range[1], terrain.height_map.max_height)
        image = base64.b64encode(height_map_png(terrain.height_map, scale)).decode()
        drawn = time.perf_counter()
        x_range, y_range = terrain.height_map.x_range, terrain.height_map.y_range
        return SelectionView(
            terrain=terrain.description,
            heightmap=f"data:image/png;base64,{image}",
            height_scale_m=scale,
            course_m=(
                (round(x_range[0], 3), round(x_range[1], 3)),
                (round(y_range[0], 3), round(y_range[1], 3)),
            ),
            designs=tuple(
                RankedDesign(
                    self.describe(r.design),
                    round(r.estimate, 3),
                    r.count,
                    _rounded(selector.std(spread[r.design], step)),
                )
                for r in ranked[: explore.shown]
            ),
            samples=explore.samples,
            distinct_designs=len(ranked),
            invalid_samples=invalid,
            timing_ms=SelectionTiming(
                course=round(terrain.build_ms, 2),
                select=round((selected - started) * 1000, 2),
                image=round((drawn - selected) * 1000, 2),
            ),
        )


def _rounded(value: float | None) -> float | None:
    return round(value, 3) if value is not None else None
