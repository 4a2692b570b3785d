"""``designrl bench <name>``: a benchmark, printed as JSON."""

from __future__ import annotations

import json
from collections.abc import Callable, Sequence
from typing import Any

from designrl.apps.bench.controller import bench_controller
from designrl.apps.bench.curve import bench_curve
from designrl.apps.bench.drift import bench_drift
from designrl.apps.bench.explorer import bench_explore
from designrl.apps.bench.learning import bench_learning
from designrl.apps.bench.pipeline import bench_pipeline
from designrl.apps.bench.real_terrain import bench_real
from designrl.apps.bench.replay import bench_replay
from designrl.apps.bench.search import bench_search
from designrl.apps.bench.selection import bench_select
from designrl.apps.bench.simulator import bench_sim
from designrl.apps.bench.soak import bench_soak
from designrl.apps.bench.surrogate import bench_surrogate
from designrl.apps.bench.truth import bench_truth
from designrl.apps.bench.wheel_leg import bench_wheel_leg
from designrl.apps.commands.json_output import stdout_for_json_only
from designrl.config.loading import load_config
from designrl.config.schema import AppConfig
from designrl.errors import UsageError

BENCHMARKS: dict[str, Callable[[AppConfig], dict[str, Any]]] = {
    "sim": bench_sim,
    "pipeline": bench_pipeline,
    "learning": bench_learning,
    "select": bench_select,
    "soak": bench_soak,
    "explore": bench_explore,
    "replay": bench_replay,
    "truth": bench_truth,
    "real": bench_real,
    "controller": bench_controller,
    "wheel-leg": bench_wheel_leg,
    "drift": bench_drift,
    "search": bench_search,
    "surrogate": bench_surrogate,
}


# Benchmarks that compose configs of their own from the command's overrides.
COMPOSING: dict[str, Callable[[AppConfig, Sequence[str]], dict[str, Any]]] = {
    "curve": bench_curve,
}


def run(argv: Sequence[str]) -> int:
    if not argv or (argv[0] not in BENCHMARKS and argv[0] not in COMPOSING):
        given = argv[0] if argv else "(none)"
        allowed = ", ".join([*BENCHMARKS, *COMPOSING])
        raise UsageError(f"unknown benchmark {given!r} (allowed: {allowed})")
    config = load_config(argv[1:])
    with stdout_for_json_only():
        if argv[0] in COMPOSING:
            figures = COMPOSING[argv[0]](config, argv[1:])
        else:
            figures = BENCHMARKS[argv[0]](config)
    print(json.dumps(figures, indent=2))
    return 0
