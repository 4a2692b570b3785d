"""The evolution strategy: centered ranks, reproducible noise, and a step that climbs."""

from __future__ import annotations

import numpy as np
from hypothesis import given
from hypothesis import strategies as st
from hypothesis.extra.numpy import arrays

from designrl.rl.evolution import (
    EvolutionState,
    centered_ranks,
    generation_noise,
    members,
    step,
)


@given(
    arrays(
        np.float64, st.tuples(st.integers(2, 20), st.integers(1, 5)), elements=st.floats(-1e6, 1e6)
    )
)
def test_centered_ranks_lie_in_half_unit_range_and_keep_order(scores: np.ndarray) -> None:
    ranks = centered_ranks(scores)
    assert ranks.min() >= -0.5 and ranks.max() <= 0.5
    np.testing.assert_allclose(ranks.sum(axis=0), 0.0, atol=1e-9)  # centered, ties too
    for column in range(scores.shape[1]):
        s, r = scores[:, column], ranks[:, column]
        for i in range(len(s)):
            assert np.all(r[s > s[i]] > r[i]) and np.all(r[s == s[i]] == r[i])


def test_a_pairs_scale_does_not_weigh_in_the_utility() -> None:
    scores = np.array([[1.0, 100.0], [2.0, 300.0], [3.0, 200.0]])
    np.testing.assert_array_equal(
        centered_ranks(scores), centered_ranks(scores * np.array([1000.0, 0.001]))
    )


def test_the_noise_of_a_generation_depends_on_seed_and_generation_only() -> None:
    first = generation_noise(7, 3, 4, 5)
    generation_noise(7, 2, 4, 5)  # drawing another generation first changes nothing
    np.testing.assert_array_equal(first, generation_noise(7, 3, 4, 5))
    assert not np.array_equal(first, generation_noise(7, 4, 4, 5))
    assert not np.array_equal(first, generation_noise(8, 3, 4, 5))


def test_members_are_antithetic_pairs_about_the_mean() -> None:
    state = EvolutionState.start(np.array([1.0, -2.0]))
    noise = generation_noise(0, 0, 3, 2)
    population = members(state, noise, 0.1)
    assert population.shape == (6, 2)
    np.testing.assert_allclose(
        (population[:3] + population[3:]) / 2, np.tile(state.parameters, (3, 1))
    )


def test_steps_climb_to_the_optimum_of_a_smooth_fitness() -> None:
    target = np.array([0.5, -0.3, 0.2, 0.0])
    state = EvolutionState.start(np.zeros(4))
    for generation in range(150):
        noise = generation_noise(0, generation, 8, 4)
        population = members(state, noise, 0.05)
        # Two "pairs" whose fitness differs in scale: ranks make them count alike.
        fitness = -((population - target) ** 2).sum(axis=1)
        scores = np.stack([fitness, 50.0 * fitness + 3.0], axis=1)
        state = step(state, noise, scores, 0.05, 0.02, 0.0)
    assert state.generation == 150
    assert np.linalg.norm(state.parameters - target) < 0.1 < np.linalg.norm(target)


def test_weight_decay_pulls_toward_zero_when_fitness_is_flat() -> None:
    state = EvolutionState.start(np.array([1.0, -1.0]))
    for generation in range(50):
        noise = generation_noise(0, generation, 4, 2)
        state = step(state, noise, np.ones((8, 3)), 0.05, 0.02, 0.1)
    assert np.all(np.abs(state.parameters) < 1.0)
