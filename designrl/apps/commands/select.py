"""``designrl select``: ranked designs for a terrain from a trained network."""

from __future__ import annotations

import json
from collections.abc import Sequence

import numpy as np

from designrl.apps.output import terrain_summary
from designrl.config.loading import load_config
from designrl.config.schema import Output, SelectMode
from designrl.errors import UsageError
from designrl.select.reference import reference_checkpoint
from designrl.select.sampling import rank_by_estimate, sampling_tree
from designrl.select.selector import check_compatible, load_selector
from designrl.sim.factory import make_design_space
from designrl.sim.terrain import make_height_map, observation_grid

MAX_SAMPLES = 100_000


def run(overrides: Sequence[str]) -> int:
    config = load_config(overrides)
    if not 1 <= config.samples <= MAX_SAMPLES:
        raise UsageError(f"samples={config.samples}: must be between 1 and {MAX_SAMPLES}")
    space = make_design_space(config)
    valid = len(space.valid_designs())
    if not 1 <= config.k <= valid:
        raise UsageError(
            f"k={config.k}: must be between 1 and {valid}, the number of valid designs"
        )
    selector = load_selector(config.checkpoint or str(reference_checkpoint()), config.logger)
    check_compatible(selector, space, config.terrain.observation)
    height_map = make_height_map(config.terrain)
    grid = observation_grid(height_map, config.terrain.observation)
    sampled = config.mode is SelectMode.sample
    if sampled:
        ranked, invalid = sampling_tree(
            selector.network, space, grid, config.samples, rng=np.random.default_rng(config.seed)
        )
    else:
        ranked, invalid = rank_by_estimate(selector.network, space, grid), 0
    shown = ranked[: config.k]
    summary = terrain_summary(config.terrain, height_map)
    if config.output is Output.json:
        print(
            json.dumps(
                {
                    "terrain": summary.to_json(),
                    "mode": str(config.mode),
                    "samples": config.samples if sampled else None,
                    "invalid_samples": invalid,
                    "designs": [
                        {
                            "design": str(r.design),
                            "estimate": round(r.estimate, 4),
                            "count": r.count,
                        }
                        for r in shown
                    ],
                }
            )
        )
        return 0
    print(
        f"designs for {summary.label} (tallest block {summary.max_height_m:.3f} m), "
        f"{config.mode} mode, from {selector.source}"
    )
    print(f"{'rank':>4}  {'design':<8}{'estimate m':>11}  {'sampled':>7}")
    for rank, r in enumerate(shown, start=1):
        count = f"{r.count}/{config.samples}" if sampled else "-"
        print(f"{rank:>4}  {r.design!s:<8}{r.estimate:>11.2f}  {count:>7}")
    if sampled:
        print(f"  {invalid} of {config.samples} samples were invalid designs (not listed)")
    return 0
