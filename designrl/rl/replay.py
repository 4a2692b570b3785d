"""Proportional prioritized experience replay (Schaul et al., 2016) on a sum tree.

Transitions enter at the current maximum priority; sampling is stratified over the total
priority, so each draw is O(log n); the learner's TD errors become the new priorities
``(|delta| + eps) ** alpha``; importance-sampling weights ``(N P(i)) ** -beta`` are normalised
by their largest possible value. ``alpha = 0`` gives uniform replay with unit weights.
"""

from __future__ import annotations

from typing import Any, NamedTuple

import numpy as np


class SumTree:
    """A complete binary tree over ``capacity`` leaves; each node holds its subtree's sum.

    Leaves sit at ``size .. 2 * size - 1`` of one array (``size`` a power of two), the root at
    index 1, so a prefix-sum search for a whole batch is one vectorised walk down the tree.
    """

    def __init__(self, capacity: int) -> None:
        if capacity < 1:
            raise ValueError(f"capacity must be positive, got {capacity}")
        self.capacity = capacity
        self.size = 1 << max(0, (capacity - 1).bit_length())
        self.depth = self.size.bit_length() - 1
        self.nodes = np.zeros(2 * self.size, dtype=np.float64)

    @property
    def total(self) -> float:
        return float(self.nodes[1])

    def leaves(self) -> np.ndarray:
        return self.nodes[self.size : self.size + self.capacity]

    def update(self, indices: np.ndarray, values: np.ndarray) -> None:
        """Set leaf values and refresh their ancestors, one tree level at a time."""
        nodes = np.asarray(indices, dtype=np.int64) + self.size
        self.nodes[nodes] = values
        for _ in range(self.depth):
            nodes = np.unique(nodes // 2)
            self.nodes[nodes] = self.nodes[2 * nodes] + self.nodes[2 * nodes + 1]

    def find(self, prefix_sums: np.ndarray) -> np.ndarray:
        """Leaf index whose cumulative-sum interval contains each value."""
        values = np.array(prefix_sums, dtype=np.float64)
        nodes = np.ones(values.shape, dtype=np.int64)
        for _ in range(self.depth):
            left = 2 * nodes
            go_right = values >= self.nodes[left]
            values -= np.where(go_right, self.nodes[left], 0.0)
            nodes = left + go_right
        # Float round-off can point past the last filled leaf; clamp into range.
        return np.minimum(nodes - self.size, self.capacity - 1)


class Transition(NamedTuple):
    """One design decision: terrain grid, state, module chosen, reward, next state."""

    terrain: np.ndarray
    state: np.ndarray
    action: int
    reward: float
    next_state: np.ndarray
    done: bool
    episode_id: int


class ReplaySample(NamedTuple):
    """A mini-batch with where it came from and its importance-sampling weights."""

    indices: np.ndarray
    weights: np.ndarray
    terrain: np.ndarray
    state: np.ndarray
    action: np.ndarray
    reward: np.ndarray
    next_state: np.ndarray
    done: np.ndarray


class PrioritizedReplay:
    """A ring buffer of transitions with proportional priorities."""

    def __init__(
        self,
        capacity: int,
        grid_shape: tuple[int, int],
        state_size: int,
        alpha: float = 0.6,
        epsilon: float = 1e-3,
        seed: int = 0,
    ) -> None:
        if capacity < 1:
            raise ValueError(f"replay.capacity must be positive, got {capacity}")
        if alpha < 0 or epsilon <= 0:
            raise ValueError(f"replay.alpha must be >= 0 and epsilon > 0 ({alpha}, {epsilon})")
        self.capacity = capacity
        self.alpha = alpha
        self.epsilon = epsilon
        self.tree = SumTree(capacity)
        self.terrain = np.zeros((capacity, *grid_shape), dtype=np.float32)
        self.state = np.zeros((capacity, state_size), dtype=np.float32)
        self.next_state = np.zeros((capacity, state_size), dtype=np.float32)
        self.action = np.zeros(capacity, dtype=np.int64)
        self.reward = np.zeros(capacity, dtype=np.float32)
        self.done = np.zeros(capacity, dtype=bool)
        self.episode_id = np.full(capacity, -1, dtype=np.int64)
        self.max_priority = 1.0
        self.cursor = 0
        self.count = 0
        self.rng = np.random.default_rng(seed)

    def __len__(self) -> int:
        return self.count

    def add(self, transitions: list[Transition]) -> None:
        """Insert at the current maximum priority, so every new transition is seen soon."""
        for t in transitions:
            i = self.cursor
            self.terrain[i] = t.terrain
            self.state[i] = t.state
            self.action[i] = t.action
            self.reward[i] = t.reward
            self.next_state[i] = t.next_state
            self.done[i] = t.done
            self.episode_id[i] = t.episode_id
            self.tree.update(np.array([i]), np.array([self.max_priority**self.alpha]))
            self.cursor = (i + 1) % self.capacity
            self.count = min(self.count + 1, self.capacity)

    def probabilities(self) -> np.ndarray:
        """Sampling probability of each stored transition."""
        leaves = self.tree.leaves()[: self.count]
        return np.asarray(leaves / leaves.sum())

    def sample(self, batch_size: int, beta: float) -> ReplaySample:
        if self.count == 0:
            raise ValueError("cannot sample from an empty replay buffer")
        total = self.tree.total
        # One draw per equal slice of the total priority (stratified, as Schaul et al.).
        bounds = np.linspace(0.0, total, batch_size + 1)
        targets = self.rng.uniform(bounds[:-1], bounds[1:])
        indices = self.tree.find(targets)
        indices = np.minimum(indices, self.count - 1)
        leaves = self.tree.leaves()[: self.count]
        probabilities = leaves[indices] / total
        smallest = leaves.min() / total
        weights = (self.count * probabilities) ** -beta / (self.count * smallest) ** -beta
        return ReplaySample(
            indices,
            weights.astype(np.float32),
            self.terrain[indices],
            self.state[indices],
            self.action[indices],
            self.reward[indices],
            self.next_state[indices],
            self.done[indices],
        )

    def update_priorities(self, indices: np.ndarray, td_errors: np.ndarray) -> None:
        priorities = np.abs(np.asarray(td_errors, dtype=np.float64)) + self.epsilon
        if not np.all(np.isfinite(priorities)):
            raise ValueError("non-finite TD errors would corrupt the replay priorities")
        self.max_priority = max(self.max_priority, float(priorities.max()))
        self.tree.update(indices, priorities**self.alpha)

    def state_dict(self) -> dict[str, Any]:
        """Arrays and counters, for checkpoints (no pickled objects).

        The N_max transitions of an episode share one terrain grid, stored once.
        """
        _, first, inverse = np.unique(
            self.episode_id[: self.count], return_index=True, return_inverse=True
        )
        return {
            "terrain_unique": self.terrain[: self.count][first],
            "terrain_index": inverse.astype(np.int64),
            "state": self.state[: self.count].copy(),
            "next_state": self.next_state[: self.count].copy(),
            "action": self.action[: self.count].copy(),
            "reward": self.reward[: self.count].copy(),
            "done": self.done[: self.count].copy(),
            "episode_id": self.episode_id[: self.count].copy(),
            "priorities": self.tree.leaves()[: self.count].copy(),
            "max_priority": self.max_priority,
            "cursor": self.cursor,
            "count": self.count,
            "rng": self.rng.bit_generator.state,
        }

    def load_state_dict(self, state: dict[str, Any]) -> None:
        count = int(state["count"])
        if count > self.capacity:
            raise ValueError(f"checkpoint replay holds {count} > capacity {self.capacity}")
        for name in ("state", "next_state", "action", "reward", "done", "episode_id"):
            getattr(self, name)[:count] = np.asarray(state[name])
        self.terrain[:count] = np.asarray(state["terrain_unique"])[
            np.asarray(state["terrain_index"])
        ]
        self.tree = SumTree(self.capacity)
        self.tree.update(np.arange(count), np.asarray(state["priorities"], dtype=np.float64))
        self.max_priority = float(state["max_priority"])
        self.cursor = int(state["cursor"])
        self.count = count
        self.rng.bit_generator.state = state["rng"]
