"""The evaluation as people and programs read it: markdown, CSV and JSON."""

from __future__ import annotations

import csv
import io
import json
import math
from pathlib import Path
from typing import Any

from designrl.runtime.files import atomic_write

RANKERS = ("selector", "best_on_average", "hand_rule", "random")
MEASURE_NAMES = {
    "overlap_top5": "top-5 overlap",
    "spearman": "Spearman",
    "kendall": "Kendall",
    "regret_top1": "top-1 regret",
    "mae": "MAE (m)",
}


def _cell(stats: dict[str, float], percent: bool = False) -> str:
    if not math.isfinite(stats["mean"]):
        return "-"
    scale = 100.0 if percent else 1.0
    unit = " %" if percent else ""
    return f"{stats['mean'] * scale:.2f} ± {stats['std'] * scale:.2f}{unit}"


def markdown(report: dict[str, Any]) -> str:
    lines = ["### Table 1: estimated vs simulated top 5", ""]
    for row in report["table1"]:
        lines.append(
            f"**{row['class']}** (seed {row['seed']}, tallest block {row['max_height']:.3f} m): "
            f"{row['overlap']}/5 overlap"
        )
        lines.append("")
        lines.append("| # | estimated | P (m) | sampled | simulated | mean (m) | min-max (m) |")
        lines.append("| --- | --- | --- | --- | --- | --- | --- |")
        for i in range(5):
            est = row["estimated"][i] if i < len(row["estimated"]) else None
            sim = row["simulated"][i]
            est_text = (
                f"{est['design']} | {est['estimate']:.1f} | {est['count']}" if est else "- | - | -"
            )
            lines.append(
                f"| {i + 1} | {est_text} | {sim['design']} | {sim['mean']:.1f} | "
                f"{sim['min']:.1f}-{sim['max']:.1f} |"
            )
        lines.append("")
    lines.append("### Held-out courses: mean ± std over courses")
    lines.append("")
    lines.append("| class | ranker | " + " | ".join(MEASURE_NAMES.values()) + " |")
    lines.append("| --- | --- | " + " | ".join("---" for _ in MEASURE_NAMES) + " |")
    for terrain_class, rankers in report["classes"].items():
        for ranker in RANKERS:
            if ranker not in rankers:
                continue
            stats = rankers[ranker]
            cells = [_cell(stats[m], percent=(m == "regret_top1")) for m in MEASURE_NAMES]
            lines.append(f"| {terrain_class} | {ranker} | " + " | ".join(cells) + " |")
    return "\n".join(lines) + "\n"


def csv_text(report: dict[str, Any]) -> str:
    out = io.StringIO()
    writer = csv.writer(out)
    writer.writerow(["class", "ranker", "measure", "mean", "std", "min", "max"])
    for terrain_class, rankers in report["classes"].items():
        for ranker, stats in rankers.items():
            for measure, s in stats.items():
                writer.writerow(
                    [terrain_class, ranker, measure, s["mean"], s["std"], s["min"], s["max"]]
                )
    return out.getvalue()


def json_summary(report: dict[str, Any]) -> dict[str, Any]:
    """Per class: the selector's means and each baseline's, plus Table 1."""
    classes = {}
    for terrain_class, rankers in report["classes"].items():
        entry: dict[str, Any] = {m: rankers["selector"][m]["mean"] for m in MEASURE_NAMES}
        entry["spread"] = {m: rankers["selector"][m]["std"] for m in MEASURE_NAMES}
        entry["baselines"] = {
            name: {m: rankers[name][m]["mean"] for m in MEASURE_NAMES}
            for name in RANKERS[1:]
            if name in rankers
        }
        classes[terrain_class] = entry
    return {"classes": classes, "table1": report["table1"]}


def write_text_atomically(path: Path, text: str) -> None:
    with atomic_write(path) as temporary:
        temporary.write_text(text)


def write_reports(report: dict[str, Any], folder: Path) -> dict[str, Path]:
    folder.mkdir(parents=True, exist_ok=True)
    paths = {
        "markdown": folder / "evaluation.md",
        "csv": folder / "evaluation.csv",
        "json": folder / "evaluation.json",
    }
    write_text_atomically(paths["markdown"], markdown(report))
    write_text_atomically(paths["csv"], csv_text(report))
    write_text_atomically(paths["json"], json.dumps(json_summary(report), indent=2) + "\n")
    return paths
