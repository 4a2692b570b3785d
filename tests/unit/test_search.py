"""The per-terrain searches of ``designrl bench search`` on made-up tables: they spend their
budget on distinct valid designs and pick the best they saw."""

from __future__ import annotations

from collections.abc import Callable

import numpy as np
import pytest

from designrl.apps.bench.search import random_search, tpe_search
from designrl.config.loading import load_config
from designrl.config.validation import validate
from designrl.errors import UsageError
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


def _structured_table(space: DesignSpace, seed: int) -> dict[str, float]:
    """A design's value: one random worth per (slot, module), summed, plus a little noise,
    the kind of structure a model-based search can learn and uniform draws cannot."""
    rng = np.random.default_rng(seed)
    worth = rng.normal(0.0, 1.0, size=(space.n_slots, space.n_modules))
    return {
        str(d): float(
            sum(worth[i, space.modules.index(m)] for i, m in enumerate(d.modules))
            + rng.normal(0.0, 0.1)
        )
        for d in space.valid_designs()
    }


def test_tpe_proposes_valid_designs_and_beats_random_search_on_structure() -> None:
    space = _space("wheel_leg_asymmetric")
    designs = [str(d) for d in space.valid_designs()]
    ranks_tpe, ranks_random = [], []
    for table_seed in range(3):
        seen = _structured_table(space, table_seed)
        ranked = sorted(seen, key=seen.__getitem__, reverse=True)
        run = tpe_search(space, _lookup(seen), [10, 100], seed=table_seed)
        assert set(run.best) == {10, 100}
        assert all(space.is_valid(space.parse(d)) for d in run.seen)
        assert len(run.seen) == 100  # the budget, spent on distinct designs
        assert all(seen[d] == v for d, v in run.seen.items())
        # The best of more distinct simulations is never worse than the best of fewer.
        assert seen[run.best[10]] <= seen[run.best[100]]
        ranks_tpe.append(ranked.index(run.best[100]))
        ranks_random.append(ranked.index(random_search(designs, seen, 100, table_seed)))
        assert tpe_search(space, _lookup(seen), [10, 100], seed=table_seed) == run
    assert np.mean(ranks_tpe) < np.mean(ranks_random), (ranks_tpe, ranks_random)
    # In batches (one per actor) it still spends exactly its budget on distinct designs.
    batched = tpe_search(space, _lookup(seen), [10, 100], seed=0, batch=4)
    assert len(batched.seen) == 100


def test_tpe_on_a_space_smaller_than_its_budget_tries_every_design() -> None:
    space = _space("symmetric")
    seen = _table(space, 2)
    best = tpe_search(space, _lookup(seen), [5, 50], seed=1).best
    assert best[50] == max(seen, key=seen.__getitem__)


def test_an_empty_budget_list_is_refused_in_one_line() -> None:
    with pytest.raises(UsageError, match=r"search\.budgets=\[\]: give at least one budget"):
        validate(load_config(["search.budgets=[]"]))


def test_the_joint_tpe_model_repeats_itself_less_than_one_model_per_slot() -> None:
    """Why ``search.tpe_multivariate`` is the default: per-slot models converge on one design
    and propose it again and again (each repeat replaced by a uniform draw)."""
    space = _space("wheel_leg_asymmetric")
    forced = {True: 0, False: 0}
    for table_seed in range(3):
        seen = _structured_table(space, table_seed)
        for joint in forced:
            run = tpe_search(space, _lookup(seen), [100], seed=table_seed, multivariate=joint)
            assert len(run.seen) == 100
            forced[joint] += run.forced
    assert forced[True] < forced[False], forced
