"""``designrl bench curve``: selection quality against training episodes, for several
training configurations (``curve.variants``) over several seeds (``curve.seeds``).

Each (variant, seed) run trains to the largest budget of ``curve.episodes`` and snapshots
the network at the others (``train.snapshots``). Every snapshot is then evaluated by
``designrl evaluate`` on the same held-out courses against the same ground truth, so after
the first evaluation every one is answered from the simulation cache. The figure for a
budget is the mean and the spread over seeds of the mean over classes.

A curve is hours of training, so it is built to be stopped and started again: a (variant,
seed) whose run in ``curve.output_dir`` finished with this configuration is evaluated, not
trained again; one that was stopped part-way is resumed from its last checkpoint; a folder
holding a run of another configuration is refused in one line rather than mixed in.
"""

from __future__ import annotations

import dataclasses
import json
import sys
import time
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np

from designrl.apps.evaluation_run import evaluate
from designrl.apps.training_run import train
from designrl.config.loading import load_config
from designrl.config.records import differences, merged_over
from designrl.config.schema import AppConfig, CalibrationFit, LoggerName
from designrl.errors import UsageError
from designrl.evaluate.comparison import NOISE_FLOOR, EvaluationReport
from designrl.evaluate.plots import plot_quality_curves
from designrl.rl.builder import recorded_config
from designrl.rl.checkpoint import load_checkpoint
from designrl.rl.resume_checks import CONTROLLER_IDENTITY, SIMULATION_REVISION_KEY
from designrl.rl.trainer import CHECKPOINT_NAME
from designrl.runtime.files import atomic_write
from designrl.runtime.tracking import MlflowTracker

# Measured per ranker over the held-out courses.
RANKER_MEASURES = ("regret_top1", "overlap_top5")
# Course knowledge: evaluate's, the network's for the selector and the replica's for the
# noise floor (absent where a class has fewer than two held-out courses).
MEASURES = (*RANKER_MEASURES, "course_knowledge")
# The parts of a config that decide what a training run learns (not where it logs or how
# it is evaluated): two runs that agree on these are the same experiment.
TRAINING_SECTIONS = (
    "design_space",
    "robot",
    "terrain",
    "sim",
    "controller",
    "dqn",
    "replay",
    "train",
    "seed",
    "trials",
    # What the record adds to the config (``designrl.rl.builder.recorded_config``): runs
    # under other physics, or on another policy file's distances, are other experiments.
    SIMULATION_REVISION_KEY,
    CONTROLLER_IDENTITY,
)
RUN_RECORD = "curve_run.json"
# Settings added with a default that changes what a run does: a record without one ran as
# the value here (the behaviour before the setting), not as today's default.
BEFORE_THE_SETTING = {
    ("train", "calibration_bands"): [],
    ("train", "calibration_fit"): CalibrationFit.likelihood.value,
}


def training_identity(config: dict[str, Any]) -> dict[str, Any]:
    """``TRAINING_SECTIONS`` of a recorded (JSON) config, without the checkpoint folder, so
    a curve folder that was moved still matches its runs. A setting the record lacks (added
    to the schema after the run) counts at its default, which keeps the old behaviour, or
    where the default does not, at its ``BEFORE_THE_SETTING`` value."""
    config = json.loads(json.dumps(config)) if isinstance(config, dict) else {}
    for (section, key), before in BEFORE_THE_SETTING.items():
        if isinstance(config.get(section), dict) and key not in config[section]:
            config[section][key] = before
    identity = merged_over(_recorded(AppConfig()), config)
    identity = {k: identity.get(k) for k in TRAINING_SECTIONS}
    train = identity["train"]
    if isinstance(train, dict):  # a damaged record's is compared as it is
        identity["train"] = {k: v for k, v in train.items() if k != "checkpoint_dir"}
    return identity


def _recorded(config: AppConfig) -> dict[str, Any]:
    """A config as the trainer records it (``dataclasses.asdict``, through JSON)."""
    return dict(json.loads(json.dumps(dataclasses.asdict(config))))


@dataclasses.dataclass(frozen=True)
class PriorRun:
    """What a (variant, seed) folder already holds: the checkpoint of its run and whether
    that run finished (trained every episode and, if asked for, calibrated)."""

    checkpoint: Path
    finished: bool
    run_id: str | None


def prior_run(folder: Path, run_config: AppConfig) -> PriorRun | None:
    """The most advanced run in ``folder`` (a resumed run goes on in a new subfolder), or
    ``None`` for an empty folder; ``UsageError`` if a run there has another configuration."""
    expected = training_identity(json.loads(json.dumps(recorded_config(run_config))))
    best: tuple[int, PriorRun] | None = None
    for path in sorted(folder.glob(f"*/{CHECKPOINT_NAME}")):
        payload = load_checkpoint(path)
        found = training_identity(json.loads(str(payload.get("config", "{}"))))
        differ = differences(found, expected)
        if differ:
            raise UsageError(
                f"{path}: a run of another configuration (differs in {', '.join(differ[:4])});"
                " remove it or choose another curve.output_dir"
            )
        completed = int(payload["counters"]["completed"])
        finished = completed >= run_config.train.episodes and (
            run_config.train.calibration_terrains == 0 or "uncertainty" in payload
        )
        run = PriorRun(path, finished, payload.get("run_id"))
        if best is None or (finished, completed) > (best[1].finished, best[0]):
            best = (completed, run)
    return None if best is None else best[1]


