"""Agreement between estimated and simulated rankings (plain numpy, hand-checkable)."""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence

import numpy as np


def top_k(scores: Mapping[str, float], k: int) -> list[str]:
    """The k best keys, ties broken by name so results are reproducible."""
    return [d for d, _ in sorted(scores.items(), key=lambda kv: (-kv[1], kv[0]))[:k]]


def overlap(a: Sequence[str], b: Sequence[str]) -> int:
    return len(set(a) & set(b))


def average_ranks(values: Sequence[float]) -> np.ndarray:
    """Ranks 1..n, ties sharing the mean of their positions (as Spearman's rho needs)."""
    x = np.asarray(values, dtype=np.float64)
    order = np.argsort(x, kind="mergesort")
    ranks = np.empty(len(x))
    sorted_x = x[order]
    i = 0
    while i < len(x):
        j = i
        while j + 1 < len(x) and sorted_x[j + 1] == sorted_x[i]:
            j += 1
        ranks[order[i : j + 1]] = (i + j) / 2 + 1
        i = j + 1
    return ranks


def spearman(a: Sequence[float], b: Sequence[float]) -> float:
    """Spearman's rho: Pearson correlation of average ranks; 0 when either side is constant."""
    ra, rb = average_ranks(a), average_ranks(b)
    if np.std(ra) == 0 or np.std(rb) == 0:
        return 0.0
    return float(np.corrcoef(ra, rb)[0, 1])


def kendall(a: Sequence[float], b: Sequence[float]) -> float:
    """Kendall's tau-b (ties in either ranking handled); 0 when either side is constant."""
    x, y = np.asarray(a, dtype=np.float64), np.asarray(b, dtype=np.float64)
    i, j = np.triu_indices(len(x), k=1)
    dx, dy = np.sign(x[i] - x[j]), np.sign(y[i] - y[j])
    concordant_minus_discordant = float(np.sum(dx * dy))
    pairs_x, pairs_y = float(np.sum(dx != 0)), float(np.sum(dy != 0))
    if pairs_x == 0 or pairs_y == 0:
        return 0.0
    return concordant_minus_discordant / math.sqrt(pairs_x * pairs_y)


def regret(simulated: Mapping[str, float], chosen: str) -> float:
    """(best simulated mean - simulated mean of the chosen design) / best simulated mean."""
    best = max(simulated.values())
    if best <= 0:
        return 0.0 if simulated[chosen] >= best else 1.0
    return (best - simulated[chosen]) / best


def mean_absolute_error(estimates: Mapping[str, float], simulated: Mapping[str, float]) -> float:
    return float(np.mean([abs(estimates[d] - simulated[d]) for d in simulated]))


def interaction(table: np.ndarray) -> np.ndarray:
    """A (course x design) table less each design's mean over the courses and each course's
    mean over the designs, plus the grand mean: what sets the designs apart on one course
    beyond what sets them apart on every course of the class (and beyond what moves every
    design on that course alike, which changes no ranking)."""
    x = np.asarray(table, dtype=np.float64)
    residual: np.ndarray = (
        x - x.mean(axis=0, keepdims=True) - x.mean(axis=1, keepdims=True) + float(x.mean())
    )
    return residual


def course_knowledge(estimates: np.ndarray, truth: np.ndarray) -> float:
    """The Pearson correlation of two (course x design) tables' interactions: 1 where the
    estimates know how each course reorders the designs, 0 where they know only the class
    (a constant per design, plus any per-course shift). 0 when either side has none."""
    a, b = interaction(estimates).ravel(), interaction(truth).ravel()
    # An interaction within rounding of none (an additive table) is none: its correlation
    # would be that of the rounding errors.
    if _negligible(a, estimates) or _negligible(b, truth):
        return 0.0
    return float(np.corrcoef(a, b)[0, 1])


def _negligible(residual: np.ndarray, table: np.ndarray) -> bool:
    return bool(np.std(residual) <= 1e-9 * max(1.0, float(np.max(np.abs(table)))))


def paired_bootstrap(
    differences: Sequence[float], resamples: int, rng: np.random.Generator, level: float = 0.95
) -> tuple[float, float, float]:
    """(mean, low, high): the mean of paired per-course differences and its percentile
    bootstrap interval at ``level``, resampling courses with replacement."""
    x = np.asarray(differences, dtype=np.float64)
    if x.size == 0:
        return float("nan"), float("nan"), float("nan")
    picks = rng.integers(0, x.size, size=(resamples, x.size))
    means = x[picks].mean(axis=1)
    tail = (1 - level) / 2 * 100
    low, high = np.percentile(means, [tail, 100 - tail])
    return float(x.mean()), float(low), float(high)


def verdict(low: float, high: float) -> str:
    """A paired difference's verdict from its interval (the first ranker's minus the
    other's regret): ``better`` below 0, ``worse`` above, else ``tie``."""
    return "better" if high < 0 else "worse" if low > 0 else "tie"
