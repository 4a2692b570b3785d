"""Pictures of results: rankings beside the height map they were simulated on, evaluation
bar charts, learning curves. Every figure is written atomically."""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from designrl.runtime.files import atomic_write
from designrl.sim.simulator import SimulationResult
from designrl.sim.terrain import HeightMap

if TYPE_CHECKING:  # only their types: plotting a ranking needs no torch
    from designrl.evaluate.comparison import Table1Row
    from designrl.select.route_ranking import RouteDesign
    from designrl.sim.route import Route, Segment
    from designrl.sim.terrain import FileMap


def _pyplot() -> Any:
    # The backend must be chosen before pyplot is imported, and only plotting commands pay
    # for matplotlib's import.
    import matplotlib

    matplotlib.use("Agg")  # headless
    import matplotlib.pyplot as plt

    return plt


def draw_height_map(figure: Any, axis: Any, height_map: HeightMap, title: str) -> None:
    """The course seen from above, start marked, heights coloured."""
    x0, x1 = height_map.x_range
    y0, y1 = height_map.y_range
    image = axis.imshow(
        height_map.heights.T,
        origin="lower",
        extent=(x0, x1, y0, y1),
        cmap="terrain",
        vmin=min(0.0, float(height_map.heights.min())),  # a measured map dips below the start
        vmax=max(0.15, height_map.max_height),
    )
    axis.plot([0], [0], marker="o", color="red")
    axis.set_xlabel("x (m), robots drive toward +x from the red dot")
    axis.set_ylabel("y (m)")
    axis.set_title(title)
    figure.colorbar(image, ax=axis, label="height (m)")


def save_figure(figure: Any, path: Path, dpi: int = 110) -> None:
    plt = _pyplot()
    try:
        figure.tight_layout()
        with atomic_write(Path(path)) as temporary:
            figure.savefig(temporary, dpi=dpi)
    finally:
        plt.close(figure)


def save_patch_plot(maps: Sequence[tuple[str, HeightMap]], path: Path) -> None:
    """Height maps one above the other, each with its title (the real-terrain patches)."""
    plt = _pyplot()
    figure, axes = plt.subplots(len(maps), 1, figsize=(9, 2.3 * len(maps)), squeeze=False)
    for axis, (title, height_map) in zip(axes[:, 0], maps, strict=True):
        draw_height_map(figure, axis, height_map, title)
    save_figure(figure, path)


def save_ranking_plot(
    path: Path, title: str, height_map: HeightMap, results: Sequence[SimulationResult]
) -> None:
    """The course's height map on top, simulated means with min-max whiskers below."""
    plt = _pyplot()
    figure, (top, bottom) = plt.subplots(
        2, 1, figsize=(9, 7), gridspec_kw={"height_ratios": [1, 1.6]}
    )
    draw_height_map(figure, top, height_map, title)
    names = [r.design for r in results]
    means = np.array([r.mean for r in results])
    errors = np.array([[r.mean - r.min for r in results], [r.max - r.mean for r in results]])
    colours = [
        "tab:green" if "l" not in n else "tab:brown" if "w" not in n else "tab:olive" for n in names
    ]
    bottom.bar(names, means, yerr=errors, capsize=4, color=colours)
    bottom.set_ylabel("distance in 150 steps (m), mean and min-max")
    bottom.set_xlabel("design (front, middle, back): green wheels only, brown legs only")
    save_figure(figure, path)


def save_route_plot(
    path: Path,
    file_map: FileMap,
    route: Route,
    segments: Sequence[Segment],
    ranking: Sequence[RouteDesign],
    value: str,
) -> None:
    """The map from above with the route and each segment's course window numbered; below,
    the designs for the whole route: the worst segment as the bar, the mean as a dot."""
    plt = _pyplot()
    width, height = file_map.size_m
    figure, (top, bottom) = plt.subplots(
        2,
        1,
        figsize=(10, 4 + 8 * min(1.0, height / width)),
        gridspec_kw={"height_ratios": [1.2, 1]},
    )
    image = top.imshow(
        file_map.heights.T, origin="lower", extent=(0, width, 0, height), cmap="terrain"
    )
    figure.colorbar(image, ax=top, label="height (m)", fraction=0.025, pad=0.02)
    top.plot(*route.waypoints.T, color="red", linewidth=1.5, label="route")
    for segment in segments:
        course = segment.height_map
        (u0, u1), (v0, v1) = course.x_range, course.y_range
        a = np.radians(segment.heading_deg)
        d, n = np.array([np.cos(a), np.sin(a)]), np.array([-np.sin(a), np.cos(a)])
        corners = [
            np.array(segment.start) + u * d + v * n
            for u, v in ((u0, v0), (u1, v0), (u1, v1), (u0, v1), (u0, v0))
        ]
        top.plot(*np.array(corners).T, color="black", linewidth=0.8)
        top.annotate(
            str(segment.index),
            segment.start,
            color="black",
            fontsize=9,
            xytext=(3, 3),
            textcoords="offset points",
        )
    top.set_xlabel("x (m, east)")
    top.set_ylabel("y (m, north)")
    top.set_title(f"route {route.source.name}: {len(segments)} course windows")
    names = [r.design for r in ranking]
    bottom.bar(names, [r.worst for r in ranking], color="tab:blue", label="worst segment")
    bottom.plot(names, [r.mean for r in ranking], "o", color="black", label="mean over segments")
    bottom.set_ylabel(f"{value}: distance in 150 steps (m)")
    bottom.set_xlabel("design, best for the route first")
    bottom.legend()
    save_figure(figure, path)


