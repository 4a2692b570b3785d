"""Regenerate the README's MLflow UI screenshots from a store this project wrote.

    .venv/bin/python docs/screenshot_mlflow.py STORE_DIR [OUT_DIR]

STORE_DIR holds the ``mlflow.db`` of a ``designrl train -m ...`` sweep (and ``mlartifacts``).
It starts ``mlflow ui`` on 127.0.0.1, drives Debian's Chromium with Playwright
(``pip install playwright``; no browser download: ``/usr/bin/chromium``), and writes
``mlflow-sweep-runs.png`` and ``mlflow-sweep-chart.png``.
"""

from __future__ import annotations

import contextlib
import os
import signal
import socket
import subprocess
import sys
import time
import urllib.request
from pathlib import Path

from designrl.apps.bench.browser import CHROMIUM_ARGS, chromium_path

# The run table's columns: what a sweep varies and what it compares.
SHOWN_COLUMNS = (
    "dqn.lr",
    "seed",
    "eval/greedy_distance",
    "eval/estimate_error",
    "perf/evals_per_s",
)


def _free_port() -> int:
    with socket.socket() as probe:
        probe.bind(("127.0.0.1", 0))
        return int(probe.getsockname()[1])


def main(store: Path, out: Path) -> None:
    from mlflow.tracking import MlflowClient
    from playwright.sync_api import sync_playwright

    uri = f"sqlite:///{store.resolve() / 'mlflow.db'}"
    experiment = MlflowClient(uri).get_experiment_by_name("designrl")
    port = _free_port()
    server = subprocess.Popen(
        [str(Path(sys.executable).parent / "mlflow"), "ui", "--backend-store-uri", uri,
         "--host", "127.0.0.1", "--port", str(port), "--workers", "1"],
        cwd=store, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL, start_new_session=True,
    )  # fmt: skip
    base = f"http://127.0.0.1:{port}"
    try:
        for _ in range(120):
            with contextlib.suppress(OSError):
                if urllib.request.urlopen(f"{base}/health", timeout=2).status == 200:
                    break
            time.sleep(0.5)
        out.mkdir(parents=True, exist_ok=True)
        with sync_playwright() as playwright:
            browser = playwright.chromium.launch(
                executable_path=chromium_path(), args=list(CHROMIUM_ARGS)
            )
            page = browser.new_page(viewport={"width": 1600, "height": 900})
            runs = f"{base}/#/experiments/{experiment.experiment_id}/runs"
            page.goto(runs)
            page.get_by_text("sweep__", exact=False).first.wait_for(timeout=90_000)
            # The assistant side panel would take a third of the picture.
            with contextlib.suppress(Exception):
                page.locator("[aria-label='Close']").last.click(timeout=3000)
            page.wait_for_timeout(2000)
            # Expand the sweep's parent run: its jobs are nested beneath it.
            page.get_by_text("sweep__", exact=False).first.locator(
                "xpath=ancestor::*[@role='gridcell' or @role='cell'][1]"
            ).locator("button").first.click(timeout=10_000)
            page.wait_for_timeout(1500)
            # Show the figures the sweep compares beside each run.
            page.get_by_role("button", name="Columns", exact=True).click()
            page.wait_for_timeout(1000)
            search = page.get_by_placeholder("Search columns")
            for column in ("Dataset", "Source", *SHOWN_COLUMNS):
                search.fill(column)
                page.wait_for_timeout(500)
                page.get_by_text(column, exact=True).last.click()
            search.fill("")
            page.keyboard.press("Escape")
            page.screenshot(path=str(out / "mlflow-sweep-runs.png"))
            page.goto(f"{runs}?compareRunsMode=CHART")
            page.wait_for_timeout(10_000)
            page.screenshot(path=str(out / "mlflow-sweep-chart.png"))
            browser.close()
    finally:
        os.killpg(server.pid, signal.SIGTERM)
        server.wait(timeout=30)
    print(f"written to {out}")


if __name__ == "__main__":
    main(Path(sys.argv[1]), Path(sys.argv[2]) if len(sys.argv) > 2 else Path("docs/images"))
