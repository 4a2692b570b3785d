"""The simulation cache (a real SQLite file) and the paired bootstrap: plain Python."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from designrl.config.loading import load_config
from designrl.evaluate.measures import paired_bootstrap
from designrl.sim.cache import CacheKey, SimulationCache, simulator_key
from designrl.sim.design import sides_alike
from designrl.sim.simulator import SimulationResult, TrialResult


def _result(design: str, distances: list[float]) -> SimulationResult:
    return SimulationResult(
        design, tuple(TrialResult(d, "flipped" if d < 0.5 else None, 1) for d in distances)
    )


def test_a_stored_run_answers_itself_and_every_shorter_request(tmp_path: Path) -> None:
    key = CacheKey("sim", "course", "lwl", 7)
    with SimulationCache(tmp_path / "cache.sqlite") as cache:
        assert cache.get(key, 1) is None
        cache.put(key, _result("lwl", [3.0, 0.25, 5.0]))
        assert cache.get(key, 3) == _result("lwl", [3.0, 0.25, 5.0])
        assert cache.get(key, 2) == _result("lwl", [3.0, 0.25])
        assert cache.get(key, 4) is None  # more trials than stored: simulate
        assert (cache.hits, cache.misses) == (2, 2)
    # It is a file: a new connection finds the result.
    with SimulationCache(tmp_path / "cache.sqlite") as again:
        assert again.get(key, 3) == _result("lwl", [3.0, 0.25, 5.0])


def test_the_longest_run_is_kept(tmp_path: Path) -> None:
    key = CacheKey("sim", "course", "www", 1)
    with SimulationCache(tmp_path / "cache.sqlite") as cache:
        cache.put(key, _result("www", [1.0, 2.0, 3.0, 4.0]))
        cache.put(key, _result("www", [1.0, 2.0]))  # shorter: ignored
        assert cache.get(key, 4) == _result("www", [1.0, 2.0, 3.0, 4.0])
        cache.put(key, _result("www", [1.0, 2.0, 3.0, 4.0, 5.0]))
        assert cache.get(key, 5) == _result("www", [1.0, 2.0, 3.0, 4.0, 5.0])
        assert len(cache) == 1


def test_every_part_of_the_key_separates_results(tmp_path: Path) -> None:
    base = CacheKey("sim", "course", "lll", 1)
    others = [
        CacheKey("other-sim", "course", "lll", 1),
        CacheKey("sim", "other-course", "lll", 1),
        CacheKey("sim", "course", "llw", 1),
        CacheKey("sim", "course", "lll", 2),
    ]
    with SimulationCache(tmp_path / "cache.sqlite") as cache:
        cache.put(base, _result("lll", [2.0]))
        assert all(cache.get(k, 1) is None for k in others)


def test_the_simulator_key_follows_physics_and_controller_but_not_training() -> None:
    default = simulator_key(load_config([]))
    assert simulator_key(load_config(["train.episodes=500", "dqn.lr=0.01"])) == default
    assert simulator_key(load_config(["sim.control_steps=20"])) != default
    assert simulator_key(load_config(["controller.gait_frequency=1.5"])) != default


def test_paired_bootstrap_by_hand() -> None:
    rng = np.random.default_rng(0)
    mean, low, high = paired_bootstrap([0.1, 0.1, 0.1], 500, rng)
    assert (mean, low, high) == pytest.approx((0.1, 0.1, 0.1))
    mean, low, high = paired_bootstrap([-0.2, -0.1, -0.3, -0.2, -0.1, -0.25], 2000, rng)
    assert high < 0  # every course favours the first ranker: the interval excludes 0
    mean, low, high = paired_bootstrap([-0.5, 0.5, -0.4, 0.4, 0.0], 2000, rng)
    assert low < 0 < high  # a wash: a tie


@settings(max_examples=50, deadline=None)
@given(st.lists(st.floats(-1, 1, allow_nan=False), min_size=1, max_size=40), st.integers(0, 99))
def test_the_interval_holds_the_mean_and_lies_within_the_data(
    differences: list[float], seed: int
) -> None:
    mean, low, high = paired_bootstrap(differences, 300, np.random.default_rng(seed))
    assert min(differences) - 1e-9 <= low <= high <= max(differences) + 1e-9
    assert low - 1e-9 <= mean <= high + 1e-9 or len(set(differences)) > 1


def test_self_agreement_by_hand() -> None:
    from designrl.apps.bench.truth import self_agreement

    truth = [{"a": _result("a", [4.0, 0.0]), "b": _result("b", [3.0, 3.0])}]
    replica = [{"a": _result("a", [1.0, 4.0]), "b": _result("b", [2.0, 2.0])}]
    # One trial: the replica picks b (2 > 1), the truth's first trial says a (4) is best.
    one = self_agreement(truth, replica, 1)
    assert one["regret_top1"] == pytest.approx(0.25)
    # Two trials: the replica picks a (2.5 > 2), the truth says b (3 > 2): regret 1/3.
    two = self_agreement(truth, replica, 2)
    assert two["regret_top1"] == pytest.approx(1 / 3, abs=1e-4)
    assert two["overlap_top5"] == 2
    # Ranked by all its trials the replica picks a (2.5 > 2): the truth's first trial agrees
    # (regret 0), its two trials do not (regret 1/3, the self-regret at the full count).
    assert one["reachable_regret_top1"] == 0
    assert two["reachable_regret_top1"] == pytest.approx(two["regret_top1"])
    assert one["reachable_overlap_top5"] == 2


def test_only_spaces_whose_designs_can_be_lopsided_get_the_independent_sides_revision() -> None:
    # The mirrored spaces' keys are pinned elsewhere; here the rule that splits them off.
    def alike(overrides: list[str]) -> bool:
        config = load_config(overrides)
        return sides_alike(config.design_space.slots, config.robot.chassis.mounts)

    assert alike([])
    assert alike(["design_space=wheel_leg_symmetric"])
    assert not alike(["design_space=asymmetric"])
    # By geometry, not by name: a pair whose mounts are not mirror images can be lopsided.
    assert not alike(["robot.chassis.mounts.front_right.x=0.10"])
