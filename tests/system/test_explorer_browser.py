"""The explorer in a real browser: headless Chromium (the system's, driven by Playwright)
moves the height slider from low to high on a running ``designrl explore``.

Checked: the height map shown changes; the top-ranked design changes the way exhaustive
simulation of both courses (``designrl rank``) says it should; the live view advances
before and after; "check by simulation" marks every bar; a clicked design drives; a bad
upload is a message on the page. The
page's own release-to-ranking times are reported at the end of the run (the figure is
``designrl bench explore``'s; this test only reports it). The screenshots go to the test
folder, and to ``$DESIGNRL_SCREENSHOT_DIR`` when set (the README's pictures are made so).
"""

from __future__ import annotations

import json
import os
import shutil
import statistics
import time
from pathlib import Path
from typing import Any

import numpy as np
import pytest

from designrl.apps.bench.browser import drag_slider, open_page, stats, wait_for_live
from designrl.apps.explorer.controls import spacing_for
from tests.system.servers import explorer, run_designrl

pytestmark = pytest.mark.slow
REQUIRE_SYSTEM_TOOLS = os.environ.get("DESIGNRL_REQUIRE_SYSTEM_TOOLS") == "1"
FIGURES: dict[str, str] = {}  # printed at the end of the run by conftest


@pytest.fixture(scope="module", autouse=True)
def _browser_available() -> None:
    try:
        import playwright  # noqa: F401

        from designrl.apps.bench.browser import chromium_path

        chromium_path()
    except Exception as error:  # ImportError, or UsageError naming the missing browser
        if REQUIRE_SYSTEM_TOOLS:
            pytest.fail(f"the browser test needs Playwright and Chromium: {error}")
        pytest.skip(f"the browser test needs Playwright and Chromium: {error}")


def _simulated(folder: Path, terrain: dict[str, Any]) -> dict[str, float]:
    """Every valid design simulated on the page's course: design -> mean distance (m)."""
    spacing = spacing_for(terrain["density"])
    result = run_designrl(
        folder,
        "rank",
        f"terrain.max_block_height=[{terrain['height']!r},{terrain['height']!r}]",
        f"terrain.min_block_distance=[{spacing!r},{spacing!r}]",
        f"terrain.seed={terrain['seed']}",
        "output=json",
        timeout=600,
    )
    assert result.returncode == 0, result.stderr[-2000:]
    ranking = json.loads(result.stdout)
    assert ranking["terrain"]["max_height_m"] == pytest.approx(terrain["max_height_m"], abs=1e-4)
    return {d["design"]: d["mean"] for d in ranking["designs"]}


def _terrain(page: Any) -> dict[str, Any]:
    """The terrain the page shows, as the server described it."""
    return dict(page.evaluate("() => window.explorerLastView.terrain"))


def _screenshot(page: Any, folder: Path, name: str) -> None:
    page.screenshot(path=str(folder / name), full_page=True)
    if os.environ.get("DESIGNRL_SCREENSHOT_DIR"):
        shutil.copy(folder / name, Path(os.environ["DESIGNRL_SCREENSHOT_DIR"]) / name)


def _live_frame(page: Any) -> bytes:
    return bytes(page.locator("#live-frame").screenshot())


