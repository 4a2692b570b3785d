"""The evaluation as people and programs read it: markdown, CSV and JSON.

The report is typed (``designrl.evaluate.comparison.EvaluationReport``); the JSON-ready
dicts are built here, at the output edge, and nowhere else.
"""

from __future__ import annotations

import csv
import dataclasses
import io
import json
import math
from pathlib import Path
from typing import Any

from designrl.evaluate.comparison import (
    BASELINES,
    CLASS_CONSTANT,
    NOISE_FLOOR,
    DesignRow,
    EvaluationReport,
    MeasureStats,
    PairedComparison,
    RankerMeasures,
    Table1Row,
)
from designrl.runtime.files import atomic_write
from designrl.sim.speed import SPEED_DESIGN

RANKERS = ("selector", NOISE_FLOOR, CLASS_CONSTANT, *BASELINES)
MEASURE_NAMES = {
    "overlap_top5": "top-5 overlap",
    "spearman": "Spearman",
    "kendall": "Kendall",
    "regret_top1": "top-1 regret",
    "mae": "MAE (m)",
}


def _cell(stats: MeasureStats, percent: bool = False) -> str:
    if not math.isfinite(stats.mean):
        return "-"
    scale = 100.0 if percent else 1.0
    unit = " %" if percent else ""
    return f"{stats.mean * scale:.2f} ± {stats.std * scale:.2f}{unit}"


def markdown(report: EvaluationReport) -> str:
    """Table 1 per class, then every ranker's measures per class, as markdown tables."""
    lines = ["### Table 1: estimated vs simulated top 5", ""]
    for row in report.table1:
        lines.append(
            f"**{row.terrain_class}** (seed {row.seed}, tallest block {row.max_height:.3f} m): "
            f"{row.overlap}/5 overlap"
        )
        lines.append("")
        lines.append("| # | estimated | P (m) | sampled | simulated | mean (m) | min-max (m) |")
        lines.append("| --- | --- | --- | --- | --- | --- | --- |")
        for i in range(5):
            est = row.estimated[i] if i < len(row.estimated) else None
            sim = row.simulated[i]
            est_text = f"{est.design} | {est.estimate:.1f} | {est.count}" if est else "- | - | -"
            lines.append(
                f"| {i + 1} | {est_text} | {sim.design} | {sim.mean:.1f} | "
                f"{sim.min:.1f}-{sim.max:.1f} |"
            )
        lines.append("")
    lines.append("### Held-out courses: mean ± std over courses")
    lines.append("")
    lines.append("| class | ranker | " + " | ".join(MEASURE_NAMES.values()) + " |")
    lines.append("| --- | --- | " + " | ".join("---" for _ in MEASURE_NAMES) + " |")
    for terrain_class, rankers in report.classes.items():
        for ranker in RANKERS:
            if ranker not in rankers:
                continue
            stats = rankers[ranker]
            cells = [_cell(stats.measure(m), percent=(m == "regret_top1")) for m in MEASURE_NAMES]
            lines.append(f"| {terrain_class} | {ranker} | " + " | ".join(cells) + " |")
    lines.append("")
    lines.append(
        f"Ground truth: {report.truth_trials} trials per design per course. `{NOISE_FLOOR}` is "
        "the simulator ranking with an independent seed set of as many trials, measured "
        "against the truth: what a perfect ranker can be measured to reach. "
        f"`{CLASS_CONSTANT}` ranks each course by the designs' means over the class's other "
        "held-out courses (that seed set): it knows the class and nothing else of the course."
    )
    if report.comparisons:
        lines.extend(["", "### Selector minus each ranker, top-1 regret, paired by course", ""])
        lines.append("| class | against | mean (points) | 95 % bootstrap interval | verdict |")
        lines.append("| --- | --- | --- | --- | --- |")
        for terrain_class, comparisons in report.comparisons.items():
            for c in comparisons:
                lines.append(
                    f"| {terrain_class} | {c.other} | {c.mean * 100:+.2f} | "
                    f"[{c.low * 100:+.2f}, {c.high * 100:+.2f}] | {c.verdict} |"
                )
        lines.append("")
        lines.append(
            "Negative: the selector regrets less. `better`/`worse` only where the interval "
            "excludes 0; otherwise `tie`."
        )
    if report.calibration:
        lines.extend(["", "### Calibration of the estimates' standard deviations", ""])
        lines.append("| class | within 1 std | within 2 std | (course, design) pairs |")
        lines.append("| --- | --- | --- | --- |")
        for terrain_class, cal in report.calibration.items():
            lines.append(
                f"| {terrain_class} | {cal.within_1std * 100:.1f} % | "
                f"{cal.within_2std * 100:.1f} % | {cal.pairs} |"
            )
        lines.append("")
        lines.append("A Gaussian error would put 68.3 % within 1 std and 95.4 % within 2.")
    else:
        lines.extend(["", "This checkpoint has no calibrated uncertainty: no calibration."])
    if report.course_knowledge:
        lines.extend(["", "### What the estimates know of each course beyond its class", ""])
        lines.append("| class | network | noise floor's replica | courses x designs |")
        lines.append("| --- | --- | --- | --- |")
        for terrain_class, k in report.course_knowledge.items():
            replica = f"{k.replica:.3f}" if k.replica is not None else "-"
            lines.append(
                f"| {terrain_class} | {k.network:.3f} | {replica} | {k.courses} x {k.designs} |"
            )
        lines.append("")
        lines.append(
            "The correlation of the estimates' course x design interaction (each value less "
            "its design's class mean and its course's mean) with the truth's: 0 for a "
            "ranking that knows only the class, 1 for one that knows how each course "
            "reorders the designs. The replica's is the most that trial noise lets show."
        )
    if report.cost is not None:
        cost = report.cost
        lines.append("")
        lines.append(
            f"Simulations: {cost.simulated} run ({cost.trials_simulated} trials, "
            f"{cost.sim_seconds:.0f} actor-seconds), {cost.cached} from the cache; "
            f"{cost.wall_seconds:.0f} s of wall time."
        )
    if report.machine_speed is not None:
        speed = report.machine_speed
        lines.append("")
        lines.append(
            f"Machine speed at the start: a trial of {SPEED_DESIGN} on the default course took "
            f"{speed.trial_s:.3f} s, {speed.bare_pybullet_s:.3f} s in bare PyBullet (median of "
            f"{speed.repeats}); compare wall times only beside these."
        )
    return "\n".join(lines) + "\n"


