"""``designrl evaluate``: selector vs exhaustive simulation on the actor pool, written as
markdown, CSV and JSON with plots, and logged to MLflow linked to the training run."""

from __future__ import annotations

import dataclasses
import time
from pathlib import Path
from typing import Any

from tqdm import tqdm

from designrl.config import AppConfig
from designrl.errors import UsageError
from designrl.evaluation import Evaluation
from designrl.evaluation_report import write_reports
from designrl.factory import make_design_space
from designrl.inference import check_compatible, load_selector
from designrl.plots import plot_course, plot_learning_curves
from designrl.reference import reference_checkpoint
from designrl.terrain import generate_height_map
from designrl.tracking import MlflowTracker, NullTracker, Tracker, flatten, git_commit


def _check(config: AppConfig) -> None:
    cfg = config.evaluation
    if cfg.terrains_per_class < 1 or cfg.trials < 1 or cfg.train_terrains < 0:
        raise UsageError(
            "evaluation.terrains_per_class and evaluation.trials must be >= 1 and "
            f"evaluation.train_terrains >= 0 (got {cfg.terrains_per_class}, {cfg.trials}, "
            f"{cfg.train_terrains})"
        )
    if not 1 <= config.samples <= 100_000:
        raise UsageError(f"samples={config.samples}: must be between 1 and 100000")


def _training_history(config: AppConfig, run_id: str) -> dict[str, list[tuple[int, float]]]:
    from mlflow.tracking import MlflowClient

    from designrl.tracking import default_tracking_uri

    client = MlflowClient(tracking_uri=default_tracking_uri(config.logger))
    history = {}
    for key in ("train/episode_reward", "train/td_loss", "train/q_mean", "eval/greedy_distance"):
        try:
            history[key] = [(m.step, m.value) for m in client.get_metric_history(run_id, key)]
        except Exception:  # the training run lives in another store: no curves, say so below
            return {}
    return history


def _record_selected(
    config: AppConfig, space: Any, evaluation: Evaluation, report: dict[str, Any], folder: Path
) -> dict[str, Path]:
    """A GIF of the selected (top estimated) design on each Table 1 course."""
    from designrl.factory import make_evaluator
    from designrl.render import record_rollout

    paths = {}
    with make_evaluator(config, space) as evaluator:
        for row in report["table1"]:
            if not row["estimated"]:
                continue
            design = space.parse(row["estimated"][0]["design"])
            terrain = evaluation.course(row["class"], row["seed"])
            path = folder / f"table1_{row['class']}_{design}.gif"
            record_rollout(evaluator, design, generate_height_map(terrain), config.seed, path)
            paths[f"gif_{row['class']}"] = path
    return paths


def evaluate(config: AppConfig, progress: bool = True) -> tuple[dict[str, Any], Path, str | None]:
    from designrl.distributed import make_pool

    _check(config)
    source = config.checkpoint or str(reference_checkpoint())
    selector = load_selector(source, config.logger)
    space = make_design_space(config)
    check_compatible(selector, space, config.terrain.observation)
    # The selector knows its training run: no second read of a (large) training checkpoint.
    training_run = selector.run_id
    name = f"evaluate__seed{config.seed}__{time.strftime('%Y%m%d-%H%M%S')}"
    folder = Path(config.evaluation.output_dir).resolve() / name
    tracker: Tracker = NullTracker()
    if config.logger.name == "mlflow":
        tags = {"git_commit": git_commit(), "checkpoint": selector.source, "kind": "evaluation"}
        if training_run:
            tags["mlflow.parentRunId"] = training_run
            tags["evaluates_run"] = training_run
        tracker = MlflowTracker.start(
            config.logger,
            name,
            params={
                **flatten({"evaluation": dataclasses.asdict(config.evaluation)}),
                "checkpoint": selector.source,
                "samples": str(config.samples),
            },
            tags=tags,
        )
    pool, _ = make_pool(config)
    try:
        bar = tqdm(
            desc="simulating test courses", unit="eval", disable=not progress, mininterval=1.0
        )
        evaluation = Evaluation(config, selector, space, pool)
        report = evaluation.run(progress=bar.update, on_total=lambda n: bar.reset(total=n))
        bar.close()
        paths = write_reports(report, folder)
        for row in report["table1"]:
            terrain = evaluation.course(row["class"], row["seed"])
            plot_path = folder / f"table1_{row['class']}.png"
            plot_course(row, generate_height_map(terrain), plot_path)
            paths[f"plot_{row['class']}"] = plot_path
        if config.evaluation.gifs:
            paths.update(_record_selected(config, space, evaluation, report, folder))
        if training_run and config.logger.name == "mlflow":
            history = _training_history(config, training_run)
            if history:
                curves = folder / "learning_curves.png"
                plot_learning_curves(history, curves)
                paths["learning_curves"] = curves
        for path in paths.values():
            tracker.log_artifact(path, "evaluation")
        metrics = {}
        for terrain_class, rankers in report["classes"].items():
            for ranker, stats in rankers.items():
                for measure, s in stats.items():
                    if s["mean"] == s["mean"]:
                        metrics[f"evaluate/{terrain_class}/{ranker}/{measure}"] = s["mean"]
        for row in report["table1"]:
            metrics[f"evaluate/table1/{row['class']}/overlap_top5"] = float(row["overlap"])
        tracker.log_metrics(metrics, step=selector.episodes)
    except BaseException:
        tracker.finish("FAILED")
        raise
    finally:
        pool.close()
    tracker.finish("FINISHED")
    return report, folder, tracker.run_id
