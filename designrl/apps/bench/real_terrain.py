"""``designrl bench real``: the selector on real elevation patches it never trained on,
beside generated courses, each against exhaustive simulation with its own noise floor.

Rows: every generated class of ``evaluation.classes`` (held-out courses of ``evaluate``,
as many per class as there are patches) and one row per relief of
``evaluation.real_reliefs`` (the patches of ``designrl.sim.dem_samples`` at that relief).
Every row has the selector, the baselines of ``evaluate`` and the simulator against
itself with other trial seeds, and the selector's paired difference in regret to the
best-on-average design with its bootstrap interval.
"""

from __future__ import annotations

import dataclasses
import json
import time
from pathlib import Path
from typing import Any

from tqdm import tqdm

from designrl.apps.evaluation_run import class_presets, make_evaluation
from designrl.config.schema import AppConfig
from designrl.evaluate.comparison import (
    NOISE_FLOOR,
    Evaluation,
    EvaluationCourse,
    EvaluationReport,
    test_seed,
)
from designrl.evaluate.plots import save_patch_plot
from designrl.evaluate.report import write_text_atomically
from designrl.rl.rollouts import PoolOnDemand, make_rollout_pool
from designrl.select.reference import checkpoint_or_reference
from designrl.select.selector import check_compatible, load_selector
from designrl.sim.cache import close_store, open_store
from designrl.sim.dem_samples import PATCHES, patch_course
from designrl.sim.factory import make_design_space
from designrl.sim.terrain import HeightMap, generate_height_map

RANKERS = ("selector", "best_on_average", "hand_rule", "random", NOISE_FLOOR)


def real_class(relief: float) -> str:
    return f"real_{relief:g}m"


def _courses(
    config: AppConfig, evaluation: Evaluation, run_seed: int
) -> tuple[list[EvaluationCourse], dict[str, list[dict[str, Any]]]]:
    """The generated held-out courses and the real patches, and what each patch is like."""
    patches = PATCHES[: config.evaluation.real_patches]
    courses = []
    for terrain_class in config.evaluation.classes:
        for index in range(1, len(patches) + 1):
            terrain = evaluation.course(terrain_class, test_seed(run_seed, terrain_class, index))
            courses.append(
                EvaluationCourse(terrain_class, index, terrain, generate_height_map(terrain))
            )
    about: dict[str, list[dict[str, Any]]] = {}
    for relief in config.evaluation.real_reliefs:
        name = real_class(relief)
        about[name] = []
        for index, patch in enumerate(patches, start=1):
            height_map, facts = patch_course(patch, config.terrain, relief)
            # The patch's index seeds its trials; its map travels with every job.
            terrain = evaluation.course(name, index)
            courses.append(EvaluationCourse(name, index, terrain, height_map, ship_map=True))
            about[name].append({"patch": patch.name, "source": patch.source, **facts})
    return courses, about


def _rows(report: EvaluationReport) -> dict[str, Any]:
    rows: dict[str, Any] = {}
    for terrain_class, rankers in report.classes.items():
        row: dict[str, Any] = {}
        for ranker in RANKERS:
            if ranker in rankers:
                stats = rankers[ranker]
                row[ranker] = {
                    "regret_top1": round(stats.regret_top1.mean, 4),
                    "regret_top1_std": round(stats.regret_top1.std, 4),
                    "overlap_top5": round(stats.overlap_top5.mean, 2),
                    "spearman": round(stats.spearman.mean, 3),
                }
        for c in report.comparisons.get(terrain_class, ()):
            if c.other == "best_on_average":
                row["selector_minus_best_on_average"] = {
                    "mean": round(c.mean, 4),
                    "low": round(c.low, 4),
                    "high": round(c.high, 4),
                    "verdict": c.verdict,
                    "courses": c.courses,
                }
        rows[terrain_class] = row
    return rows


def _choice(report: EvaluationReport, terrain_class: str, index: int) -> dict[str, Any]:
    """The selector's design on one course and simulation's best, with their means."""
    for c in report.choices:
        if c.terrain_class == terrain_class and c.index == index:
            return {
                "selected": c.selected,
                "selected_m": round(c.selected_m, 3),
                "best": c.best,
                "best_m": round(c.best_m, 3),
            }
    return {}


def bench_real(config: AppConfig) -> dict[str, Any]:
    """The real-terrain table (see the module docstring); a plot of every patch with its
    selected and simulated-best design goes to ``evaluation.output_dir``."""
    source = checkpoint_or_reference(config)
    selector = load_selector(source, config.logger)
    space = make_design_space(config)
    check_compatible(selector, space, config.terrain.observation, config.controller)
    reliefs = [real_class(r) for r in config.evaluation.real_reliefs]
    presets = class_presets(config)
    for name in reliefs:
        # Labels and trial seeds only: a patch's map travels with its jobs.
        presets[name] = dataclasses.replace(config.terrain, name=name, file=None)
    settings = dataclasses.replace(
        config.evaluation, classes=[*config.evaluation.classes, *reliefs], noise_floor=True
    )
    store = open_store(settings.cache, settings.store_path().resolve(), "evaluation.cache_path")
    pool = PoolOnDemand(lambda: make_rollout_pool(config)[0])
    started = time.perf_counter()
    try:
        evaluation = make_evaluation(config, settings, presets, selector, pool, store)
        courses, about = _courses(config, evaluation, config.seed)
        bar = tqdm(desc="simulating courses", unit="eval", mininterval=1.0)
        report = evaluation.run(
            progress=bar.update, on_total=lambda n: bar.reset(total=n), courses=courses
        )
        bar.close()
    finally:
        pool.close()
        close_store(store)
    folder = Path(config.evaluation.output_dir).resolve()
    folder.mkdir(parents=True, exist_ok=True)
    plot = folder / "real_terrain.png"
    maps: list[tuple[str, HeightMap]] = [
        (
            f"{c.terrain_class}: {PATCHES[c.index - 1].name}, "
            f"max slope {about[c.terrain_class][c.index - 1]['max_slope_deg']:g} deg",
            c.height_map,
        )
        for c in courses
        if c.terrain_class in reliefs
    ]
    save_patch_plot(maps, plot)
    figures = {
        "checkpoint": selector.source,
        "truth_trials": settings.truth_trials,
        "courses_per_row": len(PATCHES[: config.evaluation.real_patches]),
        "rows": _rows(report),
        "patches": {
            name: [
                {**facts, **_choice(report, name, index)}
                for index, facts in enumerate(about[name], start=1)
            ]
            for name in reliefs
        },
        "plot": str(plot),
        "cost": dataclasses.asdict(report.cost) if report.cost else None,
        "wall_s": round(time.perf_counter() - started, 1),
    }
    write_text_atomically(folder / "real_terrain.json", json.dumps(figures, indent=2) + "\n")
    return figures
