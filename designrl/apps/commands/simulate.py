"""``designrl simulate``: one design on one terrain, each trial printed."""

from __future__ import annotations

import json
from collections.abc import Sequence
from pathlib import Path

from designrl.apps.commands.common import check_writable, checked_trials, load_terrain
from designrl.apps.output import terrain_summary
from designrl.config.loading import load_config
from designrl.config.schema import Output
from designrl.sim.factory import make_design_space, make_simulator
from designrl.sim.render import record_rollout


def run(overrides: Sequence[str]) -> int:
    config = load_config(overrides)
    trials = checked_trials(config)
    space = make_design_space(config)
    design = space.parse(str(config.design))
    recording: Path | None = None
    if config.render is not None:
        default = f"{design}_{config.terrain.name}_seed{config.terrain.seed}.{config.render}"
        recording = Path(config.render_file or default)
        check_writable(str(recording), "render_file", f".{config.render}")
    height_map = load_terrain(config.terrain)
    with make_simulator(config, space) as simulator:
        if recording is not None:
            record_rollout(simulator, design, height_map, config.seed, recording)
        result = simulator.simulate(design, height_map, trials, config.seed)
    terrain = terrain_summary(config.terrain, height_map)
    if config.output is Output.json:
        print(
            json.dumps(
                {
                    "design": result.design,
                    "terrain": terrain.to_json(),
                    "trials": [round(d, 4) for d in result.distances],
                    "mean": round(result.mean, 4),
                    "min": round(result.min, 4),
                    "max": round(result.max, 4),
                    "failed": result.failed,
                }
            )
        )
        return 0
    print(f"design {result.design} on {terrain.label}")
    for i, trial in enumerate(result.trials):
        note = f"  (failed: {trial.failure})" if trial.failure else ""
        print(f"  trial {i + 1}: {trial.distance:6.2f} m{note}")
    print(f"  mean {result.mean:.2f} m, min {result.min:.2f}, max {result.max:.2f}")
    if recording is not None:
        print(f"  rollout of trial 1 written to {recording}")
    return 0
