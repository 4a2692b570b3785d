"""``designrl rank``: every valid design simulated on one terrain, ranked by mean distance,
on the rollout actors (every core of this machine, or a cluster's)."""

from __future__ import annotations

import json
from collections.abc import Sequence
from pathlib import Path

from designrl.apps.commands.common import check_writable, checked_trials, load_terrain
from designrl.apps.commands.route import rank_route_by_simulation
from designrl.apps.output import format_ranking, ranking_json, terrain_summary
from designrl.config.loading import load_config
from designrl.config.schema import Output
from designrl.evaluate.plots import save_ranking_plot
from designrl.evaluate.pooled_ranking import rank_on_pool
from designrl.rl.rollouts import make_ranking_pool
from designrl.sim.factory import make_design_space


def run(overrides: Sequence[str]) -> int:
    config = load_config(overrides)
    if config.route:
        return rank_route_by_simulation(config)
    trials = checked_trials(config)
    if config.plot:
        check_writable(config.plot, "plot", ".png")
    space = make_design_space(config)
    height_map = load_terrain(config.terrain)
    designs = [str(d) for d in space.valid_designs()]
    pool = make_ranking_pool(config, len(designs))
    try:
        results = rank_on_pool(
            pool,
            designs,
            config.terrain,
            trials,
            config.seed,
            # A file's map goes to the actors as data; a generated course goes as its seed.
            height_map=height_map if config.terrain.file else None,
            progress=True,
        )
    finally:
        pool.close()
    summary = terrain_summary(config.terrain, height_map)
    if config.plot:
        save_ranking_plot(Path(config.plot), summary.label, height_map, results)
    if config.output is Output.json:
        print(json.dumps(ranking_json(summary, results)))
        return 0
    print(format_ranking(summary, results))
    if config.plot:
        print(f"plot written to {config.plot}")
    return 0
