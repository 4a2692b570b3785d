"""``designrl evaluate``: selector vs exhaustive simulation on the actor pool, written as
markdown, CSV and JSON with plots, and logged to MLflow linked to the training run."""

from __future__ import annotations

import dataclasses
import math
import time
from collections.abc import Sequence
from pathlib import Path

from tqdm import tqdm

from designrl.config.loading import load_config
from designrl.config.schema import AppConfig, EvaluationConfig, LoggerName, TerrainConfig
from designrl.evaluate.comparison import Evaluation, EvaluationReport, test_seed
from designrl.evaluate.plots import plot_course, plot_learning_curves
from designrl.evaluate.report import write_reports
from designrl.rl.episodes import EpisodePool
from designrl.rl.rollouts import PoolOnDemand, make_rollout_pool
from designrl.runtime.tracking import (
    MlflowTracker,
    NullTracker,
    Tracker,
    flatten,
    git_commit,
    training_history,
)
from designrl.select.reference import checkpoint_or_reference
from designrl.select.selector import TrainedSelector, check_compatible, load_selector
from designrl.sim.cache import ResultStore, close_store, open_store, simulator_key
from designrl.sim.controllers import controller_identity
from designrl.sim.design import DesignSpace
from designrl.sim.factory import make_design_space, make_simulator
from designrl.sim.render import record_rollout
from designrl.sim.speed import measure_machine_speed
from designrl.sim.terrain import generate_height_map

HISTORY_KEYS = ("train/episode_reward", "train/td_loss", "train/q_mean", "eval/greedy_distance")


def class_presets(
    config: AppConfig, classes: Sequence[str] | None = None
) -> dict[str, TerrainConfig]:
    """Each evaluation class's terrain preset (or each of ``classes``), as
    ``terrain=<class>`` composes it, on the configured observation grid."""
    names = config.evaluation.classes if classes is None else classes
    return {
        name: dataclasses.replace(
            load_config([f"terrain={name}"]).terrain, observation=config.terrain.observation
        )
        for name in names
    }


def held_out_courses(
    config: AppConfig, count: int, first: int = 1, classes: Sequence[str] | None = None
) -> list[tuple[str, TerrainConfig]]:
    """``evaluate``'s held-out courses ``first`` .. ``first + count - 1`` of every class
    (``evaluation.classes``, or ``classes``), as (class, terrain), class by class."""
    names = list(config.evaluation.classes if classes is None else classes)
    presets = class_presets(config, names)
    return [
        (name, dataclasses.replace(presets[name], seed=test_seed(config.seed, name, index)))
        for name in names
        for index in range(first, first + count)
    ]


def _record_selected(
    config: AppConfig,
    space: DesignSpace,
    evaluation: Evaluation,
    report: EvaluationReport,
    folder: Path,
) -> dict[str, Path]:
    """A GIF of the selected (top estimated) design on each Table 1 course."""
    paths = {}
    with make_simulator(config, space) as simulator:
        for row in report.table1:
            if not row.estimated:
                continue
            design = space.parse(row.estimated[0].design)
            terrain = evaluation.course(row.terrain_class, row.seed)
            path = folder / f"table1_{row.terrain_class}_{design}.gif"
            record_rollout(simulator, design, generate_height_map(terrain), config.seed, path)
            paths[f"gif_{row.terrain_class}"] = path
    return paths


def report_metrics(report: EvaluationReport) -> dict[str, float]:
    """The report as MLflow metrics: ``evaluate/<class>/<ranker>/<measure>`` (the mean over
    held-out courses, left out when NaN), ``evaluate/table1/<class>/overlap_top5``, the
    paired regret differences ``evaluate/<class>/selector_minus_<ranker>/regret_top1_mean``
    (``_low``, ``_high``: the bootstrap interval), the calibration, the course knowledge
    (``evaluate/<class>/course_knowledge/{network,replica}``) and how the simulations were
    answered."""
    metrics = {}
    for terrain_class, rankers in report.classes.items():
        for ranker, stats in rankers.items():
            for measure, s in stats.items():
                if not math.isnan(s.mean):
                    metrics[f"evaluate/{terrain_class}/{ranker}/{measure}"] = s.mean
    for row in report.table1:
        metrics[f"evaluate/table1/{row.terrain_class}/overlap_top5"] = float(row.overlap)
    for terrain_class, comparisons in report.comparisons.items():
        for c in comparisons:
            at = f"evaluate/{terrain_class}/selector_minus_{c.other}/regret_top1"
            metrics[f"{at}_mean"] = c.mean
            metrics[f"{at}_low"] = c.low
            metrics[f"{at}_high"] = c.high
    for terrain_class, cal in report.calibration.items():
        metrics[f"evaluate/{terrain_class}/calibration/within_1std"] = cal.within_1std
        metrics[f"evaluate/{terrain_class}/calibration/within_2std"] = cal.within_2std
    for terrain_class, k in report.course_knowledge.items():
        metrics[f"evaluate/{terrain_class}/course_knowledge/network"] = k.network
        if k.replica is not None:
            metrics[f"evaluate/{terrain_class}/course_knowledge/replica"] = k.replica
    if report.cost is not None:
        metrics["evaluate/simulation/cached"] = float(report.cost.cached)
        metrics["evaluate/simulation/simulated"] = float(report.cost.simulated)
        metrics["evaluate/simulation/wall_seconds"] = report.cost.wall_seconds
    if report.machine_speed is not None:
        metrics["evaluate/machine/trial_s"] = report.machine_speed.trial_s
        metrics["evaluate/machine/bare_pybullet_s"] = report.machine_speed.bare_pybullet_s
    return metrics