def test_moving_the_height_slider_changes_map_ranking_and_live_view(tmp_path: Path) -> None:
    with explorer(tmp_path) as app, open_page(app.url) as page:
        # Low: near-flat blocks.
        low = drag_slider(page, "height", 0.02)
        low_terrain = _terrain(page)
        low_map = page.locator("#heightmap").get_attribute("src")
        low_picture = page.locator("#heightmap").screenshot()
        low_job = stats(page)["liveJob"]
        wait_for_live(page, low_job, 3, timeout_s=60)
        before = (stats(page)["lastStep"], stats(page)["frames"], _live_frame(page))
        wait_for_live(page, low_job, before[0] + 6, timeout_s=30)
        after = (stats(page)["lastStep"], stats(page)["frames"], _live_frame(page))
        assert after[0] > before[0] and after[1] > before[1]
        assert after[2] != before[2], "the live view did not change"
        assert page.locator("#live-design").inner_text() == f"design {low['top']}"
        _screenshot(page, tmp_path, "explorer-low.png")

        # High: tall blocks, the same course layout.
        high = drag_slider(page, "height", 0.15)
        high_terrain = _terrain(page)
        assert high_terrain["height"] > low_terrain["height"] + 0.1
        assert page.locator("#heightmap").get_attribute("src") != low_map
        assert page.locator("#heightmap").screenshot() != low_picture
        high_job = stats(page)["liveJob"]
        assert high_job is not None
        page.wait_for_function(f"explorerStats.liveJob > {low_job}", timeout=30_000)
        high_job = stats(page)["liveJob"]
        wait_for_live(page, high_job, 6, timeout_s=60)
        assert page.locator("#live-design").inner_text() == f"design {high['top']}"
        distance = page.locator("#live-distance").inner_text()
        assert distance.endswith(" m") and distance != "0.00 m"
        assert page.locator("#message").inner_text() == ""

        # "Check by simulation": every design simulated on this course, shown on the bars.
        page.locator("#check").click()
        page.wait_for_function(
            "document.querySelector('#check-result').textContent.startsWith(\"Simulation's best\")",
            timeout=240_000,
        )
        assert page.locator(".sim-tick").count() == page.locator(".bar-row").count()
        checked = page.locator("#check-result").inner_text()
        assert f"The network's top design {high['top']} is simulation's #" in checked
        _screenshot(page, tmp_path, "explorer-high.png")

        # A click on another design drives it; a bad upload is a message on the page.
        other = page.locator(".bar-row").nth(2)
        clicked = other.get_attribute("data-design")
        other.click()
        page.wait_for_function(
            f"document.querySelector('#live-design').textContent === 'design {clicked}'",
            timeout=30_000,
        )
        bad = tmp_path / "not-a-map.png"
        bad.write_bytes(b"this is not a PNG")
        page.locator("#upload-box summary").click()
        page.locator("#upload").set_input_files(str(bad))
        page.wait_for_function("document.querySelector('#message').textContent !== ''")
        assert "'not-a-map.png': not a readable PNG" in page.locator("#message").inner_text()

        # A site and a route over it: the route panel shows the map and the route's ranking.
        site = tmp_path / "site.npy"
        np.save(site, np.zeros((80, 300), np.float32))  # 30 x 8 m at the form's cell size
        page.locator("#cell-size").fill("0.1")
        page.locator("#upload").set_input_files(str(site))
        page.wait_for_function("!document.querySelector('#route-upload').disabled")
        route = tmp_path / "route.yaml"
        route.write_text("waypoints: [[1, 4], [28, 4]]\n")
        page.locator("#route-upload").set_input_files(str(route))
        page.wait_for_function("!document.querySelector('#route-panel').hidden", timeout=30_000)
        caption = page.locator("#route-caption").inner_text()
        assert caption.startswith("route.yaml over site.npy: 27.0 m, 2 segments"), caption
        rows = page.locator("#route-designs tbody tr")
        assert rows.count() == 12  # every valid design of the default space
        assert page.locator("#route-image").evaluate("img => img.naturalWidth") > 600
        _screenshot(page, tmp_path, "explorer-route.png")

        # A few more releases for the latency report.
        for index in range(10):
            drag_slider(page, "height", 0.03 if index % 2 else 0.13)
        releases = stats(page)["releases"][1:]  # the first is the page load, not a release
        time.sleep(0.1)

    # The top design changes as exhaustive simulation says: on the tall course the new top
    # design drives farther than the old one, on the flat course the old one farther.
    assert low["top"] != high["top"]
    simulated_low = _simulated(tmp_path, low_terrain)
    simulated_high = _simulated(tmp_path, high_terrain)
    assert simulated_high[high["top"]] > simulated_high[low["top"]], simulated_high
    assert simulated_low[low["top"]] > simulated_low[high["top"]], simulated_low
    # And each is among the five best that simulation finds for its course (Table 1's check).
    for top, simulated in ((low["top"], simulated_low), (high["top"], simulated_high)):
        assert top in sorted(simulated, key=simulated.__getitem__, reverse=True)[:5], simulated

    times = [r["ms"] for r in releases]
    assert all(t > 0 for t in times)
    FIGURES["explorer release to ranking (browser test)"] = (
        f"median {statistics.median(times):.0f} ms, max {max(times):.0f} ms over "
        f"{len(times)} releases"
    )
