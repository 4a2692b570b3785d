"""The per-terrain searches of ``designrl bench search`` on made-up tables: they spend their
budget on distinct valid designs and pick the best they saw."""

from __future__ import annotations

from collections.abc import Callable

import numpy as np

from designrl.apps.bench.search import random_search, tpe_search
from designrl.config.loading import load_config
from designrl.sim.design import DesignSpace


def _space(name: str) -> DesignSpace:
    return DesignSpace.from_config(load_config([f"design_space={name}"]).design_space)


def _table(space: DesignSpace, seed: int) -> dict[str, float]:
    rng = np.random.default_rng(seed)
    return {str(d): float(rng.normal(5.0, 2.0)) for d in space.valid_designs()}


def _lookup(table: dict[str, float]) -> Callable[[list[str]], list[float]]:
    return lambda designs: [table[d] for d in designs]


def test_random_search_with_the_whole_space_finds_the_best() -> None:
    space = _space("symmetric")
    seen = _table(space, 0)
    designs = list(seen)
    best = max(seen, key=seen.__getitem__)
    assert random_search(designs, seen, len(designs), 3) == best
    assert random_search(designs, seen, 10_000, 3) == best
    # A budget of one is one draw, and the draw depends on the seed only.
    assert random_search(designs, seen, 1, 3) == random_search(designs, seen, 1, 3)
    assert len({random_search(designs, seen, 1, s) for s in range(30)}) > 3


def test_tpe_proposes_valid_designs_and_improves_with_budget() -> None:
    space = _space("wheel_leg_asymmetric")
    seen = _table(space, 1)
    ranked = sorted(seen, key=seen.__getitem__, reverse=True)
    run = tpe_search(space, _lookup(seen), [10, 100, 300], seed=0)
    best = run.best
    assert 0 <= run.forced < 300
    assert set(best) == {10, 100, 300}
    assert all(space.is_valid(space.parse(d)) for d in best.values())
    # The best of more distinct simulations is never worse than the best of fewer.
    assert seen[best[10]] <= seen[best[100]] <= seen[best[300]]
    # 300 of 1296 designs: the best of them is in the top tenth on this random table.
    assert ranked.index(best[300]) < len(ranked) // 10
    assert tpe_search(space, _lookup(seen), [10, 100, 300], seed=0) == run  # deterministic
    assert len(run.seen) == 300 and all(seen[d] == v for d, v in run.seen.items())
    # In batches (one per actor) it still spends exactly its budget on distinct designs.
    batched = tpe_search(space, _lookup(seen), [10, 100, 300], seed=0, batch=4)
    assert len(batched.seen) == 300
    assert seen[batched.best[300]] >= sorted(seen.values())[-len(seen) // 10]


def test_tpe_on_a_space_smaller_than_its_budget_tries_every_design() -> None:
    space = _space("symmetric")
    seen = _table(space, 2)
    best = tpe_search(space, _lookup(seen), [5, 50], seed=1).best
    assert best[50] == max(seen, key=seen.__getitem__)
