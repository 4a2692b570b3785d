"""The supervised surrogate: its course features, checked by hand, and a fit that must find
a threshold rule a regression on the raw grid would not state."""

from __future__ import annotations

import numpy as np
import pytest

from designrl.config.schema import ObservationConfig
from designrl.select.surrogate import (
    BLOCK_HEIGHT,
    CourseSurrogate,
    course_features,
    design_features,
)

# The default grid: 50 x 20 cells over x -1..15 m, y -2..2 m; cells 0.32 x 0.2 m. The
# corridor |y| < 0.6 m is columns 7-12; segments of 1.6 m are 5 rows each, 10 of them.
VIEW = ObservationConfig()
CORRIDOR = slice(7, 13)


def test_a_block_in_the_corridor_shows_in_its_segment_and_one_outside_only_in_the_whole() -> None:
    grid = np.zeros((50, 20), dtype=np.float32)
    grid[12, 9] = 0.08  # x = 3.0 m: segment 2 (rows 10-14, 2.2-3.8 m), in the corridor
    grid[40, 1] = 0.14  # far to the side: the whole grid's maximum, not the corridor's
    f = course_features(grid, VIEW)
    assert len(f) == 6 + 3 * 10
    whole, corridor, segments = f[:3], f[3:6], f[6:].reshape(10, 3)
    assert whole[0] == pytest.approx(0.14)
    assert whole[2] == pytest.approx(2 / 1000)
    assert corridor[0] == pytest.approx(0.08)
    assert corridor[1] == pytest.approx(0.08 / (50 * 6))
    assert corridor[2] == pytest.approx(1 / 300)
    assert segments[2, 0] == pytest.approx(0.08)
    assert segments[2, 1] == pytest.approx(0.08 / 30)
    assert segments[2, 2] == pytest.approx(1 / 30)
    assert np.all(np.delete(segments, 2, axis=0) == 0)
    # A cell at or below the block height is floor, not a block.
    grid[12, 9] = BLOCK_HEIGHT
    assert course_features(grid, VIEW)[5] == 0


def test_features_follow_the_grid_extent_not_its_cell_count() -> None:
    coarse = ObservationConfig(shape=[25, 10])
    grid = np.zeros((25, 10), dtype=np.float32)
    grid[6, 4:6] = 0.05  # x = 3.16 m: segment 2; |y| = 0.2 m
    f = course_features(grid, coarse)
    assert len(f) == 6 + 3 * 10
    assert f[6:].reshape(10, 3)[2, 0] == pytest.approx(0.05)


def test_design_features_are_one_hot_per_slot() -> None:
    assert design_features("lwn", "lwn").tolist() == [1, 0, 0, 0, 1, 0, 0, 0, 1]
    assert design_features("hl", ("l", "w", "h", "n")).tolist() == [0, 0, 1, 0, 1, 0, 0, 0]


def _course(rng: np.random.Generator, height: float) -> np.ndarray:
    """A block of ``height`` somewhere in the corridor, and one of any height beside it."""
    grid = np.zeros((50, 20), dtype=np.float32)
    grid[rng.integers(5, 45), rng.integers(7, 13)] = height
    grid[rng.integers(5, 45), rng.choice([0, 1, 2, 17, 18, 19])] = rng.uniform(0, 0.15)
    return grid


def test_the_fit_finds_that_wheels_stop_at_a_step_in_the_corridor() -> None:
    """Wheels (``www``) drive 8 m unless a block in the corridor is taller than 6 cm, then
    2 m; legs (``lll``) always 5 m. Fit on 120 courses, the surrogate must rank a new
    course by its tallest corridor block, not by the tallest block anywhere."""
    rng = np.random.default_rng(0)
    heights = rng.uniform(0, 0.12, size=120)
    grids = [_course(rng, h) for h in heights]
    means = np.stack([np.where(heights > 0.06, 2.0, 8.0), np.full(120, 5.0)], axis=1)
    means += rng.normal(0, 0.2, size=means.shape)
    surrogate = CourseSurrogate.fit(grids, means, ["www", "lll"], "lwn", VIEW, seed=0)
    for height, best in ((0.02, "www"), (0.05, "www"), (0.08, "lll"), (0.11, "lll")):
        estimates = surrogate.estimates(_course(rng, height))
        assert max(estimates, key=estimates.__getitem__) == best, (height, estimates)
    # A tall block beside the corridor does not stop the wheels.
    beside = _course(rng, 0.02)
    beside[20, 0] = 0.14
    estimates = surrogate.estimates(beside)
    assert estimates["www"] > estimates["lll"]


def test_the_fit_refuses_a_table_of_the_wrong_shape() -> None:
    grids = [np.zeros((50, 20), dtype=np.float32)] * 3
    with pytest.raises(ValueError, match=r"means must be \(courses, designs\) = \(3, 2\)"):
        CourseSurrogate.fit(grids, np.zeros((3, 3)), ["www", "lll"], "lwn", VIEW, seed=0)


def test_the_network_surrogate_learns_a_course_dependent_order_and_answers_in_metres() -> None:
    """The Q-network's architecture regressed on the same kind of table: wheels 8 m on
    courses without a corridor block, 2 m with one 10 cm tall; legs 5 m on both."""
    from designrl.config.schema import DQNConfig
    from designrl.select.surrogate import NetworkSurrogate

    rng = np.random.default_rng(1)
    tall = rng.random(120) < 0.5
    grids = [_course(rng, 0.10 if t else 0.0) for t in tall]
    means = np.stack([np.where(tall, 2.0, 8.0), np.full(120, 5.0)], axis=1)
    surrogate = NetworkSurrogate.fit(grids, means, ["www", "lll"], "lwn", DQNConfig(), seed=0)
    flat, blocked = surrogate.estimates(_course(rng, 0.0)), surrogate.estimates(_course(rng, 0.1))
    assert flat["www"] > flat["lll"] and blocked["www"] < blocked["lll"]
    # In metres, near the table's values.
    assert flat["lll"] == pytest.approx(5.0, abs=1.0) and flat["www"] == pytest.approx(8.0, abs=1.5)
    with pytest.raises(ValueError, match=r"means must be \(courses >= 2, designs\)"):
        NetworkSurrogate.fit(grids[:1], means[:1], ["www", "lll"], "lwn", DQNConfig(), seed=0)
