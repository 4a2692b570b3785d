"""Human tables and JSON records of simulation results."""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

from designrl.config.schema import TerrainConfig
from designrl.sim.simulator import SimulationResult
from designrl.sim.terrain import HeightMap


def terrain_summary(config: TerrainConfig, height_map: HeightMap) -> dict[str, Any]:
    """What identifies a terrain in output: preset and seed, or file, plus its tallest block."""
    if config.file:
        label = f"file {config.file}"
        preset = None
    else:
        label = f"{config.name} terrain (seed {config.seed})"
        preset = config.name
    return {
        "label": label,
        "preset": preset,
        "seed": None if config.file else config.seed,
        "file": config.file,
        "max_height_m": round(height_map.max_height, 4),
        "size_m": [
            round(height_map.x_range[1] - height_map.x_range[0], 3),
            round(height_map.y_range[1] - height_map.y_range[0], 3),
        ],
    }


def ranking_json(terrain: dict[str, Any], results: Sequence[SimulationResult]) -> dict[str, Any]:
    return {
        "terrain": terrain,
        "designs": [
            {
                "design": r.design,
                "mean": round(r.mean, 4),
                "min": round(r.min, 4),
                "max": round(r.max, 4),
                "failed": r.failed,
            }
            for r in results
        ],
    }


def format_ranking(terrain: dict[str, Any], results: Sequence[SimulationResult]) -> str:
    """A ranking table with a bar per design, best first."""
    best = max((r.mean for r in results), default=0.0)
    lines = [
        f"ranking on {terrain['label']}, tallest block {terrain['max_height_m']:.3f} m",
        f"{'rank':>4}  {'design':<8}{'mean m':>8}  {'min-max m':<13} {'failed':>6}  ",
    ]
    for rank, r in enumerate(results, start=1):
        bar = "#" * max(0, round(20 * r.mean / best)) if best > 0 else ""
        spread = f"{r.min:.2f}-{r.max:.2f}"
        lines.append(
            f"{rank:>4}  {r.design:<8}{r.mean:>8.2f}  {spread:<13} {sum(r.failed):>6}  {bar}"
        )
    return "\n".join(lines)
