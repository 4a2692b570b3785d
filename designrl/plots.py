"""Pictures of results: a ranking beside the height map it was simulated on."""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path

import numpy as np

from designrl.atomic import atomic_write
from designrl.sim import EvaluationResult
from designrl.terrain import HeightMap


def save_ranking_plot(
    path: Path, title: str, height_map: HeightMap, results: Sequence[EvaluationResult]
) -> None:
    """Write a PNG: the course's height map on top, simulated means with min-max whiskers
    below. Written to a temporary file first, so a failed write leaves nothing behind."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    figure, (top, bottom) = plt.subplots(
        2, 1, figsize=(9, 7), gridspec_kw={"height_ratios": [1, 1.6]}
    )
    x0, x1 = height_map.x_range
    y0, y1 = height_map.y_range
    image = top.imshow(
        height_map.heights.T,
        origin="lower",
        extent=(x0, x1, y0, y1),
        cmap="terrain",
        vmin=0.0,
        vmax=max(0.15, height_map.max_height),
    )
    top.plot([0], [0], marker="o", color="red")
    top.set_xlabel("x (m), robots drive toward +x from the red dot")
    top.set_ylabel("y (m)")
    top.set_title(title)
    figure.colorbar(image, ax=top, label="height (m)")
    names = [r.design for r in results]
    means = np.array([r.mean for r in results])
    errors = np.array([[r.mean - r.min for r in results], [r.max - r.mean for r in results]])
    colours = [
        "tab:green" if "l" not in n else "tab:brown" if "w" not in n else "tab:olive" for n in names
    ]
    bottom.bar(names, means, yerr=errors, capsize=4, color=colours)
    bottom.set_ylabel("distance in 150 steps (m), mean and min-max")
    bottom.set_xlabel("design (front, middle, back): green wheels only, brown legs only")
    figure.tight_layout()
    try:
        with atomic_write(Path(path)) as temporary:
            figure.savefig(temporary, dpi=110)
    finally:
        plt.close(figure)
