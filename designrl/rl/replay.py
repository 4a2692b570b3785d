"""Proportional prioritized experience replay (Schaul et al., 2016) on a sum tree.

Transitions enter at the current maximum priority; sampling is stratified over the total
priority, so each draw is O(log n); the learner's TD errors become the new priorities
``(|delta| + eps) ** alpha``; importance-sampling weights ``(N P(i)) ** -beta`` are normalised
by their largest possible value, that of the smallest priority in the buffer (kept at the
tree's root, so no scan of the buffer). ``alpha = 0`` gives uniform replay with unit weights.

An episode's transitions share one terrain grid, stored once in a slot that they reference
(50 x 20 float32 is 4 kB, over 95 % of a transition); a slot is reused once the last of its
transitions has been overwritten. Sampling a batch of 256 and updating its priorities take
well under a millisecond each at a capacity of 10^6 (``designrl bench replay``).
"""

from __future__ import annotations

from typing import Any, NamedTuple

import numpy as np


class SumTree:
    """A complete binary tree over ``capacity`` leaves; each node holds its subtree's sum
    (``nodes``) and its subtree's smallest leaf (``minima``; +inf over empty leaves).

    Leaves sit at ``size .. 2 * size - 1`` of each array (``size`` a power of two), the root
    at index 1, so a prefix-sum search or an update for a whole batch is one vectorised walk
    along the tree's ``depth`` levels.
    """

    def __init__(self, capacity: int) -> None:
        if capacity < 1:
            raise ValueError(f"capacity must be positive, got {capacity}")
        self.capacity = capacity
        self.size = 1 << max(0, (capacity - 1).bit_length())
        self.depth = self.size.bit_length() - 1
        self.nodes = np.zeros(2 * self.size, dtype=np.float64)
        self.minima = np.full(2 * self.size, np.inf, dtype=np.float64)
        # Row p of these views holds the two children (2p, 2p + 1) of node p: one gather.
        self._node_children = self.nodes.reshape(-1, 2)
        self._minimum_children = self.minima.reshape(-1, 2)

    @property
    def total(self) -> float:
        return float(self.nodes[1])

    @property
    def minimum(self) -> float:
        """The smallest leaf set so far (+inf while none is)."""
        return float(self.minima[1])

    def leaves(self) -> np.ndarray:
        return self.nodes[self.size : self.size + self.capacity]

    def update(self, indices: np.ndarray, values: np.ndarray) -> None:
        """Set leaf values and refresh their ancestors, one tree level at a time.

        A repeated index needs no de-duplication: every write to a parent recomputes it from
        its two children, which are final by then, so repeats write the same value."""
        nodes = np.asarray(indices, dtype=np.int64) + self.size
        self.nodes[nodes] = values
        self.minima[nodes] = self.nodes[nodes]
        for _ in range(self.depth):
            nodes = nodes >> 1
            children = self._node_children[nodes]
            self.nodes[nodes] = children[:, 0] + children[:, 1]
            children = self._minimum_children[nodes]
            self.minima[nodes] = np.minimum(children[:, 0], children[:, 1])

    def find(self, prefix_sums: np.ndarray) -> np.ndarray:
        """Leaf index whose cumulative-sum interval contains each value."""
        values = np.array(prefix_sums, dtype=np.float64)
        nodes = np.ones(values.shape, dtype=np.int64)
        for _ in range(self.depth):
            left = 2 * nodes
            left_sums = self.nodes[left]
            go_right = values >= left_sums
            values -= left_sums * go_right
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


