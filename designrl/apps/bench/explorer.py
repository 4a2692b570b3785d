"""``designrl bench explore``: the explorer's speed as a user meets it.

Starts ``designrl explore`` as its own process (as a user runs it), drives the page in
headless Chromium (drags of the height slider, then of the density slider, each released at
a position not used before), and reads what the page measured itself: milliseconds from each
release to the new ranking painted. Then the live
view's frame rate as the page receives it, and the renderer's own rate at 320 x 240 with
no pacing (physics, TinyRenderer and JPEG encoding of every control step).
"""

from __future__ import annotations

import time
from typing import Any

from designrl.apps.bench.browser import chromium_path, measure
from designrl.apps.explorer.images import jpeg
from designrl.apps.explorer.process import start_explorer
from designrl.config.schema import AppConfig
from designrl.errors import UsageError
from designrl.sim.factory import make_design_space, make_simulator
from designrl.sim.render import camera_frame, colorize
from designrl.sim.terrain import make_height_map

RELEASES = 20  # per slider
FPS_SECONDS = 6.0
TARGET_MEDIAN_MS = 200.0
TARGET_FPS = 10.0


def render_capacity(config: AppConfig, design: str = "lwl") -> dict[str, Any]:
    """Frames per second of one unpaced trial rendered like the live view renders it."""
    width, height = config.explore.frame_size
    space = make_design_space(config)
    height_map = make_height_map(config.terrain)
    render_s: list[float] = []
    with make_simulator(config, space) as simulator:
        simulator.simulate(space.parse(design), height_map, 1, 0)  # builds terrain and robot

        def on_step(body: int, step: int, distance: float) -> None:
            if step == 0:
                colorize(simulator, body)
            started = time.perf_counter()
            jpeg(camera_frame(simulator, body, width, height))
            render_s.append(time.perf_counter() - started)

        started = time.perf_counter()
        simulator.simulate(space.parse(design), height_map, 1, 0, on_step)
        elapsed = time.perf_counter() - started
    return {
        "frames_per_s": round(len(render_s) / elapsed, 1),
        "render_and_jpeg_ms": round(1000 * sum(render_s) / len(render_s), 2),
        "frame_size": [width, height],
    }


def bench_explore(config: AppConfig) -> dict[str, Any]:
    chromium_path()  # fail before starting anything when there is no browser
    args = [f"checkpoint={config.checkpoint}"] if config.checkpoint else []
    app, url = start_explorer(args)
    try:
        if url is None:
            raise UsageError(f"designrl explore did not start (exit code {app.poll()})")
        figures = measure(url, RELEASES, FPS_SECONDS)
    finally:
        app.terminate()  # SIGTERM: the app stops its simulator and exits
        app.wait(timeout=30)
    capacity = render_capacity(config)
    median = figures["all_releases_ms"]["median"]
    return {
        **figures,
        "target_median_ms": TARGET_MEDIAN_MS,
        "median_met": median < TARGET_MEDIAN_MS,
        "render_capacity": capacity,
        "target_fps": TARGET_FPS,
        "fps_met": figures["live_view_fps_in_page"] >= TARGET_FPS,
    }
