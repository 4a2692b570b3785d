from __future__ import annotations

import numpy as np
import pytest
import torch

from designrl.config.loading import load_config
from designrl.rl.builder import make_q_network
from designrl.select.sampling import greedy_design, rank_by_estimate, sampling_tree, terminal_q
from designrl.sim.design import DesignSpace
from designrl.sim.factory import make_design_space


@pytest.fixture(scope="module")
def setup() -> tuple:  # type: ignore[type-arg]
    config = load_config(["dqn.heads=1"])  # the seeded shape below is of one head
    space = make_design_space(config)
    torch.manual_seed(3)
    network = make_q_network(config, space)
    with torch.no_grad():  # spread the Q-values so the tree has a shape worth testing
        network.head[-1].weight.mul_(20)
    grid = np.random.default_rng(0).uniform(0, 0.12, (50, 20)).astype(np.float32)
    return space, network, grid


def _exact_probabilities(space: DesignSpace, network, grid) -> dict:  # type: ignore[no-untyped-def]
    """P(design) = product over slots of softmax(Q(s_t))[a_t], by enumeration."""
    out = {}
    features = network.terrain_features(torch.as_tensor(grid[None]))
    for design in space.all_designs():
        actions = space.to_actions(design)
        p = 1.0
        for slot, action in enumerate(actions):
            state = torch.as_tensor(space.encode(list(actions[:slot]))[None])
            q = network.q_from_features(features, state)[0].detach().double()
            p *= float(torch.softmax(q, 0)[action])
        out[design] = p
    return out


def test_sampling_frequencies_follow_the_softmax(setup) -> None:  # type: ignore[no-untyped-def]
    space, network, grid = setup
    exact = _exact_probabilities(space, network, grid)
    assert sum(exact.values()) == pytest.approx(1.0)
    ranked, invalid = sampling_tree(
        network, space, grid, samples=40000, rng=np.random.default_rng(1)
    )
    counts = {r.design: r.count for r in ranked}
    assert sum(counts.values()) + invalid == 40000
    p_invalid = sum(p for d, p in exact.items() if not space.is_valid(d))
    assert invalid / 40000 == pytest.approx(p_invalid, abs=0.01)
    for design, p in exact.items():
        if space.is_valid(design):
            assert counts.get(design, 0) / 40000 == pytest.approx(p, abs=0.01), str(design)


def test_designs_are_ranked_by_terminal_q(setup) -> None:  # type: ignore[no-untyped-def]
    space, network, grid = setup
    ranked, _ = sampling_tree(network, space, grid, samples=100)
    scores = terminal_q(network, space, grid)
    estimates = [r.estimate for r in ranked]
    assert estimates == sorted(estimates, reverse=True)
    for r in ranked:
        assert r.estimate == pytest.approx(scores[r.design], abs=1e-5)
        assert space.is_valid(r.design) and r.count >= 1


def test_exhaustive_and_sampled_modes_agree(setup) -> None:  # type: ignore[no-untyped-def]
    space, network, grid = setup
    exhaustive = rank_by_estimate(network, space, grid)
    assert len(exhaustive) == 12
    sampled, _ = sampling_tree(network, space, grid, samples=100)
    position = {r.design: i for i, r in enumerate(exhaustive)}
    by_design = {r.design: r.estimate for r in exhaustive}
    for r in sampled:
        assert r.estimate == pytest.approx(by_design[r.design], abs=1e-5)
    order = [position[r.design] for r in sampled]
    assert order == sorted(order)


def test_greedy_follows_the_argmax(setup) -> None:  # type: ignore[no-untyped-def]
    space, network, grid = setup
    greedy = greedy_design(network, space, grid)
    ranked, _ = sampling_tree(network, space, grid, samples=5000, temperature=1e-3)
    assert ranked[0].design == greedy and ranked[0].count == 5000


def test_bad_sampling_arguments_are_refused(setup) -> None:  # type: ignore[no-untyped-def]
    space, network, grid = setup
    with pytest.raises(ValueError, match="samples=0"):
        sampling_tree(network, space, grid, samples=0)
    with pytest.raises(ValueError, match="temperature"):
        sampling_tree(network, space, grid, temperature=0)
