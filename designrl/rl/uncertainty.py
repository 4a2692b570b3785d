"""How far a design's estimate may be from its simulated mean: the ensemble's spread,
calibrated on simulated courses.

A network with several Q-heads (``dqn.heads``) gives, for each complete design, the heads'
mean terminal Q (the estimate) and their standard deviation (the spread). The spread alone
is not an error bar: heads that share one body agree more than the data warrant, and part of
the error is the simulator's own trial noise, which no head sees. Both depend on the
course's tallest step: on near-flat ground every design's distance is nearly certain, on
blocks about a wheel's radius tall one design sometimes gets stuck and sometimes not, and on
taller ones most designs stop alike. So the standard deviation of an estimate is modelled as

    std = sqrt((scale * spread)^2 + floor^2 + (step_scale * step)^2 + f_b^2)

where ``step`` is the course's tallest rise between neighbouring cells of the observation
grid (``course_step``) and ``f_b`` the floor of the course-height band it falls in. The
default fit (``train.calibration_bands``) has ``scale`` and one floor per band (``floor``
and ``step_scale`` 0); with no bands, ``scale``, ``floor`` and ``step_scale`` (the model of
sessions 24-25, too wide at 1 std). Either is fitted by Gaussian likelihood on courses that
were simulated for every design after training (``calibrate_on_pool``: validation-stream
courses, never the held-out courses of ``designrl evaluate``, which measures the
calibration). With ``train.calibration_fit=coverage`` the floors are then set again so that
68.3 % of the errors lie within 1 std, a Gaussian's share: the error has heavier tails than a
Gaussian (rare stuck trials), which a likelihood fit answers with a width too wide at 1 std.
Checkpoints from before a term read it as 0 (docs/benchmarks-and-results.md, calibration by
course height).
"""

from __future__ import annotations

import bisect
import itertools
import json
import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, replace
from pathlib import Path
from typing import Any

import numpy as np
import torch

from designrl.config.schema import CalibrationFit, TerrainConfig
from designrl.errors import UsageError
from designrl.rl.episodes import EpisodePool
from designrl.rl.network import QNetwork
from designrl.rl.simulation_jobs import SimulationJob, simulate_jobs, truth_seed
from designrl.rl.validation import held_out_seed
from designrl.runtime.files import atomic_write
from designrl.sim.cache import NoCache
from designrl.sim.design import Design, DesignSpace
from designrl.sim.terrain import generate_height_map, observation_grid

# Calibration courses come from the validation stream, past the indices validation uses.
CALIBRATION_OFFSET = 100_000
# A Gaussian's share within 1 std, which a coverage fit gives the calibration's errors.
GAUSSIAN_WITHIN_1STD = 0.6827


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


def course_step(grid: np.ndarray) -> float:
    """The tallest rise (m) between neighbouring cells of an observation grid: a block's
    height on a block course, the local unevenness on measured ground."""
    along = np.abs(np.diff(grid, axis=0)).max(initial=0.0)
    across = np.abs(np.diff(grid, axis=1)).max(initial=0.0)
    return float(max(along, across))