def plot_course(row: Table1Row, height_map: HeightMap, path: Path) -> None:
    """Simulated mean with min-max whiskers beside the estimate, for every design, below the
    course's height map."""
    plt = _pyplot()
    designs = sorted(row.designs, key=lambda d: -row.designs[d].mean)
    outcomes = [row.designs[d] for d in designs]
    means = np.array([o.mean for o in outcomes])
    lows = means - np.array([o.min for o in outcomes])
    highs = np.array([o.max for o in outcomes]) - means
    estimates = [o.estimate for o in outcomes]
    figure, (top, bottom) = plt.subplots(
        2, 1, figsize=(9, 7), gridspec_kw={"height_ratios": [1, 1.6]}
    )
    draw_height_map(
        figure,
        top,
        height_map,
        f"{row.terrain_class} test course (seed {row.seed}): top-5 overlap {row.overlap}/5",
    )
    positions = np.arange(len(designs))
    bottom.bar(positions - 0.2, means, 0.4, yerr=[lows, highs], capsize=3, label="simulated")
    bottom.bar(positions + 0.2, estimates, 0.4, label="estimated (terminal Q)")
    bottom.set_xticks(positions, designs)
    bottom.set_ylabel("distance in 150 steps (m)")
    bottom.legend()
    save_figure(figure, path, dpi=100)


def plot_learning_curves(history: dict[str, list[tuple[int, float]]], path: Path) -> None:
    plt = _pyplot()
    keys = [
        k
        for k in ("train/episode_reward", "train/td_loss", "train/q_mean", "eval/greedy_distance")
        if history.get(k)
    ]
    figure, axes = plt.subplots(len(keys), 1, figsize=(8, 2.4 * len(keys)), squeeze=False)
    for axis, key in zip(axes[:, 0], keys, strict=True):
        steps, values = zip(*history[key], strict=True)
        axis.plot(steps, values)
        axis.set_ylabel(key.split("/")[-1])
    axes[-1, 0].set_xlabel("episode")
    save_figure(figure, path, dpi=100)


def plot_controller_training(history: dict[str, list[tuple[int, float]]], path: Path) -> None:
    """``train-controller``'s curve: the population's fitness per generation, and the mean
    policy's distance on the fixed evaluation courses against the scripted gait's
    (generation 0)."""
    plt = _pyplot()
    figure, (fitness, evaluation) = plt.subplots(2, 1, figsize=(8, 5.6), sharex=True)
    for key, label in (
        ("fitness/mean", "population mean"),
        ("fitness/max", "population best"),
        ("fitness/mean_policy", "mean policy"),
    ):
        if history.get(key):
            steps, values = zip(*history[key], strict=True)
            fitness.plot(steps, values, label=label, linewidth=1)
    fitness.set_ylabel("distance on the\ngeneration's pairs (m)")
    fitness.legend(fontsize=8)
    fitness.grid(alpha=0.3)
    if history.get("eval/mean_distance"):
        steps, values = zip(*history["eval/mean_distance"], strict=True)
        evaluation.plot(steps, values, marker="o", markersize=3, label="mean policy")
        evaluation.axhline(values[0], color="grey", linestyle="--", label="scripted gait")
        evaluation.legend(fontsize=8)
    evaluation.set_ylabel("mean distance on the\nevaluation courses (m)")
    evaluation.set_xlabel("generation")
    evaluation.grid(alpha=0.3)
    save_figure(figure, path, dpi=100)


