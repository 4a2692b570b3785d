"""Validation during training: the greedy design of the current network on a few fixed
held-out courses, simulated on the same pool as training episodes.

Reported as ``eval/greedy_distance`` (the mean simulated distance of the greedy designs)
and ``eval/estimate_error`` (mean |terminal Q - simulated|). Not to be confused with
``designrl evaluate`` (``designrl.evaluate``), which compares a finished selector with
exhaustive simulation.
"""

from __future__ import annotations

from dataclasses import replace

import numpy as np

from designrl.config.schema import TerrainConfig
from designrl.rl.episodes import EpisodeKind, EpisodePool, EpisodeRequest, EpisodeResult
from designrl.rl.network import QNetwork
from designrl.rl.policy import choose_design
from designrl.runtime.tracking import Tracker
from designrl.sim.design import DesignSpace
from designrl.sim.terrain import generate_height_map, observation_grid

INVALID_REWARD = -10.0


def held_out_seed(run_seed: int, index: int) -> int:
    """Seeds of validation courses: a stream disjoint from the training courses'."""
    return int(np.random.SeedSequence([run_seed, 2**31, index]).generate_state(1)[0])


class Validator:
    """One validation round at a time: ``start`` submits, ``take`` collects, and the round
    closes (and is logged) when its last result is in."""

    def __init__(
        self,
        terrain: TerrainConfig,
        courses: int,
        trials: int,
        run_seed: int,
        space: DesignSpace,
        pool: EpisodePool,
        tracker: Tracker,
    ) -> None:
        self.space = space
        self.pool = pool
        self.tracker = tracker
        self.trials = trials
        self.run_seed = run_seed
        self.courses = [replace(terrain, seed=held_out_seed(run_seed, k)) for k in range(courses)]
        self.grids = [
            observation_grid(generate_height_map(course), course.observation)
            for course in self.courses
        ]
        self.round = 0
        self.last: dict[str, float] = {}
        self._pending: dict[int, float] = {}  # course index -> the network's estimate
        self._distances: dict[int, float] = {}
        self._errors: list[float] = []
        self._step = 0

    @property
    def pending(self) -> bool:
        """Whether a round is waiting for simulation results."""
        return bool(self._pending)

    def start(self, network: QNetwork, step: int) -> None:
        """Greedy designs of ``network`` on every validation course, sent to the pool."""
        self.round += 1
        self._step = step
        self._distances, self._errors = {}, []
        for k, (course, grid) in enumerate(zip(self.courses, self.grids, strict=True)):
            actions, estimate = choose_design(network, self.space, grid, temperature=None)
            design = self.space.from_actions(actions)
            if not self.space.is_valid(design):
                self._distances[k] = INVALID_REWARD
                continue
            self._pending[k] = estimate
            self.pool.submit(
                EpisodeRequest(
                    k, str(design), course, self.trials, course.seed, EpisodeKind.VALIDATION
                )
            )
        if not self._pending:  # every greedy design was invalid: nothing to wait for
            self._close()

    def take(self, result: EpisodeResult, step: int) -> None:
        """A validation result back from the pool at training step ``step`` (a duplicate
        delivery is ignored); the round is logged at the step it closes."""
        self._step = step
        estimate = self._pending.pop(result.episode_id, None)
        if estimate is None:
            return
        self._distances[result.episode_id] = result.reward
        self._errors.append(abs(estimate - result.reward))
        if not self._pending:
            self._close()

    def _close(self) -> None:
        self.last = {"eval/greedy_distance": float(np.mean(list(self._distances.values())))}
        if self._errors:
            self.last["eval/estimate_error"] = float(np.mean(self._errors))
        self.tracker.log_metrics(self.last, step=self._step)
