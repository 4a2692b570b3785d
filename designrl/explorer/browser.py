"""Driving the explorer page in headless Chromium with Playwright (the benchmark and tests).

Playwright cannot download its own browsers here, so it drives the system's Chromium
(Debian's ``chromium`` package, or ``DESIGNRL_CHROMIUM``). Sliders are moved with the mouse,
as a person would: pressed on the thumb, dragged in small steps (``input`` events, the
page's previews) and released (a ``change`` event, the measured update).
"""

from __future__ import annotations

import contextlib
import os
import shutil
import statistics
import time
from collections.abc import Iterator
from typing import Any

from designrl.errors import UsageError

# Without the background-networking flags Chromium keeps trying to reach Google's hosts,
# which this machine's closed network refuses.
CHROMIUM_ARGS = (
    "--no-sandbox",
    "--disable-gpu",
    "--disable-quic",
    "--no-first-run",
    "--disable-background-networking",
    "--disable-component-update",
    "--disable-sync",
)


# Where the measured drags release the slider (fractions of its range): low and high in
# turn, so every release changes the course and most change the top design.
SLIDER_FRACTIONS = (0.1, 0.75, 0.2, 0.9, 0.3, 0.6)


def chromium_path() -> str:
    for candidate in (
        os.environ.get("DESIGNRL_CHROMIUM"),
        shutil.which("chromium"),
        shutil.which("chromium-browser"),
        shutil.which("google-chrome"),
    ):
        if candidate and os.path.exists(candidate):
            return candidate
    raise UsageError(
        "no Chromium found: install it (Debian: apt-get install chromium) or set "
        "DESIGNRL_CHROMIUM to its path"
    )


@contextlib.contextmanager
def open_page(url: str, width: int = 1400, height: int = 860) -> Iterator[Any]:
    """A Playwright page on the explorer at ``url``, once its first ranking is shown."""
    try:
        from playwright.sync_api import sync_playwright
    except ImportError:
        raise UsageError("driving the page needs Playwright: pip install playwright") from None
    with sync_playwright() as playwright:
        browser = playwright.chromium.launch(
            executable_path=chromium_path(), headless=True, args=list(CHROMIUM_ARGS)
        )
        try:
            page = browser.new_page(viewport={"width": width, "height": height})
            page.goto(url)
            page.wait_for_function("window.explorerStats && explorerStats.releases.length > 0")
            yield page
        finally:
            browser.close()


def stats(page: Any) -> dict[str, Any]:
    return dict(page.evaluate("() => JSON.parse(JSON.stringify(window.explorerStats))"))


def _thumb_x(box: dict[str, float], fraction: float) -> float:
    # Chromium's range thumb is about 16 px wide: its centre runs from 8 px to width - 8 px.
    return box["x"] + 8 + fraction * (box["width"] - 16)


def drag_slider(page: Any, slider: str, value: float, steps: int = 8) -> dict[str, Any]:
    """Drag slider ``#<slider>`` from where it is to ``value`` and release it; returns the
    page's record of that release (``ms``: release to ranking painted) once it is shown."""
    element = page.locator(f"#{slider}")
    box = element.bounding_box()
    low, high, now = (float(element.get_attribute(a) or 0) for a in ("min", "max", "value"))
    now = float(element.input_value())
    before = len(stats(page)["releases"])
    y = box["y"] + box["height"] / 2
    page.mouse.move(_thumb_x(box, (now - low) / (high - low)), y)
    page.mouse.down()
    page.mouse.move(_thumb_x(box, (value - low) / (high - low)), y, steps=steps)
    page.mouse.up()
    page.wait_for_function(f"explorerStats.releases.length > {before}")
    return dict(stats(page)["releases"][-1])


def wait_for_live(page: Any, job_at_least: int, step_at_least: int, timeout_s: float) -> None:
    page.wait_for_function(
        f"explorerStats.liveJob >= {job_at_least} && explorerStats.lastStep >= {step_at_least}",
        timeout=timeout_s * 1000,
    )


def summary(values: list[float]) -> dict[str, float]:
    ordered = sorted(values)
    return {
        "median": round(statistics.median(ordered), 1),
        "p90": round(ordered[min(len(ordered) - 1, int(0.9 * len(ordered)))], 1),
        "max": round(ordered[-1], 1),
        "n": len(ordered),
    }


def measure(url: str, releases: int, fps_seconds: float) -> dict[str, Any]:
    """Slider release to ranking on screen over ``releases`` drags of the height slider
    between low and high positions, then the live view's frame rate in the page."""
    with open_page(url) as page:
        low, high = (float(page.locator("#height").get_attribute(a) or 0) for a in ("min", "max"))
        records = []
        for index in range(releases):
            fraction = SLIDER_FRACTIONS[index % len(SLIDER_FRACTIONS)]
            records.append(drag_slider(page, "height", low + fraction * (high - low)))
        # The live view of the last release: frames counted by the page over fps_seconds.
        page.wait_for_function("explorerStats.liveState === 'running'", timeout=60_000)
        start_frames, start = stats(page)["frames"], time.perf_counter()
        time.sleep(fps_seconds)
        frames = stats(page)["frames"] - start_frames
        elapsed = time.perf_counter() - start
    return {
        "release_to_ranking_ms": summary([r["ms"] for r in records]),
        "release_to_heightmap_ms": summary(
            [r["heightmap_ms"] for r in records if r.get("heightmap_ms") is not None]
        ),
        "server_select_ms": summary([r["server_ms"] for r in records]),
        "live_view_fps_in_page": round(frames / elapsed, 2),
    }