def plot_quality_curves(
    table: dict[str, dict[str, dict[str, Any]]],
    noise_floor: dict[str, float] | None,
    path: Path,
) -> None:
    """Top-1 regret, top-5 overlap and (where measured) course knowledge against training
    episodes: one line per variant (mean over seeds, a band of one std), the simulator's own
    noise floor dashed."""
    plt = _pyplot()
    panels = [
        ("regret_top1", "top-1 regret (%)", 100.0),
        ("overlap_top5", "top-5 overlap", 1.0),
        ("course_knowledge", "course knowledge", 1.0),
    ]
    panels = [
        p
        for p in panels
        if all(p[0] in entry for by_budget in table.values() for entry in by_budget.values())
    ]
    figure, axes = plt.subplots(1, len(panels), figsize=(5.5 * len(panels), 4), squeeze=False)
    for axis, (measure, label, scale) in zip(axes[0], panels, strict=True):
        for variant, by_budget in table.items():
            budgets = sorted(int(b) for b in by_budget)
            mean = np.array([by_budget[str(b)][measure]["mean"] for b in budgets]) * scale
            std = np.array([by_budget[str(b)][measure]["std"] for b in budgets]) * scale
            seeds = len(by_budget[str(budgets[0])][measure]["seeds"])
            runs = f"{seeds} seed" if seeds == 1 else f"{seeds} seeds"
            axis.plot(budgets, mean, marker="o", label=f"{variant} ({runs})")
            axis.fill_between(budgets, mean - std, mean + std, alpha=0.2)
        if noise_floor is not None and measure in noise_floor:
            axis.axhline(
                noise_floor[measure] * scale,
                color="grey",
                linestyle="--",
                label="simulator vs itself",
            )
        axis.set_xlabel("training episodes")
        axis.set_ylabel(label)
        axis.grid(alpha=0.3)
    axes[0][0].legend()
    figure.suptitle("Selection quality on held-out courses, mean over classes")
    save_figure(figure, path, dpi=100)


def save_controller_plot(
    table: dict[str, dict[str, dict[str, Any]]],
    designs: Sequence[str],
    path: Path,
    course_end: float | None = None,
) -> None:
    """Mean distance of every design under the scripted and the learned controller, one
    panel per class, bars with the spread over perturbed starts; a dashed line at the
    course's far edge (no trial can go farther)."""
    plt = _pyplot()
    classes = list(table)
    figure, axes = plt.subplots(len(classes), 1, figsize=(10, 2.8 * len(classes)), squeeze=False)
    x = np.arange(len(designs))
    for axis, terrain_class in zip(axes[:, 0], classes, strict=True):
        for offset, name in ((-0.2, "scripted"), (0.2, "learned")):
            rows = [table[terrain_class][d][name] for d in designs]
            axis.bar(
                x + offset,
                [r["mean"] for r in rows],
                0.4,
                yerr=[r["spread"] for r in rows],
                capsize=2,
                label=name,
            )
        if course_end is not None:
            axis.axhline(course_end, color="grey", linestyle="--", linewidth=1, label="course end")
        axis.set_xticks(x, list(designs))
        axis.set_ylabel("distance (m)")
        axis.set_title(f"{terrain_class}: mean over courses, error bar: spread over starts")
        axis.grid(axis="y", alpha=0.3)
    axes[0, 0].legend()
    save_figure(figure, path, dpi=100)


def save_wheel_leg_plot(table: dict[str, dict[str, dict[str, Any]]], path: Path) -> None:
    """Mean distance per design (and per way of driving its wheel-legs), a panel per class."""
    plt = _pyplot()
    classes = list(table)
    figure, axes = plt.subplots(len(classes), 1, figsize=(11, 2.6 * len(classes)), squeeze=False)
    for axis, terrain_class in zip(axes[:, 0], classes, strict=True):
        ways = ["roll", "walk", "both"]
        # The references (no way to choose) first, then each way's designs together.
        labels = sorted(
            table[terrain_class],
            key=lambda k: (0, "", k) if "/" not in k else (1, ways.index(k.split("/")[1]), k),
        )
        colours = [
            "tab:gray"
            if "/" not in label
            else f"C{['roll', 'walk', 'both'].index(label.split('/')[1])}"
            for label in labels
        ]
        axis.bar(labels, [table[terrain_class][k]["mean"] for k in labels], color=colours)
        axis.tick_params(axis="x", labelrotation=45, labelsize=8)
        axis.set_ylabel("distance (m)")
        axis.set_title(f"{terrain_class}: design/way of driving its wheel-legs (h)")
        axis.grid(axis="y", alpha=0.3)
    save_figure(figure, path, dpi=100)