class TerrainRows:
    """Each stored transition's terrain grid, read through its slot: ``rows[i]`` is the grid
    of transition ``i`` (zeros where none is stored yet), ``rows[a:b]`` a copy of a range."""

    def __init__(self, grids: np.ndarray, slot: np.ndarray) -> None:
        self.grids = grids
        self.slot = slot

    def __getitem__(self, index: Any) -> np.ndarray:
        return np.asarray(self.grids[self.slot[index]])

    def __len__(self) -> int:
        return len(self.slot)

    @property
    def shape(self) -> tuple[int, ...]:
        return (len(self.slot), *self.grids.shape[1:])

    def __array__(self, dtype: Any = None, copy: bool | None = None) -> np.ndarray:
        rows = np.asarray(self.grids[self.slot])
        return rows if dtype is None else rows.astype(dtype)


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
        # Terrain slots, one per distinct grid alive, plus an all-zero one (index capacity)
        # for empty rows. Sized for the worst case (every transition its own grid), but the
        # OS commits a zeroed allocation's pages only when written, and slots are handed out
        # never-used-last (below), so the resident part follows the grids alive: a third of
        # the capacity at three transitions per episode.
        self.empty_slot = capacity
        self.terrain_grids = np.zeros((capacity + 1, *grid_shape), dtype=np.float32)
        self.terrain_slot = np.full(capacity, self.empty_slot, dtype=np.int64)
        self.slot_references = np.zeros(capacity, dtype=np.int64)
        self._free_slots = np.empty(capacity, dtype=np.int64)  # a stack of released slots
        self._free_count = 0
        self.slots_touched = 0  # slots 0 .. slots_touched - 1 have held a grid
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

    @property
    def terrain(self) -> TerrainRows:
        """The terrain grid of each row, indexed like ``state`` (``terrain[i]``)."""
        return TerrainRows(self.terrain_grids, self.terrain_slot)

    @property
    def nbytes(self) -> int:
        """Bytes this buffer keeps in memory: the per-row arrays, the tree and the terrain
        slots that have held a grid (the others are never committed)."""
        rows = (self.state, self.next_state, self.action, self.reward, self.done)
        bookkeeping = (self.episode_id, self.terrain_slot, self.slot_references)
        arrays = (*rows, *bookkeeping, self._free_slots, self.tree.nodes, self.tree.minima)
        grid_bytes = int(self.terrain_grids[0].nbytes)
        return sum(int(a.nbytes) for a in arrays) + (self.slots_touched + 1) * grid_bytes

    def add(self, transitions: list[Transition]) -> None:
        """Insert at the current maximum priority, so every new transition is seen soon.

        Consecutive transitions of one episode with the same grid share its slot."""
        if not transitions:
            return
        skipped = max(0, len(transitions) - self.capacity)  # overwritten within this call
        transitions = transitions[skipped:]
        n = len(transitions)
        rows = (self.cursor + skipped + np.arange(n)) % self.capacity
        self._release(rows)
        # One slot per run of transitions sharing an episode and a grid.
        starts = [0]
        for k in range(1, n):
            this, previous = transitions[k], transitions[k - 1]
            if this.episode_id != previous.episode_id or not (
                this.terrain is previous.terrain or np.array_equal(this.terrain, previous.terrain)
            ):
                starts.append(k)
        slots = self._take_slots(len(starts))
        self.terrain_grids[slots] = np.stack([transitions[k].terrain for k in starts])
        self.slot_references[slots] = np.diff([*starts, n])
        self.terrain_slot[rows] = np.repeat(slots, np.diff([*starts, n]))
        self.state[rows] = np.stack([t.state for t in transitions])
        self.next_state[rows] = np.stack([t.next_state for t in transitions])
        self.action[rows] = [t.action for t in transitions]
        self.reward[rows] = [t.reward for t in transitions]
        self.done[rows] = [t.done for t in transitions]
        self.episode_id[rows] = [t.episode_id for t in transitions]
        self.tree.update(rows, np.full(n, self.max_priority**self.alpha))
        self.cursor = int(rows[-1] + 1) % self.capacity
        self.count = min(self.count + len(transitions) + skipped, self.capacity)

    def _release(self, rows: np.ndarray) -> None:
        """Drop the overwritten rows' references; a slot no row refers to is free again."""
        slots = self.terrain_slot[rows]
        slots, counts = np.unique(slots[slots != self.empty_slot], return_counts=True)
        self.slot_references[slots] -= counts
        freed = slots[self.slot_references[slots] == 0]
        self._free_slots[self._free_count : self._free_count + len(freed)] = freed
        self._free_count += len(freed)
        self.terrain_slot[rows] = self.empty_slot

    def _take_slots(self, n: int) -> np.ndarray:
        """Released slots first (last released, first taken), then never-used ones: the
        slots ever touched stay as many as were ever alive at once."""
        reused = min(n, self._free_count)
        self._free_count -= reused
        taken = self._free_slots[self._free_count : self._free_count + reused]
        fresh = np.arange(self.slots_touched, self.slots_touched + n - reused)
        self.slots_touched += n - reused
        return np.concatenate([taken, fresh])

    def probabilities(self) -> np.ndarray:
        """Sampling probability of each stored transition."""
        leaves = self.tree.leaves()[: self.count]
        return np.asarray(leaves / leaves.sum())

    def sample(self, batch_size: int, beta: float) -> ReplaySample:
        if self.count == 0:
            raise ValueError("cannot sample from an empty replay buffer")
        total = self.tree.total
        # One draw per equal slice of the total priority (stratified, as Schaul et al.).
        targets = (np.arange(batch_size) + self.rng.random(batch_size)) * (total / batch_size)
        indices = self.tree.find(targets)
        indices = np.minimum(indices, self.count - 1)
        priorities = self.tree.nodes[self.tree.size + indices]
        # (N P(i)) ** -beta over its largest value (N P_min) ** -beta: N and the total cancel.
        weights = (priorities / self.tree.minimum) ** -beta
        return ReplaySample(
            indices,
            weights.astype(np.float32),
            self.terrain_grids[self.terrain_slot[indices]],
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

        The N_max transitions of an episode share one terrain grid, stored once."""
        slots, inverse = np.unique(self.terrain_slot[: self.count], return_inverse=True)
        return {
            "terrain_unique": self.terrain_grids[slots],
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
        grids = np.asarray(state["terrain_unique"])
        grid_of_row = np.asarray(state["terrain_index"], dtype=np.int64)
        if len(grids) > self.capacity:
            raise ValueError(
                f"checkpoint replay holds {len(grids)} terrain grids > {self.capacity}"
            )
        if len(grid_of_row) != count or not np.all((grid_of_row >= 0) & (grid_of_row < len(grids))):
            raise ValueError(
                f"checkpoint replay's terrain_index does not index its {len(grids)} grids"
            )
        for name in ("state", "next_state", "action", "reward", "done", "episode_id"):
            getattr(self, name)[:count] = np.asarray(state[name])
        # Stored grid k goes to slot k; a grid no row refers to is released at once.
        self.terrain_grids[: len(grids)] = grids
        self.terrain_slot[:] = self.empty_slot
        self.terrain_slot[:count] = grid_of_row
        self.slot_references[:] = 0
        self.slot_references[: len(grids)] = np.bincount(
            self.terrain_slot[:count], minlength=len(grids)
        )
        unused = np.flatnonzero(self.slot_references[: len(grids)] == 0)
        self._free_slots[: len(unused)] = unused
        self._free_count = len(unused)
        self.slots_touched = len(grids)
        self.tree = SumTree(self.capacity)
        self.tree.update(np.arange(count), np.asarray(state["priorities"], dtype=np.float64))
        self.max_priority = float(state["max_priority"])
        self.cursor = int(state["cursor"])
        self.count = count
        self.rng.bit_generator.state = state["rng"]
