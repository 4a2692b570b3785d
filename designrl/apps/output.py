"""Human tables and JSON records of simulation results."""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

from designrl.config.schema import TerrainConfig
from designrl.sim.simulator import SimulationResult
from designrl.sim.terrain import HeightMap


@dataclass(frozen=True)
class TerrainSummary:
    """What identifies a terrain in a command's output.

    Attributes:
        label: how tables name it: ``"mid terrain (seed 0)"`` or ``"file course.npy"``.
        preset: the preset's name, or None for a height-map file.
        seed: the course seed, or None for a height-map file.
        file: the height-map file, or None for a preset.
        max_height_m: the tallest block (m), rounded to 0.1 mm.
        size_m: the course's extent along x and y (m), rounded to 1 mm.
    """

    label: str
    preset: str | None
    seed: int | None
    file: str | None
    max_height_m: float
    size_m: tuple[float, float]

    def to_json(self) -> dict[str, Any]:
        """The JSON record of ``output=json`` (keys in this order)."""
        return {
            "label": self.label,
            "preset": self.preset,
            "seed": self.seed,
            "file": self.file,
            "max_height_m": self.max_height_m,
            "size_m": list(self.size_m),
        }


def terrain_summary(config: TerrainConfig, height_map: HeightMap) -> TerrainSummary:
    """What identifies a terrain in output: preset and seed, or file, plus its tallest block."""
    from_file = bool(config.file)
    return TerrainSummary(
        label=f"file {config.file}" if from_file else f"{config.name} terrain (seed {config.seed})",
        preset=None if from_file else config.name,
        seed=None if from_file else config.seed,
        file=config.file,
        max_height_m=round(height_map.max_height, 4),
        size_m=(
            round(height_map.x_range[1] - height_map.x_range[0], 3),
            round(height_map.y_range[1] - height_map.y_range[0], 3),
        ),
    )


def ranking_json(terrain: TerrainSummary, results: Sequence[SimulationResult]) -> dict[str, Any]:
    """``designrl rank output=json``: the terrain, then every design best first."""
    return {
        "terrain": terrain.to_json(),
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


def format_ranking(terrain: TerrainSummary, results: Sequence[SimulationResult]) -> str:
    """A ranking table with a bar per design, best first."""
    best = max((r.mean for r in results), default=0.0)
    lines = [
        f"ranking on {terrain.label}, tallest block {terrain.max_height_m:.3f} m",
        f"{'rank':>4}  {'design':<8}{'mean m':>8}  {'min-max m':<13} {'failed':>6}  ",
    ]
    for rank, r in enumerate(results, start=1):
        bar = "#" * max(0, round(20 * r.mean / best)) if best > 0 else ""
        spread = f"{r.min:.2f}-{r.max:.2f}"
        lines.append(
            f"{rank:>4}  {r.design:<8}{r.mean:>8.2f}  {spread:<13} {sum(r.failed):>6}  {bar}"
        )
    return "\n".join(lines)
