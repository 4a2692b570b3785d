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
import time
from collections.abc import Iterator
from typing import Any

import numpy as np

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


def release_fractions(count: int) -> list[float]:
    """Where the measured drags release a slider (fractions of its range): a low and a high
    position in turn, no position twice, so every release asks for a course not made yet."""
    lows = [0.02 + 0.42 * i / max(1, count // 2) for i in range((count + 1) // 2)]
    highs = [0.98 - 0.42 * i / max(1, count // 2) for i in range(count // 2)]
    return [lows[i // 2] if i % 2 == 0 else highs[i // 2] for i in range(count)]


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
    low, high = (float(element.get_attribute(a) or 0) for a in ("min", "max"))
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
    return {
        "median": round(float(np.median(values)), 1),
        "p90": round(float(np.percentile(values, 90)), 1),
        "max": round(max(values), 1),
        "n": len(values),
    }


def _drags(page: Any, slider: str, releases: int) -> list[dict[str, Any]]:
    element = page.locator(f"#{slider}")
    low, high = (float(element.get_attribute(a) or 0) for a in ("min", "max"))
    return [
        drag_slider(page, slider, low + fraction * (high - low))
        for fraction in release_fractions(releases)
    ]


def _figures(records: list[dict[str, Any]]) -> dict[str, Any]:
    return {
        "release_to_ranking_ms": summary([r["ms"] for r in records]),
        "release_to_heightmap_ms": summary(
            [r["heightmap_ms"] for r in records if r.get("heightmap_ms") is not None]
        ),
        "server_ms": summary([r["server_ms"] for r in records]),
    }


def measure(url: str, releases: int, fps_seconds: float) -> dict[str, Any]:
    """Slider release to ranking on screen: ``releases`` drags of the height slider, then of
    the density slider (its top end makes the densest, slowest courses), each released at a
    position not used before; then the live view's frame rate in the page."""
    with open_page(url) as page:
        height = _drags(page, "height", releases)
        density = _drags(page, "density", releases)
        # The live view of the last release: frames counted by the page over fps_seconds.
        page.wait_for_function("explorerStats.liveState === 'running'", timeout=60_000)
        start_frames, start = stats(page)["frames"], time.perf_counter()
        time.sleep(fps_seconds)
        frames = stats(page)["frames"] - start_frames
        elapsed = time.perf_counter() - start
    return {
        "height_slider": _figures(height),
        "density_slider": _figures(density),
        "all_releases_ms": summary([r["ms"] for r in height + density]),
        "live_view_fps_in_page": round(frames / elapsed, 2),
    }
