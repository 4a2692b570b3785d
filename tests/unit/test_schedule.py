"""The episode schedule: which episodes may be chosen and finished, in either order."""

from __future__ import annotations

import numpy as np
import pytest

from designrl.config.schema import TerrainConfig
from designrl.rl.schedule import Episode, EpisodeSchedule

GRID = np.zeros((2, 2), dtype=np.float32)


def _schedule(deterministic: bool, episodes: int = 4, capacity: int = 2) -> EpisodeSchedule:
    schedule = EpisodeSchedule(capacity, deterministic)
    for k in range(episodes):
        schedule.add(Episode(k, TerrainConfig(seed=k)))
    return schedule


def test_by_default_a_course_is_choosable_once_its_grid_is_in_and_finishes_on_arrival() -> None:
    schedule = _schedule(deterministic=False)
    assert schedule.choosable() == []
    assert schedule.take_grid(2, GRID, worker=1)
    assert not schedule.take_grid(2, GRID, worker=0)  # a second delivery is refused
    assert [e.episode_id for e in schedule.choosable()] == [2]
    assert schedule.choose(2, (0, 1, 0)).worker == 1
    assert schedule.take_grid(0, GRID, worker=0)
    schedule.choose(0, (0, 0, 0))
    assert schedule.out == 2
    assert schedule.arrive(2, 5.0, None) and not schedule.arrive(2, 5.0, None)
    assert not schedule.arrive(3, 1.0, None)  # never chosen: not out, so not arrived
    assert [e.episode_id for e in schedule.finishable()] == [2]  # no waiting for episode 0
    assert schedule.finish(2).reward == 5.0
    assert 2 not in schedule and len(schedule) == 3


def test_deterministic_order_chooses_in_id_order_within_capacity_and_finishes_in_order() -> None:
    schedule = _schedule(deterministic=True, episodes=5, capacity=2)
    schedule.take_grid(1, GRID, worker=0)
    # Episode 0 is due and not prepared: nothing may be chosen or finished before it.
    assert schedule.choosable() == [] and schedule.blocked()
    schedule.take_grid(0, GRID, worker=1)
    schedule.take_grid(2, GRID, worker=1)
    # Capacity 2: episodes 0 and 1 now, episode 2 only after a finish.
    assert [e.episode_id for e in schedule.choosable()] == [0, 1]
    schedule.choose(0, (0, 0, 0))
    schedule.choose(1, (0, 0, 0))
    assert schedule.choosable() == [] and not schedule.blocked()
    schedule.arrive(1, 2.0, None)
    assert schedule.finishable() == []  # episode 1 waits for episode 0
    schedule.arrive(0, 1.0, None)
    assert [e.episode_id for e in schedule.finishable()] == [0, 1]
    schedule.finish(0)
    assert [e.episode_id for e in schedule.choosable()] == [2]
    schedule.choose(2, (0, 0, 0))
    assert not schedule.blocked()  # capacity is full again: nothing is due
    schedule.finish(1)
    assert schedule.blocked()  # episode 3 is due now, and its grid is not in


def test_a_scheduled_episode_cannot_be_added_or_chosen_twice() -> None:
    schedule = _schedule(deterministic=False, episodes=1)
    with pytest.raises(ValueError, match="already scheduled"):
        schedule.add(Episode(0, TerrainConfig()))
    schedule.take_grid(0, GRID, worker=0)
    schedule.choose(0, (1, 1, 1))
    with pytest.raises(ValueError, match="already chosen"):
        schedule.choose(0, (1, 1, 1))
    assert not schedule.take_grid(0, GRID, worker=0)  # chosen: it needs no grid any more