@dataclass(frozen=True)
class UncertaintyModel:
    """``std = sqrt((scale * spread)^2 + floor^2 + (step_scale * step)^2 + f_b^2)`` (m),
    ``f_b`` the floor of the course-height band of ``step`` (0 without bands), fitted on
    ``courses`` courses, ``designs`` (course, design) pairs in all; ``within_1std`` and
    ``within_2std`` are the fit's own coverage (the held-out coverage is measured by
    ``designrl evaluate``)."""

    scale: float
    floor: float
    courses: int
    designs: int
    within_1std: float
    within_2std: float
    # 0 in the models fitted before the step term, which read back unchanged.
    step_scale: float = 0.0
    # Course-height bands (empty in models from before them): the steps (m) between bands,
    # increasing, and each band's own floor (m), one more than there are edges.
    band_edges: tuple[float, ...] = ()
    band_floors: tuple[float, ...] = ()
    # How the floors were fitted (models from before the coverage fit: likelihood).
    fit: CalibrationFit = CalibrationFit.likelihood

    def band_floor(self, step: float) -> float:
        """The floor of the band that ``step`` falls in (0 without bands); a step on an
        edge belongs to the band above it."""
        if not self.band_floors:
            return 0.0
        return self.band_floors[bisect.bisect_right(self.band_edges, step)]

    def std(self, spread: float, step: float) -> float:
        """The standard deviation of an estimate whose heads spread by ``spread`` on a
        course whose tallest step is ``step`` (``course_step``)."""
        return math.sqrt(
            (self.scale * spread) ** 2
            + self.floor**2
            + (self.step_scale * step) ** 2
            + self.band_floor(step) ** 2
        )

    def formula(self) -> str:
        """The fitted model in one line, for people."""
        how = "" if self.fit == CalibrationFit.likelihood else " (floors for 68.3 % coverage)"
        return self._terms() + how

    def _terms(self) -> str:
        if self.band_floors:
            names = [f"below {100 * self.band_edges[0]:.3g} cm"]
            names += [f"to {100 * edge:.3g} cm" for edge in self.band_edges[1:]]
            names.append("above")
            bands = ", ".join(
                f"{floor:.3g} {name}" for floor, name in zip(self.band_floors, names, strict=True)
            )
            return f"std = sqrt(({self.scale:.3g} x spread)^2 + f^2) m, f by step: {bands}"
        return (
            f"std = sqrt(({self.scale:.3g} x spread)^2 + {self.floor:.3g}^2 "
            f"+ ({self.step_scale:.3g} x step)^2) m"
        )

    def to_json(self) -> dict[str, float | int | str | list[float]]:
        return {
            "scale": self.scale,
            "floor": self.floor,
            "step_scale": self.step_scale,
            "courses": self.courses,
            "designs": self.designs,
            "within_1std": self.within_1std,
            "within_2std": self.within_2std,
            "band_edges": list(self.band_edges),
            "band_floors": list(self.band_floors),
            "fit": str(self.fit),
        }

    @staticmethod
    def from_json(entry: Any, source: str) -> UncertaintyModel:
        """The model a checkpoint records, every field checked (it came from a file)."""
        problem = f"{source}: not a usable designrl checkpoint: 'uncertainty' "
        if not isinstance(entry, dict):
            raise UsageError(problem + "is not a mapping")
        values = {}
        # A model from before the step term has none: it reads as step_scale 0.
        for name in ("scale", "floor", "within_1std", "within_2std", "step_scale"):
            value = entry.get(name, 0.0 if name == "step_scale" else None)
            if not isinstance(value, int | float) or not math.isfinite(value) or value < 0:
                raise UsageError(problem + f"has {name}={value!r} (a finite number >= 0 needed)")
            values[name] = float(value)
        counts = {}
        for name in ("courses", "designs"):
            value = entry.get(name)
            if not isinstance(value, int) or isinstance(value, bool) or value < 0:
                raise UsageError(problem + f"has {name}={value!r} (a count needed)")
            counts[name] = value
        # A model from before the bands has none.
        lists = {}
        for name in ("band_edges", "band_floors"):
            value = entry.get(name, [])
            if not isinstance(value, list) or not all(
                isinstance(v, int | float)
                and not isinstance(v, bool)
                and math.isfinite(v)
                and v >= 0
                for v in value
            ):
                raise UsageError(problem + f"has {name}={value!r} (a list of numbers >= 0 needed)")
            lists[name] = tuple(float(v) for v in value)
        fit = entry.get("fit", CalibrationFit.likelihood.value)
        allowed = [f.value for f in CalibrationFit]
        if fit not in allowed:
            raise UsageError(problem + f"has fit={fit!r} (one of {', '.join(allowed)} needed)")
        edges, floors = lists["band_edges"], lists["band_floors"]
        if any(b <= a for a, b in itertools.pairwise(edges)) or (
            floors and len(floors) != len(edges) + 1
        ):
            raise UsageError(
                problem + f"has band_edges={list(edges)!r} and band_floors={list(floors)!r} "
                "(increasing edges and one floor more than there are edges needed)"
            )
        return UncertaintyModel(
            values["scale"],
            values["floor"],
            counts["courses"],
            counts["designs"],
            values["within_1std"],
            values["within_2std"],
            values["step_scale"],
            edges,
            floors,
            CalibrationFit(fit),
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
    steps: Sequence[float],
    simulated: Sequence[float],
    courses: int,
    band_edges: Sequence[float] = (),
    fit: CalibrationFit = CalibrationFit.likelihood,
) -> UncertaintyModel:
    """``scale``, ``floor`` and ``step_scale`` of least Gaussian negative log-likelihood:
    a log grid over three decades and more, then a finer grid between the best point's
    neighbours (a grid cannot diverge, and two passes cost an eighth of one fine grid).
    With ``band_edges``, ``scale`` and one floor per course-height band instead
    (``_fit_banded``). With the ``coverage`` fit, the floors are then chosen again, the
    other terms kept (``_floors_for_coverage``)."""
    e, s, h, y = (np.asarray(v, dtype=np.float64) for v in (estimates, spreads, steps, simulated))
    residual2 = (y - e) ** 2
    rms = max(float(np.sqrt(residual2.mean())) if residual2.size else 1.0, 1e-3)
    model = _fit_likelihood(s, h, residual2, rms, courses, tuple(float(b) for b in band_edges))
    if fit == CalibrationFit.coverage and residual2.size:
        model = _floors_for_coverage(model, s, h, residual2, rms)
    return _with_own_coverage(model, e, s, h, y)