def save_drift_plot(paths: dict[str, list[tuple[float, float]]], path: Path) -> None:
    """Each design's path over flat ground (one trial): lateral offset against distance."""
    plt = _pyplot()
    figure, axis = plt.subplots(figsize=(10, 4))
    for index, (design, points) in enumerate(paths.items()):
        xs, ys = zip(*points, strict=True)
        axis.plot(xs, ys, label=design, color=f"C{index % 10}", lw=1.2)
    axis.axhline(0.0, color="black", lw=0.5)
    axis.set_xlabel("x (m)")
    axis.set_ylabel("lateral offset y (m)")
    axis.set_title("lopsided designs on flat ground: the heading control steers back to y = 0")
    axis.legend(fontsize=7, ncol=4)
    axis.grid(alpha=0.3)
    save_figure(figure, path, dpi=100)


def save_search_plot(
    table: dict[str, dict[str, dict[str, float]]],
    spread: dict[str, dict[str, dict[str, float]]],
    designs: int,
    path: Path,
) -> None:
    """Regret against simulations per course, a panel per class: random search and TPE
    (bands: one standard deviation over courses and seeds), the selector at 0 and with
    verification, and exhaustive simulation at the space's size (the truth's own noise)."""
    plt = _pyplot()
    classes = list(table)
    figure, axes = plt.subplots(1, len(classes), figsize=(4.2 * len(classes), 3.8), squeeze=False)
    for axis, name in zip(axes[0], classes, strict=True):
        rows = table[name]
        for method, colour in (("random", "C0"), ("tpe", "C1")):
            budgets = [int(b) for b in rows[method]]
            means = np.array(list(rows[method].values()))
            stds = np.array(list(spread[name][method].values()))
            axis.plot(budgets, means, "o-", color=colour, label=method)
            axis.fill_between(budgets, means - stds, means + stds, color=colour, alpha=0.15)
        selector = rows["selector"]["0"]
        axis.axhline(selector, color="C2", ls="--", label="selector, 0 simulations")
        if "selector+verify" in rows:
            ks = [int(k) for k in rows["selector+verify"]]
            axis.plot(
                ks,
                list(rows["selector+verify"].values()),
                "s",
                color="C2",
                label="selector + verify=K",
            )
        axis.plot(
            [designs],
            [rows["exhaustive"][str(designs)]],
            "k*",
            ms=10,
            label="exhaustive (noise floor)",
        )
        axis.set_xscale("log")
        ticks = sorted({*(int(b) for b in rows["random"]), designs})
        axis.set_xticks(ticks, [str(t) for t in ticks])
        axis.minorticks_off()
        axis.set_xlabel("simulations per course")
        axis.set_ylabel("regret (%)")
        axis.set_title(name)
        axis.grid(alpha=0.3)
    axes[0, 0].legend(fontsize=7)
    save_figure(figure, path, dpi=100)


def plot_surrogate(by_class: dict[str, dict[str, Any]], path: Path) -> None:
    """``bench surrogate``: per class, top-1 regret and course knowledge of the surrogate
    (its seeds' mean, their spread as the error bar) beside the selector, the class
    constant and the noise floor."""
    plt = _pyplot()
    classes = list(by_class)
    rankers = ("surrogate", "selector", "class_constant", "noise_floor")
    figure, axes = plt.subplots(1, 2, figsize=(10, 3.8))
    width = 0.8 / len(rankers)
    for axis, measure, label, scale in (
        (axes[0], "regret_top1", "top-1 regret (%)", 100.0),
        (axes[1], "course_knowledge", "course knowledge", 1.0),
    ):
        for r, ranker in enumerate(rankers):
            heights, errors = [], []
            for c in classes:
                value = by_class[c].get(ranker, {}).get(measure)
                if isinstance(value, dict):
                    heights.append(value["mean"] * scale)
                    errors.append(value["std"] * scale)
                else:
                    heights.append(np.nan if value is None else value * scale)
                    errors.append(0.0)
            axis.bar(
                np.arange(len(classes)) + (r - (len(rankers) - 1) / 2) * width,
                heights,
                width,
                yerr=errors,
                label=ranker.replace("_", " "),
            )
        axis.set_xticks(np.arange(len(classes)), classes)
        axis.set_ylabel(label)
    axes[0].legend(fontsize=8)
    axes[1].set_title("knows how each course reorders the designs", fontsize=9)
    save_figure(figure, path)
