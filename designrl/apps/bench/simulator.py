"""``designrl bench sim``: seconds per trial and the simulator's cost over bare PyBullet."""

from __future__ import annotations

import copy
import dataclasses
import statistics
import time
from typing import Any

import numpy as np
from scipy import stats

from designrl.config.schema import AppConfig, Collision
from designrl.sim.factory import make_design_space, make_simulator
from designrl.sim.simulator import Simulator
from designrl.sim.speed import CommandRecorder, timed_trials
from designrl.sim.terrain import HeightMap, height_map_to_boxes, make_height_map

SIM_DESIGNS = ("lll", "lwl", "wll", "www", "wnw", "lnw")
# Collision-box merge tolerances (m) a dense map is timed and compared at; 0 is exact.
DENSE_TOLERANCES = (0.0, 0.0025, 0.005, 0.01)
DENSE_TARGET_VS_GENERATED = 1.3


def _edge_error(simulator: Simulator, height_map: HeightMap) -> float:
    """Largest gap (m) between the collision surface and the height map at cell centres next
    to a height change: where boxes and a heightfield differ."""
    heights = height_map.heights
    edges = np.zeros_like(heights, dtype=bool)
    edges[1:, :] |= heights[1:, :] != heights[:-1, :]
    edges[:-1, :] |= heights[1:, :] != heights[:-1, :]
    ii, jj = np.nonzero(edges)
    if ii.size == 0:
        return 0.0
    pick = np.random.default_rng(0).choice(ii.size, size=min(2000, ii.size), replace=False)
    cell, (ox, oy) = height_map.cell_size, height_map.origin
    xs = ox + (ii[pick] + 0.5) * cell
    ys = oy + (jj[pick] + 0.5) * cell
    hits = simulator.client.rayTestBatch(
        [(x, y, 2.0) for x, y in zip(xs, ys, strict=True)],
        [(x, y, -2.0) for x, y in zip(xs, ys, strict=True)],
    )
    # Rays that hit the robot, not the ground, are left out.
    terrain = set(simulator.terrain_bodies)
    on_ground = np.array([h[0] in terrain for h in hits])
    measured = np.array([h[3][2] for h in hits])
    truth = heights[ii[pick], jj[pick]]
    return float(np.max(np.abs(measured - truth)[on_ground]))


def _time_collision_mode(config: AppConfig, mode: Collision, repeats: int) -> dict[str, Any]:
    config.sim.collision = mode
    space = make_design_space(config)
    height_map = make_height_map(config.terrain)
    trial_s: list[float] = []
    bare_s: list[float] = []
    with make_simulator(config, space) as simulator:
        recorder = CommandRecorder(simulator.controller)
        simulator.controller = recorder
        build_start = time.perf_counter()
        simulator.set_terrain(height_map)
        build_s = time.perf_counter() - build_start
        for design_text in SIM_DESIGNS:
            trials, bares = timed_trials(simulator, recorder, design_text, height_map, repeats)
            trial_s.extend(trials)
            bare_s.extend(bares)
        edge_error = _edge_error(simulator, height_map)
    ratios = [t / b for t, b in zip(trial_s, bare_s, strict=True)]
    return {
        "trial_s_median": round(statistics.median(trial_s), 4),
        "bare_s_median": round(statistics.median(bare_s), 4),
        "overhead_ratio": round(statistics.median(ratios), 4),
        "terrain_build_s": round(build_s, 4),
        "edge_error_m": round(edge_error, 4),
    }


def _surface_error(simulator: Simulator, height_map: HeightMap) -> dict[str, float]:
    """Gap (m) between the built collision surface and the map at 2000 random cell centres,
    by rays from above: how far a merged or heightfield surface strays from the cells."""
    rng = np.random.default_rng(1)
    ii = rng.integers(0, height_map.shape[0], 2000)
    jj = rng.integers(0, height_map.shape[1], 2000)
    cell, (ox, oy) = height_map.cell_size, height_map.origin
    xs, ys = ox + (ii + 0.5) * cell, oy + (jj + 0.5) * cell
    top = float(height_map.heights.max()) + 1.0
    hits = simulator.client.rayTestBatch(
        [(x, y, top) for x, y in zip(xs, ys, strict=True)],
        [(x, y, top - 3.0) for x, y in zip(xs, ys, strict=True)],
    )
    terrain = set(simulator.terrain_bodies)
    on_ground = np.array([h[0] in terrain for h in hits])
    gap = np.abs(np.array([h[3][2] for h in hits]) - height_map.heights[ii, jj])[on_ground]
    return {"max": round(float(gap.max()), 4), "mean": round(float(gap.mean()), 4)}


def _dense_trials(
    config: AppConfig, height_map: HeightMap, trials: int, seed: int
) -> dict[str, Any]:
    """Every bench design's ``trials`` trials on one representation of a map: the per-design
    mean distances, CPU seconds per trial (median over designs) and the surface error."""
    space = make_design_space(config)
    means: dict[str, float] = {}
    seconds: list[float] = []
    with make_simulator(config, space) as simulator:
        build_start = time.perf_counter()
        simulator.set_terrain(height_map)
        build_s = time.perf_counter() - build_start
        for design_text in SIM_DESIGNS:
            design = space.parse(design_text)
            simulator.simulate(design, height_map, 1, 10_000 + seed)  # load the robot
            # CPU seconds of this process (PyBullet DIRECT steps in it): other jobs on the
            # machine do not move the ratios between representations.
            start = time.process_time()
            result = simulator.simulate(design, height_map, trials, seed)
            seconds.append((time.process_time() - start) / trials)
            means[design_text] = result.mean
        surface = _surface_error(simulator, height_map)
    return {
        "means": means,
        "trial_s_median": statistics.median(seconds),
        "build_s": build_s,
        "surface_error_m": surface,
    }