def _fit_likelihood(
    s: np.ndarray,
    h: np.ndarray,
    residual2: np.ndarray,
    rms: float,
    courses: int,
    band_edges: tuple[float, ...],
) -> UncertaintyModel:
    """The model of least Gaussian negative log-likelihood, its own coverage not yet set."""
    if band_edges:
        scale, band_floors = _fit_banded(s, h, residual2, rms, band_edges)
        return UncertaintyModel(
            scale, 0.0, courses, residual2.size, 0.0, 0.0, 0.0, band_edges, tuple(band_floors)
        )
    coarse = (
        np.concatenate([[0.0], np.geomspace(1e-2, 1e3, 31)]),
        np.geomspace(rms * 1e-3, rms * 10, 61),
        # A step of 0.1 m (about a wheel radius) may add up to ten times the residuals' rms.
        np.concatenate([[0.0], np.geomspace(rms * 1e-2, rms * 100, 31)]),
    )
    best = _best_on_grid(coarse, s, h, residual2)
    fine = tuple(
        np.linspace(axis[max(i - 1, 0)], axis[min(i + 1, len(axis) - 1)], 13)
        for axis, i in zip(coarse, best, strict=True)
    )
    scale, floor, step_scale = (
        float(axis[i]) for axis, i in zip(fine, _best_on_grid(fine, s, h, residual2), strict=True)
    )
    return UncertaintyModel(scale, floor, courses, residual2.size, 0.0, 0.0, step_scale)


def _floors_for_coverage(
    model: UncertaintyModel,
    spreads: np.ndarray,
    steps: np.ndarray,
    residual2: np.ndarray,
    rms: float,
) -> UncertaintyModel:
    """``model`` with each floor (one per band, or the one without bands) the smallest under
    which 68.3 % of its samples lie within 1 std, the spread and step terms as fitted. Each
    sample is covered from the floor ``sqrt(residual^2 - other terms^2)`` up, so the floor
    is an order statistic of those: exact, no search. Where the other terms alone cover
    68.3 %, the floor is 0 (and the model stays wider than that)."""
    others = (model.scale * spreads) ** 2 + (model.step_scale * steps) ** 2
    needed = np.sqrt(np.maximum(residual2 - others, 0.0))
    if not model.band_floors:
        return replace(model, floor=_covering(needed), fit=CalibrationFit.coverage)
    band = np.searchsorted(np.asarray(model.band_edges), steps, side="right")
    members = [band == b for b in range(len(model.band_floors))]
    floors = [_covering(needed[m]) if m.any() else 0.0 for m in members]
    return replace(
        model,
        band_floors=tuple(_fill_empty_bands(floors, members, rms)),
        fit=CalibrationFit.coverage,
    )


