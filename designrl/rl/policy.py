"""The acting policy: a design assembled module by module from a Q-network.

Training explores with it (Boltzmann, one design per course), validation and the greedy
design follow argmax Q, and the paper's sampling tree (``designrl.select.sampling``) runs it
with M designs in one batch. One convolution pass over the terrain serves every decision.
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np
import torch

from designrl.rl.network import QNetwork
from designrl.sim.design import DesignSpace


class Rollout(NamedTuple):
    """Designs as module indices (one row each) and the Q-value of each row's last choice:
    the network's estimate of that design's terminal reward."""

    actions: np.ndarray  # (designs, n_slots) int64
    terminal_q: np.ndarray  # (designs,) float64


def boltzmann_probabilities(q_values: np.ndarray, temperature: float) -> np.ndarray:
    """softmax(Q / T) along the last axis, stable for any scale of Q."""
    if temperature <= 0:
        raise ValueError(f"temperature must be positive, got {temperature}")
    logits = q_values / temperature
    logits = logits - logits.max(axis=-1, keepdims=True)
    weights = np.exp(logits)
    return np.asarray(weights / weights.sum(axis=-1, keepdims=True))


@torch.no_grad()
def roll_out(
    network: QNetwork,
    space: DesignSpace,
    grid: np.ndarray,
    designs: int = 1,
    temperature: float | None = None,
    rng: np.random.Generator | None = None,
) -> Rollout:
    """Fill the slots front to back for ``designs`` designs on one terrain grid.

    Each module is drawn from softmax(Q / ``temperature``), or is argmax Q when the
    temperature is None (then every row is the same greedy design).
    """
    if designs < 1:
        raise ValueError(f"designs={designs}: must be at least 1")
    features = network.terrain_features(torch.as_tensor(grid[None], dtype=torch.float32))
    return _fill_slots(network, space, features.expand(designs, -1), temperature, rng)


@torch.no_grad()
def roll_out_each(
    network: QNetwork,
    space: DesignSpace,
    grids: np.ndarray,
    temperature: float | None = None,
    rng: np.random.Generator | None = None,
    heads: np.ndarray | None = None,
) -> Rollout:
    """One design per terrain grid (``grids``: courses x H x W), all in one batch: the
    learner chooses the next designs of every idle actor with one forward pass per slot.

    With ``heads`` (one head index per grid) each design follows its head greedily:
    Thompson sampling over the ensemble."""
    if grids.ndim != 3 or len(grids) < 1:
        raise ValueError(f"grids of shape {grids.shape}: expected (courses, H, W)")
    features = network.terrain_features(torch.as_tensor(grids, dtype=torch.float32))
    return _fill_slots(network, space, features, temperature, rng, heads)


def _fill_slots(
    network: QNetwork,
    space: DesignSpace,
    features: torch.Tensor,
    temperature: float | None,
    rng: np.random.Generator | None,
    heads: np.ndarray | None = None,
) -> Rollout:
    if temperature is not None and rng is None:
        raise ValueError("sampling with a temperature needs an rng")
    designs = features.shape[0]
    if heads is not None and (heads.shape != (designs,) or heads.max() >= network.heads):
        raise ValueError(f"heads {heads}: one index below {network.heads} per design")
    actions = np.zeros((designs, space.n_slots), dtype=np.int64)
    terminal = np.zeros(designs)
    for slot in range(space.n_slots):
        states = torch.as_tensor(np.stack([space.encode(row[:slot].tolist()) for row in actions]))
        if heads is not None:
            every = network.heads_from_features(features, states).numpy()
            q = every[np.arange(designs), heads].astype(np.float64)
        else:
            q = network.q_from_features(features, states).numpy().astype(np.float64)
        if temperature is None or heads is not None:
            choice = q.argmax(axis=1)
        else:
            assert rng is not None
            probabilities = boltzmann_probabilities(q, temperature)
            # One uniform draw per row against the cumulative distribution: a batched
            # categorical draw.
            draws = rng.uniform(size=(designs, 1))
            choice = np.minimum((probabilities.cumsum(axis=1) < draws).sum(axis=1), q.shape[1] - 1)
        actions[:, slot] = choice
        terminal = q[np.arange(designs), choice]
    return Rollout(actions, terminal)


def choose_design(
    network: QNetwork,
    space: DesignSpace,
    grid: np.ndarray,
    temperature: float | None,
    rng: np.random.Generator | None = None,
) -> tuple[tuple[int, ...], float]:
    """One design (module indices) and its terminal Q-value; greedy when ``temperature``
    is None."""
    rollout = roll_out(network, space, grid, 1, temperature, rng)
    return tuple(int(a) for a in rollout.actions[0]), float(rollout.terminal_q[0])
