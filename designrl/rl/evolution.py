"""Antithetic evolution strategies (Salimans et al. 2017, "Evolution Strategies as a Scalable
Alternative to Reinforcement Learning"): the optimizer ``designrl train-controller`` uses.

Each generation perturbs the parameters by ``+-sigma * noise`` for ``population`` noise
vectors, scores every member on the same (design, course) pairs, turns the scores into
centered ranks per pair (each pair counts alike, however far its design goes), and steps
along the rank-weighted noise with Adam.

Hand-written, not ``cma``: its whole state is three vectors and a step count, and every
random draw comes from a generator seeded by (run seed, generation), so a run resumed from
a checkpoint continues bit for bit; CMA-ES keeps a covariance matrix and draws from
NumPy's global generator.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy.stats import rankdata

ADAM_BETAS = (0.9, 0.999)
ADAM_EPSILON = 1e-8


@dataclass
class EvolutionState:
    """Everything a resumed run needs: the parameters, Adam's moments, and the generation."""

    parameters: np.ndarray
    first_moment: np.ndarray
    second_moment: np.ndarray
    generation: int = 0

    @classmethod
    def start(cls, parameters: np.ndarray) -> EvolutionState:
        zeros = np.zeros_like(parameters, dtype=float)
        return cls(np.asarray(parameters, dtype=float).copy(), zeros, zeros.copy())


def generation_noise(seed: int, generation: int, population: int, size: int) -> np.ndarray:
    """The ``population`` noise vectors of a generation (rows): from the seed and the
    generation alone, so a resumed run draws what the unbroken one would have."""
    rng = np.random.default_rng(np.random.SeedSequence([seed, 0xE5, generation]))
    return rng.standard_normal((population, size))


def members(state: EvolutionState, noise: np.ndarray, sigma: float) -> np.ndarray:
    """Parameters of each member: ``+noise`` rows, then ``-noise`` rows."""
    return np.vstack([state.parameters + sigma * noise, state.parameters - sigma * noise])


def centered_ranks(scores: np.ndarray) -> np.ndarray:
    """Ranks within each column scaled to [-0.5, 0.5] (ties share their mean rank)."""
    n = scores.shape[0]
    return np.asarray((rankdata(scores, axis=0) - 1.0) / max(n - 1, 1) - 0.5)


def step(
    state: EvolutionState,
    noise: np.ndarray,
    scores: np.ndarray,
    sigma: float,
    learning_rate: float,
    weight_decay: float,
) -> EvolutionState:
    """The next generation's state from this one's member scores (rows: members in the
    order of ``members``; columns: the pairs every member was scored on)."""
    population = noise.shape[0]
    utility = centered_ranks(scores).mean(axis=1)
    # The rank-weighted noise estimates the gradient of the smoothed fitness.
    gradient = (utility[:population] - utility[population:]) @ noise / (2 * population * sigma)
    gradient = gradient - weight_decay * state.parameters
    beta1, beta2 = ADAM_BETAS
    t = state.generation + 1
    first = beta1 * state.first_moment + (1 - beta1) * gradient
    second = beta2 * state.second_moment + (1 - beta2) * gradient**2
    update = (
        learning_rate * (first / (1 - beta1**t)) / (np.sqrt(second / (1 - beta2**t)) + ADAM_EPSILON)
    )
    return EvolutionState(state.parameters + update, first, second, t)
