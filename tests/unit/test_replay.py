from __future__ import annotations

import numpy as np
import pytest

from designrl.rl.replay import PrioritizedReplay, SumTree, Transition


def _transition(i: int, reward: float = 0.0) -> Transition:
    return Transition(
        np.full((4, 3), i, np.float32),
        np.zeros(5, np.float32),
        i % 3,
        reward,
        np.ones(5, np.float32),
        True,
        i,
    )


def test_sum_tree_finds_the_leaf_of_each_prefix_sum() -> None:
    rng = np.random.default_rng(0)
    tree = SumTree(37)
    values = rng.uniform(0.1, 2.0, 37)
    tree.update(np.arange(37), values)
    assert tree.total == pytest.approx(values.sum())
    queries = rng.uniform(0, values.sum(), 2000)
    expected = np.searchsorted(np.cumsum(values), queries, side="right")
    np.testing.assert_array_equal(tree.find(queries), expected)
    tree.update(np.array([3, 3, 10]), np.array([5.0, 5.0, 0.0]))
    assert tree.total == pytest.approx(values.sum() - values[3] - values[10] + 5.0)


def test_new_transitions_enter_at_the_maximum_priority() -> None:
    replay = PrioritizedReplay(8, (4, 3), 5, alpha=1.0, seed=0)
    replay.add([_transition(0), _transition(1)])
    replay.update_priorities(np.array([0, 1]), np.array([4.0, 0.5]))
    replay.add([_transition(2)])
    leaves = replay.tree.leaves()
    assert leaves[2] == pytest.approx(4.0 + replay.epsilon)
    assert replay.max_priority == pytest.approx(4.0 + replay.epsilon)


def test_sampled_frequencies_follow_the_priorities() -> None:
    replay = PrioritizedReplay(6, (4, 3), 5, alpha=0.7, epsilon=1e-6, seed=1)
    replay.add([_transition(i) for i in range(6)])
    errors = np.array([0.1, 1.0, 2.0, 0.5, 3.0, 0.25])
    replay.update_priorities(np.arange(6), errors)
    expected = (errors + 1e-6) ** 0.7 / ((errors + 1e-6) ** 0.7).sum()
    np.testing.assert_allclose(replay.probabilities(), expected)
    draws = np.concatenate([replay.sample(100, beta=0.5).indices for _ in range(1000)])
    observed = np.bincount(draws, minlength=6) / draws.size
    # 100000 draws: the standard error of each frequency is below 0.0016.
    np.testing.assert_allclose(observed, expected, atol=0.006)
    chi2 = ((observed - expected) ** 2 / expected).sum() * draws.size
    assert chi2 < 20.5  # 99.9 % quantile of chi-square with 5 degrees of freedom


def test_importance_weights_match_the_formula() -> None:
    replay = PrioritizedReplay(4, (4, 3), 5, alpha=1.0, epsilon=1e-9, seed=2)
    replay.add([_transition(i) for i in range(4)])
    replay.update_priorities(np.arange(4), np.array([1.0, 2.0, 3.0, 4.0]))
    batch = replay.sample(64, beta=0.6)
    p = np.array([1.0, 2.0, 3.0, 4.0]) / 10.0
    weights = (4 * p) ** -0.6 / (4 * p.min()) ** -0.6
    np.testing.assert_allclose(batch.weights, weights[batch.indices], rtol=1e-5)
    assert batch.weights.max() <= 1.0
    np.testing.assert_array_equal(batch.terrain[:, 0, 0], batch.indices)


def test_alpha_zero_is_uniform_replay_with_unit_weights() -> None:
    replay = PrioritizedReplay(5, (4, 3), 5, alpha=0.0, seed=3)
    replay.add([_transition(i) for i in range(5)])
    replay.update_priorities(np.arange(5), np.array([0.0, 10.0, 0.1, 5.0, 1.0]))
    np.testing.assert_allclose(replay.probabilities(), 0.2)
    np.testing.assert_allclose(replay.sample(16, beta=1.0).weights, 1.0)


def test_the_buffer_wraps_around_and_keeps_the_newest() -> None:
    replay = PrioritizedReplay(4, (4, 3), 5, seed=4)
    replay.add([_transition(i) for i in range(6)])
    assert len(replay) == 4
    assert sorted(replay.episode_id.tolist()) == [2, 3, 4, 5]


def test_state_dict_round_trips_exactly() -> None:
    replay = PrioritizedReplay(8, (4, 3), 5, seed=5)
    replay.add([_transition(i, reward=i / 2) for i in range(6)])
    replay.update_priorities(np.arange(6), np.linspace(0.1, 2, 6))
    replay.sample(4, 0.5)
    copy = PrioritizedReplay(8, (4, 3), 5, seed=99)
    copy.load_state_dict(replay.state_dict())
    a, b = replay.sample(32, 0.5), copy.sample(32, 0.5)
    np.testing.assert_array_equal(a.indices, b.indices)
    np.testing.assert_array_equal(a.weights, b.weights)
    np.testing.assert_array_equal(copy.reward[:6], replay.reward[:6])
    np.testing.assert_array_equal(copy.terrain[:6], replay.terrain[:6])


def test_checkpoints_store_an_episodes_terrain_once() -> None:
    replay = PrioritizedReplay(8, (4, 3), 5, seed=6)
    replay.add(
        [
            _transition(0)._replace(episode_id=7, terrain=np.full((4, 3), 0.5, np.float32))
            for _ in range(3)
        ]
        + [_transition(1)]
    )
    state = replay.state_dict()
    assert state["terrain_unique"].shape == (2, 4, 3)
    copy = PrioritizedReplay(8, (4, 3), 5)
    copy.load_state_dict(state)
    np.testing.assert_array_equal(copy.terrain[:4], replay.terrain[:4])


def test_non_finite_td_errors_are_refused() -> None:
    replay = PrioritizedReplay(4, (4, 3), 5)
    replay.add([_transition(0)])
    with pytest.raises(ValueError, match="non-finite"):
        replay.update_priorities(np.array([0]), np.array([np.nan]))