def csv_text(report: EvaluationReport) -> str:
    """One CSV row per (class, ranker, measure): mean, std, min and max over courses."""
    out = io.StringIO()
    writer = csv.writer(out)
    writer.writerow(["class", "ranker", "measure", "mean", "std", "min", "max"])
    for terrain_class, rankers in report.classes.items():
        for ranker, stats in rankers.items():
            for measure, s in stats.items():
                writer.writerow([terrain_class, ranker, measure, s.mean, s.std, s.min, s.max])
    return out.getvalue()


DESIGN_COLUMNS = [f.name for f in dataclasses.fields(DesignRow)]


def designs_csv(report: EvaluationReport) -> str:
    """One CSV row per (held-out course, design): the estimate beside the truth (empty cells
    where a report has no standard deviation or no replica)."""
    out = io.StringIO()
    writer = csv.writer(out)
    writer.writerow(DESIGN_COLUMNS)
    for row in report.designs:
        writer.writerow(["" if v is None else v for v in dataclasses.astuple(row)])
    return out.getvalue()


def _means(stats: RankerMeasures) -> dict[str, float]:
    return {m: stats.measure(m).mean for m in MEASURE_NAMES}


def table1_json(row: Table1Row) -> dict[str, Any]:
    """One Table 1 row as ``evaluation.json`` holds it (its ``class`` is the terrain class)."""
    return {
        "class": row.terrain_class,
        "seed": row.seed,
        "max_height": row.max_height,
        "estimated": [
            {"design": e.design, "estimate": e.estimate, "count": e.count} for e in row.estimated
        ],
        "simulated": [
            {"design": s.design, "mean": s.mean, "min": s.min, "max": s.max} for s in row.simulated
        ],
        "overlap": row.overlap,
        "all": {
            d: {"estimate": o.estimate, "std": o.std, "mean": o.mean, "min": o.min, "max": o.max}
            for d, o in row.designs.items()
        },
        "invalid_samples": row.invalid_samples,
    }


def comparison_json(c: PairedComparison) -> dict[str, Any]:
    return {
        "mean": c.mean,
        "low": c.low,
        "high": c.high,
        "courses": c.courses,
        "verdict": c.verdict,
    }


def json_summary(report: EvaluationReport) -> dict[str, Any]:
    """Per class: the selector's means, the noise floor's and the class constant's, each
    baseline's, the paired comparisons, the calibration, the course knowledge and the
    per-course measures; plus Table 1 and the simulation cost."""
    classes = {}
    for terrain_class, rankers in report.classes.items():
        selector = rankers["selector"]
        entry: dict[str, Any] = _means(selector)
        entry["spread"] = {m: selector.measure(m).std for m in MEASURE_NAMES}
        entry["baselines"] = {name: _means(rankers[name]) for name in BASELINES if name in rankers}
        for reference in (NOISE_FLOOR, CLASS_CONSTANT):
            if reference in rankers:
                entry[reference] = _means(rankers[reference])
        entry["selector_minus"] = {
            c.other: comparison_json(c) for c in report.comparisons.get(terrain_class, ())
        }
        calibration = report.calibration.get(terrain_class)
        entry["calibration"] = dataclasses.asdict(calibration) if calibration else None
        knowledge = report.course_knowledge.get(terrain_class)
        entry["course_knowledge"] = dataclasses.asdict(knowledge) if knowledge else None
        entry["per_course"] = {
            name: [dataclasses.asdict(m) for m in values]
            for name, values in report.per_course.get(terrain_class, {}).items()
        }
        classes[terrain_class] = entry
    return {
        "truth_trials": report.truth_trials,
        "classes": classes,
        "table1": [table1_json(row) for row in report.table1],
        "simulation": dataclasses.asdict(report.cost) if report.cost else None,
        "machine_speed": (
            dataclasses.asdict(report.machine_speed) if report.machine_speed else None
        ),
    }


def write_text_atomically(path: Path, text: str) -> None:
    with atomic_write(path) as temporary:
        temporary.write_text(text)


def write_reports(report: EvaluationReport, folder: Path) -> dict[str, Path]:
    """``evaluation.md``, ``evaluation.csv``, ``evaluation.json`` and ``designs.csv`` in
    ``folder``; their paths by kind (``markdown``, ``csv``, ``json``, ``designs``)."""
    folder.mkdir(parents=True, exist_ok=True)
    paths = {
        "markdown": folder / "evaluation.md",
        "csv": folder / "evaluation.csv",
        "json": folder / "evaluation.json",
        "designs": folder / "designs.csv",
    }
    write_text_atomically(paths["markdown"], markdown(report))
    write_text_atomically(paths["csv"], csv_text(report))
    write_text_atomically(paths["json"], json.dumps(json_summary(report), indent=2) + "\n")
    write_text_atomically(paths["designs"], designs_csv(report))
    return paths