def snapshot_path(folder: Path, budget: int) -> Path:
    """A snapshot of the run in ``folder`` at ``budget`` episodes: in the subfolder of the
    part of the run (first, or resumed) that passed that budget."""
    found = sorted(folder.glob(f"*/snapshot_{budget:06d}.pt"))
    if not found:
        raise UsageError(f"{folder}: no snapshot at {budget} episodes; train.snapshots lacks it")
    return found[-1]


def _class_means(report: EvaluationReport, ranker: str) -> dict[str, dict[str, float]]:
    means = {
        measure: {
            c: rankers[ranker].measure(measure).mean
            for c, rankers in report.classes.items()
            if ranker in rankers
        }
        for measure in RANKER_MEASURES
    }
    knowledge = {
        c: k.network if ranker == "selector" else k.replica
        for c, k in report.course_knowledge.items()
    }
    means["course_knowledge"] = {c: v for c, v in knowledge.items() if v is not None}
    return means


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
            seed_folder = folder / variant / f"seed{seed}"
            prior = prior_run(seed_folder, run_config)
            if prior is not None and prior.finished:
                checkpoint, record = prior.checkpoint, _read_record(prior.checkpoint)
                print(f"bench curve: {variant} seed {seed}: reusing {checkpoint}", file=sys.stderr)
            else:
                if prior is not None:
                    print(
                        f"bench curve: {variant} seed {seed}: resuming {prior.checkpoint}",
                        file=sys.stderr,
                    )
                    run_config = dataclasses.replace(run_config, resume=str(prior.checkpoint))
                started = time.perf_counter()
                summary = train(run_config)
                checkpoint = summary.checkpoint
                record = {
                    "run_id": summary.run_id,
                    "train_s": round(time.perf_counter() - started, 1),
                    "evals_per_s": round(summary.evals_per_s, 3),
                    "resumed": prior is not None,
                }
                with atomic_write(checkpoint.parent / RUN_RECORD) as temporary:
                    temporary.write_text(json.dumps(record, indent=2) + "\n")
            runs.append({"variant": variant, "seed": seed, **record})
            for budget in budgets:
                # The last budget is the finished run: its checkpoint holds the same network
                # and, once calibrated, the uncertainty model the snapshot was taken before.
                snapshot = (
                    checkpoint if budget == budgets[-1] else snapshot_path(seed_folder, budget)
                )
                # Courses are gridded as the run saw them (a variant may change the grid);
                # the truth does not depend on the grid, so the cache still answers.
                evaluation_config = dataclasses.replace(
                    config,
                    checkpoint=str(snapshot),
                    terrain=dataclasses.replace(
                        config.terrain, observation=run_config.train.terrain.observation
                    ),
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
            _write(
                folder,
                _figures(config, points, floor_by_class, runs, calibrations, complete=False),
            )
    figures = _figures(config, points, floor_by_class, runs, calibrations, complete=True)
    plot = folder / "quality_curves.png"
    plot_quality_curves(figures["curve"], figures["noise_floor"], plot)
    _log(config, figures["curve"], figures["noise_floor"], plot)
    figures["plot"] = str(plot)
    _write(folder, figures)
    return figures


def _figures(
    config: AppConfig,
    points: dict[str, dict[int, list[dict[str, dict[str, float]]]]],
    floor_by_class: dict[str, dict[str, float]] | None,
    runs: list[dict[str, Any]],
    calibrations: dict[str, list[dict[str, Any]]],
    complete: bool,
) -> dict[str, Any]:
    """The curve so far: every variant with at least one evaluated seed."""
    done = {v: by_budget for v, by_budget in points.items() if all(by_budget.values())}
    floor = (
        {m: float(np.mean(list(floor_by_class[m].values()))) for m in MEASURES if floor_by_class[m]}
        if floor_by_class
        else None
    )
    return {
        # False while the bench runs: a stopped curve still shows the seeds it finished.
        "complete": complete,
        "budgets": sorted(set(config.curve.episodes)),
        "seeds": list(config.curve.seeds),
        "variants": {v: list(config.curve.variants[v]) for v in config.curve.run},
        "curve": _table(done),
        "noise_floor": floor,
        "noise_floor_by_class": floor_by_class,
        "runs": runs,
        # Per variant, per seed: the final network's calibration on the held-out courses.
        "calibration": calibrations,
        "plot": None,
    }


def _write(folder: Path, figures: dict[str, Any]) -> None:
    with atomic_write(folder / "curve.json") as temporary:
        temporary.write_text(json.dumps(figures, indent=2) + "\n")


def _read_record(checkpoint: Path) -> dict[str, Any]:
    """The training figures a finished run wrote beside its checkpoint (``None`` where a
    run predates the record)."""
    path = checkpoint.parent / RUN_RECORD
    record: dict[str, Any] = {"run_id": None, "train_s": None, "evals_per_s": None}
    if path.is_file():
        record |= json.loads(path.read_text())
    record["reused"] = True
    return record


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
                    if m in entry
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
                if not all(s[measure] for s in per_seed):
                    continue  # not measured (course knowledge needs two courses per class)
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
