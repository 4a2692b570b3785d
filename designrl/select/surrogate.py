"""A supervised surrogate: gradient-boosted trees on a few course features, fit on courses
whose every valid design was simulated.

It is a yardstick for the Q-network, not the paper's method: it answers the question "what
does a plain regression learn from the same height grid and the same number of
simulations?". Its input is the network's own observation grid, reduced to the profile
along the robot's path (the corridor ahead of the start), so a difference between the two
is the model's and its data's, not the view's. Trees suit the task: whether a wheel climbs
is a threshold on block height, which a tree splits on and a small ReLU network must learn
from few courses.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
from sklearn.ensemble import HistGradientBoostingRegressor

from designrl.config.schema import ObservationConfig

# The corridor the robot drives along: |y| below this (m). The side mounts sit 0.18 m off
# the centre line and the modules reach out from them, so this covers the robot's footprint
# and some drift.
CORRIDOR_HALF_WIDTH = 0.6
# Along the course the corridor is cut into segments of this length (m).
SEGMENT_LENGTH = 1.6
# A cell higher than this (m) holds a block.
BLOCK_HEIGHT = 0.005


def course_features(grid: np.ndarray, observation: ObservationConfig) -> np.ndarray:
    """A course as a short vector: over the whole grid and over the corridor its maximum,
    mean and share of block cells; then, segment by segment along the corridor, the same
    three. ``grid`` is ``observation_grid``'s (x cells, y cells) view."""
    nx, ny = grid.shape
    x0, x1 = observation.x_range
    y0, y1 = observation.y_range
    ys = y0 + (np.arange(ny) + 0.5) * (y1 - y0) / ny
    xs = x0 + (np.arange(nx) + 0.5) * (x1 - x0) / nx
    corridor = grid[:, np.abs(ys) < CORRIDOR_HALF_WIDTH]
    if corridor.shape[1] == 0:  # a grid too coarse to have a cell in the corridor
        corridor = grid[:, [int(np.argmin(np.abs(ys)))]]
    segments = np.floor((xs - x0) / SEGMENT_LENGTH).astype(np.int64)
    features = [*_summary(grid), *_summary(corridor)]
    for segment in range(int(segments.max()) + 1):
        features += _summary(corridor[segments == segment])
    return np.asarray(features, dtype=np.float64)


def _summary(cells: np.ndarray) -> list[float]:
    return [float(cells.max()), float(cells.mean()), float((cells > BLOCK_HEIGHT).mean())]


def design_features(design: str, modules: Sequence[str]) -> np.ndarray:
    """One-hot of each slot's module letter among ``modules`` (the design space's)."""
    onehot = np.zeros(len(design) * len(modules))
    for slot, letter in enumerate(design):
        onehot[slot * len(modules) + modules.index(letter)] = 1.0
    return onehot


@dataclass
class CourseSurrogate:
    """Mean distance (m) of a design on a course, from the course's features and the
    design's modules: one regressor over every (course, design) pair."""

    designs: tuple[str, ...]
    modules: tuple[str, ...]
    observation: ObservationConfig
    model: HistGradientBoostingRegressor

    @classmethod
    def fit(
        cls,
        grids: Sequence[np.ndarray],
        means: np.ndarray,
        designs: Sequence[str],
        modules: Sequence[str],
        observation: ObservationConfig,
        seed: int,
    ) -> CourseSurrogate:
        """Fit on ``means[course, design]``, the simulated mean distance of each of
        ``designs`` (written in the letters ``modules``) on the course of ``grids[course]``."""
        means = np.asarray(means, dtype=np.float64)
        if means.shape != (len(grids), len(designs)):
            raise ValueError(
                f"means must be (courses, designs) = ({len(grids)}, {len(designs)}), "
                f"got {means.shape}"
            )
        surrogate = cls(
            tuple(designs),
            tuple(modules),
            observation,
            # Early stopping holds out 10 % of the pairs; the seed fixes which.
            HistGradientBoostingRegressor(
                max_iter=400, learning_rate=0.05, early_stopping=True, random_state=seed
            ),
        )
        surrogate.model.fit(surrogate._table(grids), means.reshape(-1))
        return surrogate

    def estimates(self, grid: np.ndarray) -> dict[str, float]:
        """Every design's estimated mean distance on one course."""
        values = self.model.predict(self._table([grid]))
        return {d: float(v) for d, v in zip(self.designs, values, strict=True)}

    def _table(self, grids: Sequence[np.ndarray]) -> np.ndarray:
        """One row per (course, design): the course's features, then the design's."""
        courses = np.stack([course_features(g, self.observation) for g in grids])
        modules = np.stack([design_features(d, self.modules) for d in self.designs])
        return np.concatenate(
            [
                np.repeat(courses, len(self.designs), axis=0),
                np.tile(modules, (len(grids), 1)),
            ],
            axis=1,
        )
