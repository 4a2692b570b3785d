"""The physics must make selection worth doing (issue: simulation core, item 7).

Fixed seeds, real PyBullet, every valid design: wheels win on flat and low ground, designs
with legs on at least two port pairs win on high ground, and the winner changes at least
twice as the tallest block grows from flat to high. Two worker processes share the load.
"""

from __future__ import annotations

import itertools
from concurrent.futures import ProcessPoolExecutor
from dataclasses import replace

import numpy as np
import pytest

from designrl.config.loading import load_config
from designrl.sim.factory import make_design_space, make_simulator
from designrl.sim.terrain import generate_height_map

SEEDS = (0, 1, 2)
TRIALS = 3
SWEEP = (0.0, 0.025, 0.05, 0.075, 0.1, 0.125, 0.15)

_worker = {}


def _init(overrides: tuple[str, ...]) -> None:
    config = load_config(list(overrides))
    space = make_design_space(config)
    _worker.update(config=config, space=space, simulator=make_simulator(config, space))


def _mean_distances(job: tuple[str, float | None, int]) -> dict[str, float]:
    """Mean distance of every valid design on one course (a preset, or a fixed block height)."""
    preset, height, seed = job
    config, space, simulator = _worker["config"], _worker["space"], _worker["simulator"]
    terrain = replace(load_config([f"terrain={preset}"]).terrain, seed=seed)
    if height is not None:
        terrain = replace(terrain, max_block_height=[height, height])
    height_map = generate_height_map(terrain)
    return {
        str(d): simulator.simulate(d, height_map, TRIALS, config.seed).mean
        for d in space.valid_designs()
    }


def average(
    pool: ProcessPoolExecutor, jobs: list[tuple[str, float | None, int]]
) -> dict[str, float]:
    results = list(pool.map(_mean_distances, jobs))
    return {d: float(np.mean([r[d] for r in results])) for d in results[0]}


def legged_pairs(design: str) -> int:
    return design.count("l")


@pytest.fixture(scope="module")
def pool() -> ProcessPoolExecutor:
    with ProcessPoolExecutor(2, initializer=_init, initargs=((),)) as executor:
        yield executor


@pytest.mark.slow
@pytest.mark.parametrize("preset", ["flat", "low"])
def test_wheels_win_on_flat_and_low_ground(pool: ProcessPoolExecutor, preset: str) -> None:
    means = average(pool, [(preset, None, s) for s in SEEDS])
    best = max(means, key=means.__getitem__)
    print(preset, sorted(means.items(), key=lambda kv: -kv[1]))
    assert "w" in best
    assert means[best] > means["lll"] + 1.0


@pytest.mark.slow
def test_legs_win_on_high_ground(pool: ProcessPoolExecutor) -> None:
    means = average(pool, [("high", None, s) for s in SEEDS])
    best = max(means, key=means.__getitem__)
    print("high", sorted(means.items(), key=lambda kv: -kv[1]))
    assert legged_pairs(best) >= 2
    assert means[best] > means["www"] + 1.0


@pytest.mark.long
@pytest.mark.slow
def test_the_best_design_changes_at_least_twice_from_flat_to_high(
    pool: ProcessPoolExecutor,
) -> None:
    winners, flat = [], {}
    for height in SWEEP:
        means = average(pool, [("random", height, s) for s in SEEDS])
        flat = flat or means
        winners.append(max(means, key=means.__getitem__))
        print(f"max block height {height:.3f} m: best {winners[-1]} {means[winners[-1]]:.2f} m")
    changes = sum(a != b for a, b in itertools.pairwise(winners))
    assert changes >= 2, winners
    # The changes follow the terrain, not noise. On flat ground every wheeled design runs
    # at the wheels' rated speed, so they tie within a few centimetres (which of them wins
    # is noise): the pure-wheel design is within 2 % of the best and legs alone far
    # behind. At the top, mostly legs.
    best_flat = flat[winners[0]]
    assert legged_pairs(winners[0]) <= 1
    assert flat["www"] >= 0.98 * best_flat and flat["lll"] < 0.9 * best_flat, flat
    assert legged_pairs(winners[-1]) >= 2


def _spearman(a: list[float], b: list[float]) -> float:
    rank_a = np.argsort(np.argsort(a))
    rank_b = np.argsort(np.argsort(b))
    return float(np.corrcoef(rank_a, rank_b)[0, 1])


@pytest.mark.long
@pytest.mark.slow
def test_the_coarse_default_physics_ranks_designs_like_the_authors_fine_physics() -> None:
    """The default steps physics at 1/120 s with 10 solver iterations; the authors used
    1/240 s and 50 (``sim=fine``). Averaged over the same three courses per preset, the two
    rank the designs alike, agree on what wins, and the fine physics shows the same trend."""
    presets = ("low", "mid", "high")
    jobs = [(preset, None, s) for preset in presets for s in SEEDS]
    with ProcessPoolExecutor(2, initializer=_init, initargs=(("sim=fine",),)) as fine_pool:
        fine_runs = list(fine_pool.map(_mean_distances, jobs))
    with ProcessPoolExecutor(2, initializer=_init, initargs=((),)) as coarse_pool:
        coarse_runs = list(coarse_pool.map(_mean_distances, jobs))
    n = len(SEEDS)
    for p, preset in enumerate(presets):
        fine = {
            d: float(np.mean([r[d] for r in fine_runs[p * n : (p + 1) * n]])) for d in fine_runs[0]
        }
        coarse = {
            d: float(np.mean([r[d] for r in coarse_runs[p * n : (p + 1) * n]]))
            for d in coarse_runs[0]
        }
        designs = sorted(fine)
        rho = _spearman([fine[d] for d in designs], [coarse[d] for d in designs])
        best_coarse = max(coarse, key=coarse.__getitem__)
        best_fine = max(fine, key=fine.__getitem__)
        top3_fine = sorted(fine, key=fine.__getitem__, reverse=True)[:3]
        print(f"{preset}: spearman {rho:.2f}, coarse best {best_coarse}, fine top 3 {top3_fine}")
        assert rho >= 0.75
        assert best_coarse in top3_fine
        if preset == "low":  # the trend of item 7 under the authors' physics too
            assert "w" in best_fine and fine[best_fine] > fine["lll"] + 1.0
        if preset == "high":
            assert legged_pairs(best_fine) >= 2 and fine[best_fine] > fine["www"] + 1.0
