"""Reading designs out of a trained Q-network: the paper's sampling tree, every design's
terminal Q-value, and the greedy design. The module-by-module roll-out itself is the acting
policy's (``designrl.rl.policy``), shared with training."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import torch

from designrl.rl.network import QNetwork
from designrl.rl.policy import choose_design, roll_out
from designrl.rl.uncertainty import terminal_estimates
from designrl.sim.design import Design, DesignSpace


def terminal_q(network: QNetwork, space: DesignSpace, grid: np.ndarray) -> dict[Design, float]:
    """Every complete design's terminal Q-value, its estimated performance on the terrain.

    The last decision's Q(s_{N-1}, a) is the network's estimate of the reward of the design
    that decision completes (paper, Section 3.3): the heads' mean of
    ``designrl.rl.uncertainty.terminal_estimates``, one batch, one convolution pass.
    """
    return {d: mean for d, (mean, _) in terminal_estimates(network, space, grid).items()}


def greedy_design(network: QNetwork, space: DesignSpace, grid: np.ndarray) -> Design:
    """Follow argmax Q from the empty chassis to a complete design."""
    actions, _ = choose_design(network, space, grid, temperature=None)
    return space.from_actions(actions)


@dataclass(frozen=True)
class RankedDesign:
    """One design of a selection: its estimated performance and how often it was sampled."""

    design: Design
    estimate: float
    count: int


@torch.no_grad()
def sampling_tree(
    network: QNetwork,
    space: DesignSpace,
    grid: np.ndarray,
    samples: int = 100,
    temperature: float = 1.0,
    rng: np.random.Generator | None = None,
) -> tuple[list[RankedDesign], int]:
    """The paper's selection (Section 3.3): the terrain fed ``samples`` times as one batch,
    each module drawn from softmax(Q / T), unique designs ranked by terminal Q-value.

    Returns the valid designs best first and the number of samples that were invalid.
    """
    if samples < 1:
        raise ValueError(f"samples={samples}: must be at least 1")
    if temperature <= 0:
        raise ValueError(f"temperature={temperature}: must be positive")
    rng = rng or np.random.default_rng(0)
    actions, estimates = roll_out(network, space, grid, samples, temperature, rng)
    counts: dict[Design, int] = {}
    estimate_of: dict[Design, float] = {}
    invalid = 0
    for row, estimate in zip(actions, estimates, strict=True):
        design = space.from_actions(tuple(int(a) for a in row))
        if not space.is_valid(design):
            invalid += 1
            continue
        counts[design] = counts.get(design, 0) + 1
        estimate_of[design] = float(estimate)
    ranked = [RankedDesign(d, estimate_of[d], counts[d]) for d in counts]
    ranked.sort(key=lambda r: -r.estimate)
    return ranked, invalid


def rank_by_estimate(network: QNetwork, space: DesignSpace, grid: np.ndarray) -> list[RankedDesign]:
    """Every valid design scored by its terminal Q-value directly, best first (count 0)."""
    scores = terminal_q(network, space, grid)
    ranked = [RankedDesign(d, q, 0) for d, q in scores.items() if space.is_valid(d)]
    ranked.sort(key=lambda r: -r.estimate)
    return ranked