def _covering(needed: np.ndarray) -> float:
    """The smallest floor that covers ceil(68.3 %) of samples which each need ``needed``
    (a hair above it, so that the std computed from it does not round below a residual)."""
    k = max(math.ceil(GAUSSIAN_WITHIN_1STD * needed.size) - 1, 0)
    return float(np.partition(needed, k)[k]) * (1 + 1e-9)


def _with_own_coverage(
    model: UncertaintyModel, e: np.ndarray, s: np.ndarray, h: np.ndarray, y: np.ndarray
) -> UncertaintyModel:
    """``model`` with its coverage of the samples it was fitted on."""
    stds = [model.std(float(a), float(b)) for a, b in zip(s, h, strict=True)]
    within_1, within_2 = coverage(list(e), stds, list(y))
    return replace(model, within_1std=within_1, within_2std=within_2)


def _fit_banded(
    spreads: np.ndarray,
    steps: np.ndarray,
    residual2: np.ndarray,
    rms: float,
    band_edges: tuple[float, ...],
) -> tuple[float, list[float]]:
    """``scale`` and the band floors of ``std = sqrt((scale * spread)^2 + f_b^2)``, with
    ``f_b`` the floor of the course's
    step band: the error does not grow steadily with the step (it peaks where a block is
    about a wheel's radius, where one design sometimes gets stuck and sometimes not), so
    each band gets its own. Given the scale the bands are independent: a log grid of scales,
    each band's best floor on a grid, then a finer pass around the best. A band without
    samples takes its nearest neighbour's floor (the one below on a tie)."""
    band = np.searchsorted(np.asarray(band_edges), steps, side="right")
    members = [band == b for b in range(len(band_edges) + 1)]
    scales = np.concatenate([[0.0], np.geomspace(1e-2, 1e3, 31)])
    floors = [np.geomspace(rms * 1e-3, rms * 10, 61) for _ in members]
    for _ in range(2):
        best, where = math.inf, (0, [0] * len(members))
        for i, scale in enumerate(scales):
            total, chosen = 0.0, []
            for grid, m in zip(floors, members, strict=True):
                if not m.any():
                    chosen.append(0)
                    continue
                variance = grid[:, None] ** 2 + (scale * spreads[m])[None, :] ** 2
                nll = (np.log(variance) + residual2[m][None, :] / variance).sum(axis=1)
                j = int(np.argmin(nll))
                total += float(nll[j])
                chosen.append(j)
            if total < best:
                best, where = total, (i, chosen)
        i, chosen = where
        fitted = (float(scales[i]), [float(g[j]) for g, j in zip(floors, chosen, strict=True)])
        scales = np.linspace(scales[max(i - 1, 0)], scales[min(i + 1, len(scales) - 1)], 13)
        floors = [
            np.linspace(g[max(j - 1, 0)], g[min(j + 1, len(g) - 1)], 13)
            for g, j in zip(floors, chosen, strict=True)
        ]
    scale, band_floors = fitted
    return scale, _fill_empty_bands(band_floors, members, rms)


def _fill_empty_bands(floors: list[float], members: list[np.ndarray], rms: float) -> list[float]:
    """``floors`` with each band without samples given its nearest neighbour's floor (the
    one below on a tie), or every band ``rms`` when none has samples."""
    filled = [b for b, m in enumerate(members) if m.any()]
    if not filled:
        return [rms] * len(members)
    return [
        floor if m.any() else floors[min(filled, key=lambda k: (abs(k - b), k))]
        for b, (floor, m) in enumerate(zip(floors, members, strict=True))
    ]


def _best_on_grid(
    axes: tuple[np.ndarray, ...], spreads: np.ndarray, steps: np.ndarray, residual2: np.ndarray
) -> tuple[int, int, int]:
    """Indices (scale, floor, step_scale) of least negative log-likelihood on the grid, one
    scale at a time so that memory stays at one (floor, step_scale) plane per pair."""
    scales, floors, step_scales = axes
    fixed = floors[:, None, None] ** 2 + (step_scales[None, :, None] * steps[None, None, :]) ** 2
    best, where = math.inf, (0, 0, 0)
    for i, scale in enumerate(scales):
        variance = fixed + (scale * spreads[None, None, :]) ** 2
        nll = (np.log(variance) + residual2[None, None, :] / variance).sum(axis=2)
        j, k = np.unravel_index(int(np.argmin(nll)), nll.shape)
        if nll[j, k] < best:
            best, where = float(nll[j, k]), (i, int(j), int(k))
    return where


