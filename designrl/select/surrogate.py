"""A supervised surrogate: gradient-boosted trees on a few course features, fit on courses
whose every valid design was simulated.

It is a yardstick for the Q-network, not the paper's method: it answers the question "what
does a plain regression learn from the same height grid and the same number of
simulations?". ``NetworkSurrogate`` is the second yardstick: the Q-network's own
architecture regressed on the same table, which separates what the architecture can learn
from what reinforcement learning's data teaches it.

The trees' input is the network's own observation grid, reduced to the profile along the
robot's path (the corridor ahead of the start), so a difference between the two is the
model's and its data's, not the view's. Trees suit the task: whether a wheel climbs
is a threshold on block height, which a tree splits on and a small ReLU network must learn
from few courses.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
import torch
from sklearn.ensemble import HistGradientBoostingRegressor

from designrl.config.schema import DQNConfig, ObservationConfig
from designrl.rl.network import QNetwork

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


def _checked_table(
    grids: Sequence[np.ndarray], means: np.ndarray, designs: Sequence[str], min_courses: int
) -> np.ndarray:
    """``means`` as a float (courses, designs) table, one row per grid; else ValueError."""
    table = np.asarray(means, dtype=np.float64)
    if table.shape != (len(grids), len(designs)) or len(grids) < min_courses:
        courses = "courses" if min_courses <= 1 else f"courses >= {min_courses}"
        raise ValueError(
            f"means must be ({courses}, designs) = ({len(grids)}, {len(designs)}), "
            f"got {table.shape}"
        )
    return table


def _design_states(designs: Sequence[str], modules: Sequence[str]) -> torch.Tensor:
    """The network surrogate's state input: each design's one-hot, one row per design."""
    return torch.tensor(
        np.stack([design_features(d, modules) for d in designs]), dtype=torch.float32
    )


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
        means = _checked_table(grids, means, designs, min_courses=1)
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


@dataclass
class NetworkSurrogate:
    """The Q-network's own architecture (``dqn``'s convolutions over the grid and hidden
    layers) with the whole design one-hot as its state and one output, regressed on the mean
    distance of every design on every course: the network without reinforcement learning,
    its exploration or its bootstrapped targets. One head."""

    designs: tuple[str, ...]
    modules: tuple[str, ...]
    network: QNetwork
    # Targets are standardised for training; estimates are in metres.
    mean: float
    scale: float

    # Courses per optimizer step, the share of courses held out to stop on, and how many
    # epochs without a better held-out loss end training.
    BATCH_COURSES = 16
    HELD_OUT = 0.1
    PATIENCE = 15
    MAX_EPOCHS = 400

    @classmethod
    def fit(
        cls,
        grids: Sequence[np.ndarray],
        means: np.ndarray,
        designs: Sequence[str],
        modules: Sequence[str],
        dqn: DQNConfig,
        seed: int,
    ) -> NetworkSurrogate:
        """Fit on ``means[course, design]`` (as ``CourseSurrogate.fit``) with Adam at
        ``dqn.lr``, stopping when the loss on a tenth of the courses stops falling."""
        # Two courses at least: one is held out to stop on.
        means = _checked_table(grids, means, designs, min_courses=2)
        torch.manual_seed(seed)
        rng = np.random.default_rng(seed)
        states = _design_states(designs, modules)
        network = QNetwork(
            grids[0].shape,
            states.shape[1],
            1,
            dqn.conv_channels,
            dqn.kernel_size,
            dqn.hidden_sizes,
            dqn.height_scale,
        )
        surrogate = cls(
            tuple(designs), tuple(modules), network, float(means.mean()), float(means.std()) or 1.0
        )
        terrain = torch.tensor(np.stack(grids), dtype=torch.float32)
        target = torch.tensor((means - surrogate.mean) / surrogate.scale, dtype=torch.float32)
        order = rng.permutation(len(grids))
        held = order[: max(1, round(len(grids) * cls.HELD_OUT))]
        train = order[len(held) :]

        def loss(courses: np.ndarray) -> torch.Tensor:
            grid = terrain[courses].repeat_interleave(len(designs), dim=0)
            q: torch.Tensor = network(grid, states.repeat(len(courses), 1))[:, 0]
            squared: torch.Tensor = ((q - target[courses].reshape(-1)) ** 2).mean()
            return squared

        optimizer = torch.optim.Adam(network.parameters(), lr=dqn.lr)
        best, best_state, stale = float("inf"), network.state_dict(), 0
        for _ in range(cls.MAX_EPOCHS):
            network.train()
            shuffled = rng.permutation(train)
            for batch in np.array_split(shuffled, max(1, len(train) // cls.BATCH_COURSES)):
                optimizer.zero_grad()
                loss(batch).backward()  # type: ignore[no-untyped-call]
                optimizer.step()
            network.eval()
            with torch.no_grad():
                held_loss = float(loss(held))
            if held_loss < best - 1e-4:
                best, stale = held_loss, 0
                best_state = {k: v.clone() for k, v in network.state_dict().items()}
            else:
                stale += 1
                if stale >= cls.PATIENCE:
                    break
        network.load_state_dict(best_state)
        network.eval()
        return surrogate

    def estimates(self, grid: np.ndarray) -> dict[str, float]:
        """Every design's estimated mean distance on one course."""
        states = _design_states(self.designs, self.modules)
        terrain = torch.tensor(np.asarray(grid, dtype=np.float32)).expand(len(self.designs), -1, -1)
        with torch.no_grad():
            values = self.network(terrain, states)[:, 0].numpy()
        return {
            d: float(v) * self.scale + self.mean for d, v in zip(self.designs, values, strict=True)
        }
