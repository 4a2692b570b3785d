"""How far a design's estimate may be from its simulated mean: the ensemble's spread,
calibrated on simulated courses.

A network with several Q-heads (``dqn.heads``) gives, for each complete design, the heads'
mean terminal Q (the estimate) and their standard deviation (the spread). The spread alone
is not an error bar: heads that share one body agree more than the data warrant, and part of
the error is the simulator's own trial noise, which no head sees. So the standard deviation
of an estimate is modelled as

    std = sqrt((scale * spread)^2 + floor^2)

with ``scale`` and ``floor`` fitted by Gaussian likelihood on courses that were simulated
for every design after training (``calibrate_on_pool``: validation-stream courses, never the
held-out courses of ``designrl evaluate``, which measures the calibration).
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, replace
from typing import Any

import numpy as np
import torch

from designrl.config.schema import TerrainConfig
from designrl.errors import UsageError
from designrl.rl.episodes import EpisodePool
from designrl.rl.network import QNetwork
from designrl.rl.simulation_jobs import SimulationJob, simulate_jobs, truth_seed
from designrl.rl.validation import held_out_seed
from designrl.sim.cache import NoCache
from designrl.sim.design import Design, DesignSpace
from designrl.sim.terrain import generate_height_map, observation_grid

# Calibration courses come from the validation stream, past the indices validation uses.
CALIBRATION_OFFSET = 100_000


@torch.no_grad()
def terminal_estimates(
    network: QNetwork, space: DesignSpace, grid: np.ndarray
) -> dict[Design, tuple[float, float]]:
    """Every complete design's (estimate, spread): the mean and the standard deviation over
    heads of the terminal Q-value (spread 0 with one head). One batch, one convolution."""
    designs = space.all_designs()
    actions = [space.to_actions(d) for d in designs]
    states = torch.as_tensor(np.stack([space.encode(a[:-1]) for a in actions]))
    features = network.terrain_features(torch.as_tensor(grid[None], dtype=torch.float32))
    heads = network.heads_from_features(features.expand(len(designs), -1), states)
    last = torch.as_tensor([a[-1] for a in actions])
    q = heads[torch.arange(len(designs)), :, last]  # (designs, heads)
    # The mean as the network's own Q-value takes it (QNetwork.q_from_features).
    mean = (q[:, 0] if network.heads == 1 else q.mean(dim=1)).numpy()
    spread = q.numpy().std(axis=1) if network.heads > 1 else np.zeros(len(designs))
    return {d: (float(mean[i]), float(spread[i])) for i, d in enumerate(designs)}


@dataclass(frozen=True)
class UncertaintyModel:
    """``std = sqrt((scale * spread)^2 + floor^2)`` (m), fitted on ``courses`` courses of
    ``designs`` designs each; ``within_1std`` and ``within_2std`` are the fit's own coverage
    (the held-out coverage is measured by ``designrl evaluate``)."""

    scale: float
    floor: float
    courses: int
    designs: int
    within_1std: float
    within_2std: float

    def std(self, spread: float) -> float:
        return math.hypot(self.scale * spread, self.floor)

    def to_json(self) -> dict[str, float | int]:
        return {
            "scale": self.scale,
            "floor": self.floor,
            "courses": self.courses,
            "designs": self.designs,
            "within_1std": self.within_1std,
            "within_2std": self.within_2std,
        }

    @staticmethod
    def from_json(entry: Any, source: str) -> UncertaintyModel:
        """The model a checkpoint records, every field checked (it came from a file)."""
        problem = f"{source}: not a usable designrl checkpoint: 'uncertainty' "
        if not isinstance(entry, dict):
            raise UsageError(problem + "is not a mapping")
        values = {}
        for name in ("scale", "floor", "within_1std", "within_2std"):
            value = entry.get(name)
            if not isinstance(value, int | float) or not math.isfinite(value) or value < 0:
                raise UsageError(problem + f"has {name}={value!r} (a finite number >= 0 needed)")
            values[name] = float(value)
        counts = {}
        for name in ("courses", "designs"):
            value = entry.get(name)
            if not isinstance(value, int) or isinstance(value, bool) or value < 0:
                raise UsageError(problem + f"has {name}={value!r} (a count needed)")
            counts[name] = value
        return UncertaintyModel(
            values["scale"],
            values["floor"],
            counts["courses"],
            counts["designs"],
            values["within_1std"],
            values["within_2std"],
        )


def coverage(
    estimates: Sequence[float], stds: Sequence[float], simulated: Sequence[float]
) -> tuple[float, float]:
    """Fractions of designs whose simulated mean lies within 1 and within 2 standard
    deviations of the estimate (a Gaussian error gives 0.68 and 0.95)."""
    e, s, y = (np.asarray(v, dtype=np.float64) for v in (estimates, stds, simulated))
    z = np.abs(y - e) / np.maximum(s, 1e-12)
    return float(np.mean(z <= 1)), float(np.mean(z <= 2))


def fit_uncertainty(
    estimates: Sequence[float],
    spreads: Sequence[float],
    simulated: Sequence[float],
    courses: int,
) -> UncertaintyModel:
    """``scale`` and ``floor`` of least Gaussian negative log-likelihood over a log grid
    (two parameters: a grid is exact enough and cannot diverge)."""
    e, s, y = (np.asarray(v, dtype=np.float64) for v in (estimates, spreads, simulated))
    residual2 = (y - e) ** 2
    rms = float(np.sqrt(residual2.mean())) if residual2.size else 1.0
    scales = np.concatenate([[0.0], np.geomspace(1e-2, 1e3, 121)])
    floors = np.geomspace(max(rms, 1e-3) * 1e-3, max(rms, 1e-3) * 10, 121)
    variance = (scales[:, None, None] * s[None, None, :]) ** 2 + floors[None, :, None] ** 2
    nll = (np.log(variance) + residual2[None, None, :] / variance).sum(axis=2)
    i, j = np.unravel_index(int(np.argmin(nll)), nll.shape)
    model = UncertaintyModel(float(scales[i]), float(floors[j]), courses, int(e.size), 0.0, 0.0)
    stds = [model.std(float(v)) for v in s]
    within_1, within_2 = coverage(list(e), stds, list(y))
    return replace(model, within_1std=within_1, within_2std=within_2)


def calibrate_on_pool(
    pool: EpisodePool,
    network: QNetwork,
    space: DesignSpace,
    terrain: TerrainConfig,
    courses: int,
    trials: int,
    run_seed: int,
    simulator: str,
    designs_per_course: int = 0,
) -> UncertaintyModel:
    """Simulate the valid designs on ``courses`` fresh courses of the training distribution
    and fit the uncertainty model to the network's estimates there: every valid design, or
    (``designs_per_course`` > 0 and fewer than the valid ones) a uniform draw of that many
    per course, so that a large space's calibration costs what a small one's does."""
    valid = [str(d) for d in space.valid_designs()]
    jobs: list[SimulationJob] = []
    # Each job's course's estimates, in the order of ``jobs`` (and so of their results).
    job_estimates: list[Mapping[Design, tuple[float, float]]] = []
    for k in range(courses):
        course = replace(terrain, seed=held_out_seed(run_seed, CALIBRATION_OFFSET + k))
        height_map = generate_height_map(course)
        estimated = terminal_estimates(
            network, space, observation_grid(height_map, course.observation)
        )
        seed = truth_seed(run_seed, course.seed, 0)
        for design in calibration_draw(valid, designs_per_course, course.seed):
            jobs.append(SimulationJob(course, height_map, design, seed))
            job_estimates.append(estimated)
    results = simulate_jobs(pool, NoCache(), simulator, jobs, trials)
    estimates, spreads, simulated = [], [], []
    for job, of_course, result in zip(jobs, job_estimates, results, strict=True):
        estimate, spread = of_course[space.parse(job.design)]
        estimates.append(estimate)
        spreads.append(spread)
        simulated.append(result.mean)
    return fit_uncertainty(estimates, spreads, simulated, courses)


def calibration_count(valid: int, limit: int) -> int:
    """How many of ``valid`` designs are calibrated on one course: all of them when
    ``limit`` is 0 or at least their number, else ``limit``."""
    return valid if limit <= 0 or limit >= valid else limit


def calibration_draw(valid: Sequence[str], limit: int, course_seed: int) -> list[str]:
    """The designs calibrated on one course (``calibration_count`` of them): all of
    ``valid``, or a draw without replacement by the course's seed, in the order of
    ``valid`` (so a resumed or repeated run draws the same)."""
    count = calibration_count(len(valid), limit)
    if count == len(valid):
        return list(valid)
    chosen = np.random.default_rng(course_seed).choice(len(valid), size=count, replace=False)
    return [valid[i] for i in sorted(chosen.tolist())]