def make_evaluation(
    config: AppConfig,
    settings: EvaluationConfig,
    presets: dict[str, TerrainConfig],
    selector: TrainedSelector,
    pool: EpisodePool,
    store: ResultStore,
) -> Evaluation:
    """An ``Evaluation`` of ``selector`` under ``settings`` with the rest from ``config``:
    its training terrain, design space, seed, samples and simulator key."""
    return Evaluation(
        settings,
        presets,
        config.train.terrain,
        selector,
        make_design_space(config),
        pool,
        seed=config.seed,
        samples=config.samples,
        simulator_key=simulator_key(config),
        store=store,
    )


def evaluate(config: AppConfig, progress: bool = True) -> tuple[EvaluationReport, Path, str | None]:
    """Evaluate the configured checkpoint (the reference network without one): the report,
    the folder it was written to, and the MLflow run id (None with ``logger=none``)."""
    source = checkpoint_or_reference(config)
    selector = load_selector(source, config.logger)
    space = make_design_space(config)
    check_compatible(selector, space, config.terrain.observation, config.controller)
    presets = class_presets(config)
    # The selector knows its training run: no second read of a (large) training checkpoint.
    training_run = selector.run_id
    # Opened first: a path that cannot hold the cache is refused before anything is written.
    store = open_store(
        config.evaluation.cache, config.evaluation.store_path().resolve(), "evaluation.cache_path"
    )
    name = f"evaluate__seed{config.seed}__{time.strftime('%Y%m%d-%H%M%S')}"
    folder = Path(config.evaluation.output_dir).resolve() / name
    tracker: Tracker = NullTracker()
    if config.logger.name is LoggerName.mlflow:
        tags = {"git_commit": git_commit(), "checkpoint": selector.source, "kind": "evaluation"}
        if training_run:
            tags["mlflow.parentRunId"] = training_run
            tags["evaluates_run"] = training_run
        tracker = MlflowTracker.start(
            config.logger,
            name,
            params={
                **flatten({"evaluation": dataclasses.asdict(config.evaluation)}),
                # Which controller's distances the truth is: runs on two controllers compare.
                **flatten({"controller": controller_identity(config.controller)}),
                "simulator_key": simulator_key(config),
                "checkpoint": selector.source,
                "samples": str(config.samples),
            },
            tags=tags,
        )
    # Before any actor starts: how fast this machine runs physics, beside the wall time.
    speed = measure_machine_speed(config)
    # Started only if the cache lacks a result.
    pool = PoolOnDemand(lambda: make_rollout_pool(config)[0])
    try:
        bar = tqdm(
            desc="simulating test courses", unit="eval", disable=not progress, mininterval=1.0
        )
        evaluation = make_evaluation(config, config.evaluation, presets, selector, pool, store)
        report = evaluation.run(progress=bar.update, on_total=lambda n: bar.reset(total=n))
        report = dataclasses.replace(report, machine_speed=speed)
        bar.close()
        paths = write_reports(report, folder)
        for row in report.table1:
            terrain = evaluation.course(row.terrain_class, row.seed)
            plot_path = folder / f"table1_{row.terrain_class}.png"
            plot_course(row, generate_height_map(terrain), plot_path)
            paths[f"plot_{row.terrain_class}"] = plot_path
        if config.evaluation.gifs:
            paths.update(_record_selected(config, space, evaluation, report, folder))
        if training_run and config.logger.name is LoggerName.mlflow:
            history = training_history(config.logger, training_run, HISTORY_KEYS)
            # A run id from another store (the reference network's) has no history here.
            if any(history.values()):
                curves = folder / "learning_curves.png"
                plot_learning_curves(history, curves)
                paths["learning_curves"] = curves
        for path in paths.values():
            tracker.log_artifact(path, "evaluation")
        tracker.log_metrics(report_metrics(report), step=selector.episodes)
    except BaseException:
        tracker.finish("FAILED")
        raise
    finally:
        pool.close()
        close_store(store)
    tracker.finish("FINISHED")
    return report, folder, tracker.run_id
