"""``designrl bench wheel-leg``: how the scripted controller should drive the wheel-leg (``h``,
a leg whose ankle carries a driven wheel): rolling with its leg held out to the side,
walking with the legs' gait on a held wheel, or both at once.

Each way is measured on flat, low and high courses, on designs of the wheel-leg space made of
wheel-legs alone and mixed with legs and wheels, beside the all-leg and all-wheel designs
(which no choice changes). The trials' seeds are the same for every way, so the ways differ
only in how the wheel-legs are driven.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np
from tqdm import tqdm

from designrl.apps.evaluation_run import held_out_courses
from designrl.config.loading import load_config
from designrl.config.schema import AppConfig
from designrl.evaluate.plots import save_wheel_leg_plot
from designrl.sim.control import WHEEL_LEG_GAIT, WHEEL_LEG_GAITS, ScriptedController
from designrl.sim.design import DesignSpace
from designrl.sim.simulator import FAIL_FLIPPED, FAIL_OFF_COURSE, Simulator
from designrl.sim.terrain import generate_height_map

SPACE = "wheel_leg_symmetric"
CLASSES = ("flat", "low", "high")
COURSES_PER_CLASS = 3
REFERENCES = ("lll", "www")  # no way of driving a wheel-leg changes these
WITH_WHEEL_LEGS = ("hhh", "hnh", "lhl", "whw")


def bench_wheel_leg(config: AppConfig) -> dict[str, Any]:
    """Per class and design, the mean distance under each way of driving the wheel-legs,
    and the way chosen (see the module docstring); a plot in ``evaluation.output_dir``."""
    space = DesignSpace.from_config(load_config([f"design_space={SPACE}"]).design_space)
    trials = config.trials_per_design()
    courses = [
        (name, generate_height_map(terrain))
        for name, terrain in held_out_courses(config, COURSES_PER_CLASS, classes=CLASSES)
    ]
    runs = [(design, WHEEL_LEG_GAIT) for design in REFERENCES] + [
        (design, gait) for gait in WHEEL_LEG_GAITS for design in WITH_WHEEL_LEGS
    ]
    robot = config.robot
    # class -> "design" or "design/way" -> per-course means, and trial failures
    means: dict[str, dict[str, list[float]]] = {name: {} for name in CLASSES}
    failures: dict[str, dict[str, list[bool]]] = {name: {} for name in CLASSES}
    bar = tqdm(total=len(runs) * len(courses), desc="wheel-leg ways", unit="eval", mininterval=1.0)
    try:
        for gait in WHEEL_LEG_GAITS:
            controller = ScriptedController(config.controller, robot.leg, robot.wheel, gait)
            with Simulator(space, robot, config.sim, controller) as simulator:
                for design, way in runs:
                    if way != gait:
                        continue
                    label = design if design in REFERENCES else f"{design}/{gait}"
                    for index, (name, height_map) in enumerate(courses):
                        result = simulator.simulate(
                            space.parse(design), height_map, trials, config.seed + index
                        )
                        means[name].setdefault(label, []).append(result.mean)
                        failures[name].setdefault(label, []).extend(
                            t.failure in (FAIL_FLIPPED, FAIL_OFF_COURSE) for t in result.trials
                        )
                        bar.update()
    finally:
        bar.close()
    table = {
        name: {
            label: {
                "mean": round(float(np.mean(values)), 3),
                "failures": round(float(np.mean(failures[name][label])), 3),
            }
            for label, values in rows.items()
        }
        for name, rows in means.items()
    }
    # A way's score: its wheel-leg designs' mean distance over every class and course.
    score = {
        gait: round(
            float(
                np.mean(
                    [
                        v
                        for name in CLASSES
                        for d in WITH_WHEEL_LEGS
                        for v in means[name][f"{d}/{gait}"]
                    ]
                )
            ),
            3,
        )
        for gait in WHEEL_LEG_GAITS
    }
    plot = (Path(config.evaluation.output_dir) / "wheel_leg_gaits.png").resolve()
    save_wheel_leg_plot(table, plot)
    return {
        "space": SPACE,
        "courses_per_class": COURSES_PER_CLASS,
        "trials": trials,
        "table": table,
        "mean_over_wheel_leg_designs": score,
        "best_way": max(score, key=score.__getitem__),
        "default_way": WHEEL_LEG_GAIT,
        "plot": str(plot),
    }
