"""The replay's terrain storage (one grid per episode, shared by its transitions) against a
per-row model: wrap-around, reload, slot reuse, and the minimum priority after overwrites."""

from __future__ import annotations

import numpy as np

from designrl.rl.replay import PrioritizedReplay, Transition


def _episode(episode_id: int, length: int, rng: np.random.Generator) -> list[Transition]:
    grid = rng.uniform(0, 1, (4, 3)).astype(np.float32)
    return [
        Transition(
            grid,
            np.full(5, k, np.float32),
            k % 3,
            float(k),
            np.ones(5, np.float32),
            k == length - 1,
            episode_id,
        )
        for k in range(length)
    ]


def test_terrain_slots_match_a_per_row_copy_through_wrap_around_and_reload() -> None:
    rng = np.random.default_rng(0)
    capacity = 50
    replay = PrioritizedReplay(capacity, (4, 3), 5, seed=0)
    model = np.zeros((capacity, 4, 3), np.float32)  # what a per-row buffer would hold
    cursor, episode = 0, 0
    for _ in range(200):
        batch: list[Transition] = []
        for _ in range(int(rng.integers(1, 4))):
            batch += _episode(episode, int(rng.integers(1, 5)), rng)
            episode += 1
        replay.add(batch)
        for t in batch:
            model[cursor] = t.terrain
            cursor = (cursor + 1) % capacity
        np.testing.assert_array_equal(replay.terrain[: len(replay)], model[: len(replay)])
        live = np.unique(replay.terrain_slot[: len(replay)])
        assert replay.slots_touched <= capacity
        counts = np.bincount(replay.terrain_slot[: len(replay)], minlength=capacity + 1)
        np.testing.assert_array_equal(replay.slot_references[live], counts[live])
        batch_sample = replay.sample(16, 0.5)
        np.testing.assert_array_equal(batch_sample.terrain, model[batch_sample.indices])
    copy = PrioritizedReplay(capacity, (4, 3), 5, seed=1)
    copy.load_state_dict(replay.state_dict())
    np.testing.assert_array_equal(copy.terrain[:capacity], model)
    copy.add(_episode(episode, 3, rng))  # slots freed by the reload are reused, not leaked
    assert copy.slots_touched <= capacity


def test_three_transitions_per_episode_hold_a_third_of_the_grids() -> None:
    rng = np.random.default_rng(1)
    replay = PrioritizedReplay(300, (4, 3), 5, seed=0)
    for episode in range(1000):  # 10 times round the ring
        replay.add(_episode(episode, 3, rng))
    assert replay.slots_touched <= 300 // 3 + 1


def test_the_weight_normaliser_follows_an_overwritten_minimum() -> None:
    replay = PrioritizedReplay(4, (4, 3), 5, alpha=1.0, epsilon=1e-9, seed=2)
    replay.add(_episode(0, 4, np.random.default_rng(2)))
    replay.update_priorities(np.arange(4), np.array([0.5, 2.0, 3.0, 4.0]))
    replay.add(_episode(1, 1, np.random.default_rng(3)))  # row 0 (the minimum) at max, 4.0
    batch = replay.sample(64, beta=1.0)
    priorities = np.array([4.0, 2.0, 3.0, 4.0])
    np.testing.assert_allclose(batch.weights, (priorities / 2.0)[batch.indices] ** -1.0, rtol=1e-6)
