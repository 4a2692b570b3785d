"""``select verify=K``: simulate the K designs the network is most hopeful about, and let the
simulator order them.

Hopeful means the highest upper bound, estimate plus one standard deviation
(``designrl.rl.uncertainty``): a design whose estimate is a little lower but much less
certain can still be the best, and one simulation settles it. The verified designs come
first, ranked by simulated mean; the rest keep the network's order after them.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

from designrl.config.schema import TerrainConfig
from designrl.rl.episodes import EpisodePool
from designrl.rl.simulation_jobs import JobCounts, SimulationJob, simulate_jobs, truth_seed
from designrl.sim.cache import ResultStore
from designrl.sim.simulator import SimulationResult
from designrl.sim.terrain import HeightMap


@dataclass(frozen=True)
class Candidate:
    """A valid design with its estimate (m) and the estimate's standard deviation (m; None
    without a calibrated uncertainty model, when the bound is the estimate itself)."""

    design: str
    estimate: float
    std: float | None

    @property
    def upper_bound(self) -> float:
        return self.estimate + (self.std or 0.0)


@dataclass(frozen=True)
class Verified:
    """A candidate and what the simulator said of it."""

    candidate: Candidate
    simulated: SimulationResult


def most_hopeful(candidates: Sequence[Candidate], k: int) -> list[Candidate]:
    """The ``k`` candidates of highest upper bound (ties: higher estimate, then name)."""
    return sorted(candidates, key=lambda c: (-c.upper_bound, -c.estimate, c.design))[:k]


def verify(
    candidates: Sequence[Candidate],
    k: int,
    pool: EpisodePool,
    store: ResultStore,
    simulator: str,
    terrain: TerrainConfig,
    height_map: HeightMap,
    trials: int,
    run_seed: int,
    seed_set: int = 0,
    ship_map: bool = False,
    counts: JobCounts | None = None,
) -> list[Verified]:
    """Simulate the ``k`` most hopeful candidates with ``trials`` trials (the seed set of the
    ground truth by default, so ``evaluate``'s cache answers what it already simulated) and
    return them best simulated mean first."""
    chosen = most_hopeful(candidates, k)
    seed = truth_seed(run_seed, terrain.seed, seed_set)
    jobs = [SimulationJob(terrain, height_map, c.design, seed, ship_map) for c in chosen]
    results = simulate_jobs(pool, store, simulator, jobs, trials, counts=counts)
    verified = [Verified(c, r) for c, r in zip(chosen, results, strict=True)]
    return sorted(verified, key=lambda v: -v.simulated.mean)
