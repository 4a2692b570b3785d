"""``designrl bench select``: selection latency for a new terrain against exhaustive
simulation of the same terrain."""

from __future__ import annotations

import statistics
import time
from typing import Any

import numpy as np
import torch

from designrl.config.schema import AppConfig
from designrl.select.reference import reference_checkpoint
from designrl.select.sampling import sampling_tree
from designrl.select.selector import check_compatible, load_selector
from designrl.sim.factory import make_design_space, make_simulator
from designrl.sim.terrain import make_height_map, observation_grid


def bench_select(config: AppConfig, repeats: int = 200) -> dict[str, Any]:
    """Selection for one new terrain (M samples, one core) against simulating every valid
    design with the configured trials on the same terrain (one core)."""
    torch.set_num_threads(1)
    source = config.checkpoint or str(reference_checkpoint())
    selector = load_selector(source, config.logger)
    space = make_design_space(config)
    check_compatible(selector, space, config.terrain.observation)
    height_map = make_height_map(config.terrain)
    grid = observation_grid(height_map, config.terrain.observation)
    rng = np.random.default_rng(0)
    for _ in range(10):  # warm-up
        sampling_tree(selector.network, space, grid, config.samples, rng=rng)
    times = []
    for _ in range(repeats):
        start = time.perf_counter()
        sampling_tree(selector.network, space, grid, config.samples, rng=rng)
        times.append(time.perf_counter() - start)
    trials = config.trials_per_design()
    with make_simulator(config, space) as simulator:
        start = time.perf_counter()
        for design in space.valid_designs():
            simulator.simulate(design, height_map, trials, config.seed)
        exhaustive_s = time.perf_counter() - start
    select_ms = statistics.median(times) * 1000
    return {
        "checkpoint": selector.source,
        "terrain": f"{config.terrain.name} seed {config.terrain.seed}",
        "samples": config.samples,
        "select_ms_median": round(select_ms, 3),
        "select_ms_p90": round(float(np.percentile(times, 90)) * 1000, 3),
        "exhaustive_sim_s": round(exhaustive_s, 2),
        "designs_simulated": len(space.valid_designs()),
        "trials_per_design": trials,
        "speedup": round(exhaustive_s / (select_ms / 1000)),
        "targets": {"select_ms_median": 10, "speedup": 1000},
    }