def _agreement(a: dict[str, float], b: dict[str, float]) -> dict[str, float]:
    """How two sets of per-design mean distances agree: the mean and largest difference (m)
    and the Spearman correlation of the designs' order."""
    keys = sorted(a)
    diffs = [abs(a[k] - b[k]) for k in keys]
    rho = float(stats.spearmanr([a[k] for k in keys], [b[k] for k in keys]).statistic)
    return {
        "mean_abs_diff_m": round(float(np.mean(diffs)), 3),
        "max_abs_diff_m": round(float(np.max(diffs)), 3),
        "spearman": round(rho, 3),
    }


def bench_dense_map(config: AppConfig, trials: int = 20) -> dict[str, Any]:
    """A measured map (``terrain.file``) against the exact box representation.

    For each merge tolerance in ``DENSE_TOLERANCES`` and for a heightfield: boxes built,
    seconds per trial, the ratio to a generated course of the configured preset (the
    target is ``DENSE_TARGET_VS_GENERATED``), the surface's error at cell centres, and how
    the designs' mean distances agree with the exact boxes' under the same trial seeds.
    The noise beside it is the exact boxes against themselves with other seeds: a
    representation whose disagreement is within it answers as the exact one does. Times
    are CPU seconds of this one process.
    """
    assert config.terrain.file is not None
    exact_config = copy.deepcopy(config)
    exact_config.sim.collision = Collision.boxes
    exact_map = dataclasses.replace(make_height_map(config.terrain), merge_tolerance=0.0)
    generated_config = copy.deepcopy(exact_config)
    generated_config.terrain.file = None
    generated_map = make_height_map(generated_config.terrain)
    generated = _dense_trials(generated_config, generated_map, trials, 0)
    exact = _dense_trials(exact_config, exact_map, trials, 0)
    exact_again = _dense_trials(exact_config, exact_map, trials, 1)

    def row(name: str, measured: dict[str, Any], height_map: HeightMap | None) -> dict[str, Any]:
        """One representation; ``height_map`` is the one its boxes were built from (None:
        a heightfield)."""
        return {
            "collision": name,
            "merge_tolerance": None if height_map is None else height_map.merge_tolerance,
            "boxes": None if height_map is None else len(height_map_to_boxes(height_map)[0]),
            "trial_s_median": round(measured["trial_s_median"], 4),
            "vs_generated": round(measured["trial_s_median"] / generated["trial_s_median"], 3),
            "build_s": round(measured["build_s"], 3),
            "surface_error_m": measured["surface_error_m"],
            "agreement_with_exact": _agreement(measured["means"], exact["means"]),
        }

    rows = [row("boxes, exact", exact, exact_map)]
    for tolerance in DENSE_TOLERANCES[1:]:
        merged_map = dataclasses.replace(exact_map, merge_tolerance=tolerance)
        merged = _dense_trials(exact_config, merged_map, trials, 0)
        rows.append(row(f"boxes, merged within {tolerance:g} m", merged, merged_map))
    heightfield_config = copy.deepcopy(exact_config)
    heightfield_config.sim.collision = Collision.heightfield
    heightfield = _dense_trials(heightfield_config, exact_map, trials, 0)
    rows.append(row("heightfield", heightfield, None))
    return {
        "file": config.terrain.file,
        "cells": int(exact_map.heights.size),
        "cell_size": exact_map.cell_size,
        "designs": list(SIM_DESIGNS),
        "trials_per_design": trials,
        "generated": {
            "terrain": f"{generated_config.terrain.name} seed {generated_config.terrain.seed}",
            "boxes": len(height_map_to_boxes(generated_map)[0]),
            "trial_s_median": round(generated["trial_s_median"], 4),
        },
        "default_merge_tolerance": config.terrain.file_merge_tolerance,
        "noise_exact_vs_itself": _agreement(exact_again["means"], exact["means"]),
        "representations": rows,
        "targets": {"vs_generated": DENSE_TARGET_VS_GENERATED},
    }


def bench_sim(config: AppConfig, repeats: int = 5) -> dict[str, Any]:
    """Seconds per 150-step trial and the simulator's cost over bare PyBullet stepping.

    One process, one core. Trials of several designs on the configured terrain (``mid`` by
    default); the ratio is the median of per-trial ratios against an exact replay of the
    same commands from the same start. With ``terrain.file`` set, the measured map is
    compared with a generated course instead (``bench_dense_map``).
    """
    if config.terrain.file:
        return {"dense_map": bench_dense_map(config)}
    boxes = _time_collision_mode(config, Collision.boxes, repeats)
    heightfield = _time_collision_mode(config, Collision.heightfield, max(2, repeats // 2))
    return {
        "terrain": f"{config.terrain.name} seed {config.terrain.seed}",
        "designs": list(SIM_DESIGNS),
        "trials_per_design": repeats,
        "control_steps": config.sim.control_steps,
        "physics_steps_per_trial": (config.sim.control_steps + config.sim.settle_steps)
        * config.sim.physics_substeps,
        "trial_s_median": boxes["trial_s_median"],
        "overhead_ratio": boxes["overhead_ratio"],
        "targets": {"trial_s_median": 0.25, "overhead_ratio": 1.10},
        "collision": {"boxes": boxes, "heightfield": heightfield},
    }
