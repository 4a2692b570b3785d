"""``designrl rank``: every valid design simulated on one terrain, ranked by mean distance."""

from __future__ import annotations

import json
from collections.abc import Sequence
from pathlib import Path

from designrl.apps.commands.common import check_writable, checked_trials
from designrl.apps.output import format_ranking, ranking_json, terrain_summary
from designrl.config.loading import load_config
from designrl.config.schema import Output
from designrl.evaluate.plots import save_ranking_plot
from designrl.sim.exhaustive import rank_by_simulation
from designrl.sim.factory import make_design_space, make_simulator
from designrl.sim.terrain import make_height_map


def run(overrides: Sequence[str]) -> int:
    config = load_config(overrides)
    trials = checked_trials(config)
    if config.plot:
        check_writable(config.plot, "plot", ".png")
    space = make_design_space(config)
    height_map = make_height_map(config.terrain)
    with make_simulator(config, space) as simulator:
        results = rank_by_simulation(
            simulator, space.valid_designs(), height_map, trials, config.seed, progress=True
        )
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