@dataclass(frozen=True)
class CalibrationSample:
    """One simulated (course, design) pair of a calibration: the network's estimate and
    spread, the course's tallest step, and every trial's distance (m)."""

    course_seed: int
    design: str
    estimate: float
    spread: float
    step: float
    distances: tuple[float, ...]

    @property
    def simulated(self) -> float:
        return float(np.mean(self.distances))

    def to_json(self) -> dict[str, Any]:
        return {
            "course_seed": self.course_seed,
            "design": self.design,
            "estimate": self.estimate,
            "spread": self.spread,
            "step": self.step,
            "distances": list(self.distances),
        }


def fit_samples(
    samples: Sequence[CalibrationSample],
    courses: int,
    band_edges: Sequence[float] = (),
    fit: CalibrationFit = CalibrationFit.likelihood,
) -> UncertaintyModel:
    """The uncertainty model fitted on ``samples`` (``fit_uncertainty``)."""
    return fit_uncertainty(
        [c.estimate for c in samples],
        [c.spread for c in samples],
        [c.step for c in samples],
        [c.simulated for c in samples],
        courses,
        band_edges,
        fit,
    )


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
    band_edges: Sequence[float] = (),
    fit: CalibrationFit = CalibrationFit.likelihood,
) -> tuple[UncertaintyModel, list[CalibrationSample]]:
    """Simulate the valid designs on ``courses`` fresh courses of the training distribution
    and fit the uncertainty model to the network's estimates there: every valid design, or
    (``designs_per_course`` > 0 and fewer than the valid ones) a uniform draw of that many
    per course, so that a large space's calibration costs what a small one's does. The
    samples come back beside the model, so that a run can keep what it was fitted on."""
    valid = [str(d) for d in space.valid_designs()]
    jobs: list[SimulationJob] = []
    # Each job's course's estimates and tallest step, in the order of ``jobs`` (and so of
    # their results).
    job_courses: list[tuple[Mapping[Design, tuple[float, float]], float]] = []
    for k in range(courses):
        course = replace(terrain, seed=held_out_seed(run_seed, CALIBRATION_OFFSET + k))
        height_map = generate_height_map(course)
        grid = observation_grid(height_map, course.observation)
        of_course = (terminal_estimates(network, space, grid), course_step(grid))
        seed = truth_seed(run_seed, course.seed, 0)
        for design in calibration_draw(valid, designs_per_course, course.seed):
            jobs.append(SimulationJob(course, height_map, design, seed))
            job_courses.append(of_course)
    results = simulate_jobs(pool, NoCache(), simulator, jobs, trials)
    samples = []
    for job, (estimated, step), result in zip(jobs, job_courses, results, strict=True):
        estimate, spread = estimated[space.parse(job.design)]
        samples.append(
            CalibrationSample(
                job.terrain.seed, job.design, estimate, spread, step, tuple(result.distances)
            )
        )
    return fit_samples(samples, courses, band_edges, fit), samples


def write_samples(
    checkpoint: Path, model: UncertaintyModel, samples: Sequence[CalibrationSample]
) -> Path:
    """The fitted model and every sample it was fitted on, as JSON beside ``checkpoint``
    (``samples_path``, atomically), and where: what a reviewer plots residuals from, and
    what another model form can be refitted on."""
    path = samples_path(checkpoint)
    document = {"model": model.to_json(), "samples": [c.to_json() for c in samples]}
    with atomic_write(path) as temporary:
        temporary.write_text(json.dumps(document) + "\n")
    return path


def samples_path(checkpoint: Path) -> Path:
    """Where a checkpoint's calibration samples are kept: beside it."""
    return checkpoint.with_name(checkpoint.stem + ".calibration.json")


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
