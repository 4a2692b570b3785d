"""``designrl bench curve``: selection quality against training episodes, for several
training configurations (``curve.variants``) over several seeds (``curve.seeds``).

Each (variant, seed) run trains to the largest budget of ``curve.episodes`` and snapshots
the network at the others (``train.snapshots``). Every snapshot is then evaluated by
``designrl evaluate`` on the same held-out courses against the same ground truth, so after
the first evaluation every one is answered from the simulation cache. The figure for a
budget is the mean and the spread over seeds of the mean over classes.
"""

from __future__ import annotations

import dataclasses
import json
import time
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np

from designrl.apps.evaluation_run import evaluate
from designrl.apps.training_run import train
from designrl.config.loading import load_config
from designrl.config.schema import AppConfig, LoggerName
from designrl.evaluate.comparison import NOISE_FLOOR, EvaluationReport
from designrl.evaluate.plots import plot_quality_curves
from designrl.runtime.files import atomic_write
from designrl.runtime.tracking import MlflowTracker

MEASURES = ("regret_top1", "overlap_top5")


def _class_means(report: EvaluationReport, ranker: str) -> dict[str, dict[str, float]]:
    return {
        measure: {
            c: rankers[ranker].measure(measure).mean
            for c, rankers in report.classes.items()
            if ranker in rankers
        }
        for measure in MEASURES
    }


def bench_curve(config: AppConfig, overrides: Sequence[str]) -> dict[str, Any]:
    """Train every variant with every seed, evaluate every snapshot; the table and a plot."""
    curve = config.curve
    budgets = sorted(set(curve.episodes))
    folder = Path(curve.output_dir).resolve()
    # Every evaluation shares one store: the first simulates, the rest read.
    cache = str(config.evaluation.store_path().resolve())
    points: dict[str, dict[int, list[dict[str, dict[str, float]]]]] = {}
    # The truth is the same for every evaluation, so is its floor: taken from the first.
    floor_by_class: dict[str, dict[str, float]] | None = None
    runs: list[dict[str, Any]] = []
    calibrations: dict[str, list[dict[str, Any]]] = {}
    for variant in curve.run:
        variant_overrides = curve.variants[variant]
        points[variant] = {b: [] for b in budgets}
        calibrations[variant] = []
        for seed in curve.seeds:
            run_config = load_config(
                [
                    *overrides,
                    *variant_overrides,
                    f"seed={seed}",
                    f"train.episodes={budgets[-1]}",
                    f"train.snapshots=[{','.join(str(b) for b in budgets)}]",
                    f"train.checkpoint_dir={folder / variant / f'seed{seed}'}",
                ]
            )
            started = time.perf_counter()
            summary = train(run_config)
            train_s = time.perf_counter() - started
            runs.append(
                {
                    "variant": variant,
                    "seed": seed,
                    "run_id": summary.run_id,
                    "train_s": round(train_s, 1),
                    "evals_per_s": round(summary.evals_per_s, 3),
                }
            )
            for budget in budgets:
                # The last budget is the finished run: its checkpoint holds the same network
                # and, once calibrated, the uncertainty model the snapshot was taken before.
                snapshot = (
                    summary.checkpoint
                    if budget == budgets[-1]
                    else summary.checkpoint.parent / f"snapshot_{budget:06d}.pt"
                )
                evaluation_config = dataclasses.replace(
                    config,
                    checkpoint=str(snapshot),
                    evaluation=dataclasses.replace(config.evaluation, cache_path=cache, gifs=False),
                )
                report, _, _ = evaluate(evaluation_config, progress=True)
                points[variant][budget].append(_class_means(report, "selector"))
                if budget == budgets[-1]:
                    calibrations[variant].append(
                        {c: dataclasses.asdict(k) for c, k in report.calibration.items()}
                    )
                if floor_by_class is None and NOISE_FLOOR in next(iter(report.classes.values())):
                    floor_by_class = _class_means(report, NOISE_FLOOR)
    table = _table(points)
    floor = (
        {m: float(np.mean(list(floor_by_class[m].values()))) for m in MEASURES}
        if floor_by_class
        else None
    )
    plot = folder / "quality_curves.png"
    plot_quality_curves(table, floor, plot)
    _log(config, table, floor, plot)
    figures = {
        "budgets": budgets,
        "seeds": list(curve.seeds),
        "variants": {v: list(curve.variants[v]) for v in curve.run},
        "curve": table,
        "noise_floor": floor,
        "noise_floor_by_class": floor_by_class,
        "runs": runs,
        # Per variant, per seed: the final network's calibration on the held-out courses.
        "calibration": calibrations,
        "plot": str(plot),
    }
    with atomic_write(folder / "curve.json") as temporary:
        temporary.write_text(json.dumps(figures, indent=2) + "\n")
    return figures


def _log(
    config: AppConfig,
    table: dict[str, dict[str, dict[str, Any]]],
    floor: dict[str, float] | None,
    plot: Path,
) -> None:
    """The curve as an MLflow run of its own: ``curve/<variant>/<measure>`` at the step of
    its budget (mean over seeds; ``_std`` the spread), the floor, and the plot."""
    if config.logger.name is not LoggerName.mlflow:
        return
    name = f"curve__{time.strftime('%Y%m%d-%H%M%S')}"
    params = {"seeds": str(config.curve.seeds), "episodes": str(config.curve.episodes)}
    params |= {
        f"variant.{v}": " ".join(o) or "(defaults)" for v, o in config.curve.variants.items()
    }
    tracker = MlflowTracker.start(config.logger, name, params=params, tags={"kind": "curve"})
    for variant, by_budget in table.items():
        for budget, entry in by_budget.items():
            tracker.log_metrics(
                {
                    f"curve/{variant}/{m}{suffix}": entry[m][key]
                    for m in MEASURES
                    for suffix, key in (("", "mean"), ("_std", "std"))
                },
                step=int(budget),
            )
    if floor is not None:
        tracker.log_metrics({f"curve/noise_floor/{m}": v for m, v in floor.items()}, step=0)
    tracker.log_artifact(plot, "curve")
    tracker.finish("FINISHED")


def _table(
    points: dict[str, dict[int, list[dict[str, dict[str, float]]]]],
) -> dict[str, dict[str, dict[str, Any]]]:
    """Per variant and budget: each measure's mean over classes, as mean and spread (std)
    over seeds, and the per-class means over seeds."""
    table: dict[str, dict[str, dict[str, Any]]] = {}
    for variant, by_budget in points.items():
        table[variant] = {}
        for budget, per_seed in by_budget.items():
            entry: dict[str, Any] = {}
            for measure in MEASURES:
                over_classes = [float(np.mean(list(s[measure].values()))) for s in per_seed]
                entry[measure] = {
                    "mean": float(np.mean(over_classes)),
                    "std": float(np.std(over_classes)),
                    "seeds": over_classes,
                    "by_class": {
                        c: float(np.mean([s[measure][c] for s in per_seed]))
                        for c in per_seed[0][measure]
                    },
                }
            table[variant][str(budget)] = entry
    return table
