"""Reading designs out of a trained Q-network."""

from __future__ import annotations

import numpy as np
import torch

from designrl.design import Design, DesignSpace
from designrl.model import QNetwork


@torch.no_grad()
def terminal_q(network: QNetwork, space: DesignSpace, grid: np.ndarray) -> dict[Design, float]:
    """Every complete design's terminal Q-value, its estimated performance on the terrain.

    The last decision's Q(s_{N-1}, a) is the network's estimate of the reward of the design
    that decision completes (paper, Section 3.3). One batch, one convolution pass.
    """
    designs = space.all_designs()
    actions = [space.to_actions(d) for d in designs]
    states = torch.as_tensor(np.stack([space.encode(a[:-1]) for a in actions]))
    features = network.terrain_features(torch.as_tensor(grid[None], dtype=torch.float32))
    q = network.q_from_features(features.expand(len(designs), -1), states).numpy()
    return {d: float(q[i, a[-1]]) for i, (d, a) in enumerate(zip(designs, actions, strict=True))}


@torch.no_grad()
def greedy_design(network: QNetwork, space: DesignSpace, grid: np.ndarray) -> Design:
    """Follow argmax Q from the empty chassis to a complete design."""
    features = network.terrain_features(torch.as_tensor(grid[None], dtype=torch.float32))
    actions: list[int] = []
    for _ in range(space.n_slots):
        state = torch.as_tensor(space.encode(actions)[None])
        actions.append(int(network.q_from_features(features, state)[0].argmax()))
    return space.from_actions(actions)
