from __future__ import annotations

import numpy as np
import pytest
import torch

from designrl.config.schema import DQNConfig
from designrl.rl.learner import DQNLearner, LinearSchedule
from designrl.rl.network import QNetwork
from designrl.rl.policy import boltzmann_probabilities
from designrl.rl.replay import ReplaySample


def _network(config: DQNConfig, heads: int = 1) -> QNetwork:
    torch.manual_seed(0)
    return QNetwork(
        (50, 20),
        12,
        3,
        config.conv_channels,
        config.kernel_size,
        config.hidden_sizes,
        config.height_scale,
        heads,
    )


def test_the_network_gives_one_q_value_per_module() -> None:
    network = _network(DQNConfig())
    out = network(torch.zeros(7, 50, 20), torch.zeros(7, 12))
    assert out.shape == (7, 3)
    small = QNetwork((8, 4), 4, 2, (4,), 3, (16,))
    assert small(torch.rand(2, 8, 4), torch.rand(2, 4)).shape == (2, 2)
    with pytest.raises(ValueError, match="grid_shape"):
        QNetwork((8,), 4, 2)


def _batch(done: list[bool], reward: list[float]) -> ReplaySample:
    n = len(done)
    rng = np.random.default_rng(0)
    return ReplaySample(
        np.arange(n),
        np.ones(n, np.float32),
        rng.uniform(0, 0.1, (n, 50, 20)).astype(np.float32),
        np.eye(12, dtype=np.float32)[:n],
        np.array([0, 1, 2, 0][:n]),
        np.array(reward, np.float32),
        np.eye(12, dtype=np.float32)[1 : n + 1],
        np.array(done),
    )


def test_double_dqn_target_without_discount() -> None:
    config = DQNConfig(lr=1e-9, target_update_interval=1000)
    learner = DQNLearner(_network(config), config)
    with torch.no_grad():  # make the target network differ from the online one
        for p in learner.target.parameters():
            p.add_(0.05)
    batch = _batch([True, False, False, True], [3.0, 0.0, 0.0, -10.0])
    terrain, state = torch.as_tensor(batch.terrain), torch.as_tensor(batch.state)
    nxt = torch.as_tensor(batch.next_state)
    with torch.no_grad():
        q = learner.online(terrain, state).gather(1, torch.as_tensor(batch.action)[:, None])[:, 0]
        best = learner.online(terrain, nxt).argmax(1, keepdim=True)
        value = learner.target(terrain, nxt).gather(1, best)[:, 0]
    expected_target = torch.tensor([3.0, value[1], value[2], -10.0])
    _, errors = learner.update(batch)
    np.testing.assert_allclose(errors, (expected_target - q).abs().numpy(), rtol=1e-4, atol=1e-5)


def test_updates_fit_a_reward_and_sync_the_target() -> None:
    config = DQNConfig(lr=3e-3, target_update_interval=5)
    learner = DQNLearner(_network(config), config)
    batch = _batch([True, True, True, True], [4.0, 4.0, 4.0, 4.0])
    first, _ = learner.update(batch)
    for _ in range(150):
        stats, errors = learner.update(batch)
    assert stats.td_loss < first.td_loss / 10
    assert errors.max() < 0.5
    assert learner.updates == 151
    learner.update(batch)
    learner.update(batch)
    learner.update(batch)
    learner.update(batch)  # update 155: a sync
    for a, b in zip(learner.online.parameters(), learner.target.parameters(), strict=True):
        assert torch.equal(a, b)


def test_polyak_target_moves_a_fraction_toward_the_online_network() -> None:
    config = DQNConfig(polyak_tau=0.5, target_update_interval=0)
    learner = DQNLearner(_network(config), config)
    before = [p.clone() for p in learner.target.parameters()]
    learner.update(_batch([True], [1.0]))
    for old, new, online in zip(
        before, learner.target.parameters(), learner.online.parameters(), strict=True
    ):
        torch.testing.assert_close(new, 0.5 * old + 0.5 * online)


def test_the_weight_average_trails_the_online_weights_by_its_decay() -> None:
    config = DQNConfig(weight_average=0.9)
    learner = DQNLearner(_network(config), config)
    assert learner.averaged is not None and learner.trained is learner.averaged
    for average, online in zip(
        learner.averaged.parameters(), learner.online.parameters(), strict=True
    ):
        assert torch.equal(average, online)  # it starts from the initial weights
    batch = _batch([True, True], [2.0, 3.0])

    def step(decay: float) -> None:
        before = [p.clone() for p in learner.averaged.parameters()]  # type: ignore[union-attr]
        learner.update(batch)
        for old, new, online in zip(
            before,
            learner.averaged.parameters(),  # type: ignore[union-attr]
            learner.online.parameters(),
            strict=True,
        ):
            torch.testing.assert_close(new, decay * old + (1 - decay) * online)

    step(1 / 10)  # the first update: held at (1 + 0) / (10 + 0), not 0.9
    for _ in range(100):
        learner.update(batch)
    step(0.9)  # (1 + 101) / (10 + 101) > 0.9: the configured decay itself
    moved = any(
        not torch.equal(a, o)
        for a, o in zip(learner.averaged.parameters(), learner.online.parameters(), strict=True)
    )
    assert moved
    # A checkpoint keeps it; a learner loaded from it carries on from the same average.
    restored = DQNLearner(_network(config), config)
    restored.load_state_dict(learner.state_dict())
    for a, b in zip(
        restored.averaged.parameters(),  # type: ignore[union-attr]
        learner.averaged.parameters(),
        strict=True,
    ):
        assert torch.equal(a, b)


def test_without_a_weight_average_the_online_network_is_the_trained_one() -> None:
    config = DQNConfig()
    learner = DQNLearner(_network(config), config)
    assert learner.averaged is None and learner.trained is learner.online
    assert "averaged" not in learner.state_dict()


def test_schedules_and_boltzmann_exploration() -> None:
    schedule = LinearSchedule(10.0, 2.0, 100)
    assert [schedule.value(s) for s in (0, 50, 100, 500)] == [10.0, 6.0, 2.0, 2.0]
    q = np.array([1.0, 2.0, 4.0])
    p = boltzmann_probabilities(q, 1.0)
    assert p.sum() == pytest.approx(1.0) and p.argmax() == 2
    np.testing.assert_allclose(p, np.exp(q) / np.exp(q).sum())
    assert np.ptp(boltzmann_probabilities(q, 1e4)) < 1e-3
    assert boltzmann_probabilities(np.array([1e6, 0, 0]), 0.01)[0] == pytest.approx(1.0)
    with pytest.raises(ValueError):
        boltzmann_probabilities(q, 0.0)


def test_an_ensemble_network_answers_the_mean_of_its_heads() -> None:
    torch.manual_seed(0)
    network = QNetwork((8, 4), 4, 3, (4,), 3, (16,), heads=5)
    terrain, state = torch.rand(6, 8, 4), torch.rand(6, 4)
    heads = network.heads_from_features(network.terrain_features(terrain), state)
    assert heads.shape == (6, 5, 3)
    torch.testing.assert_close(network(terrain, state), heads.mean(dim=1))
    assert float(heads.detach().std(dim=1).mean()) > 0  # the heads start apart
    with pytest.raises(ValueError, match="heads"):
        QNetwork((8, 4), 4, 2, heads=0)


def test_a_pooled_network_sees_the_tallest_block_wherever_it_stands() -> None:
    """Moving a block by one cell of the last convolution (4 grid rows: two stride-2 layers)
    moves the flattened features but leaves each channel's maximum and mean over the grid."""
    torch.manual_seed(0)
    network = QNetwork((50, 20), 12, 3, (8, 16), 3, (32,), global_pool=True)
    plain = QNetwork((50, 20), 12, 3, (8, 16), 3, (32,))
    here, there = torch.zeros(1, 50, 20), torch.zeros(1, 50, 20)
    here[0, 12:16, 8:12] = 0.12
    there[0, 28:32, 8:12] = 0.12
    with torch.no_grad():
        a, b = network.terrain_features(here), network.terrain_features(there)
        flat = plain.terrain_features(here).shape[1]
    assert a.shape[1] == flat + 2 * 16  # each channel's maximum and mean
    assert not torch.allclose(a[:, :flat], b[:, :flat])
    torch.testing.assert_close(a[:, flat:], b[:, flat:])
    assert float(a[:, flat : flat + 16].max()) > 0  # the block reaches the pooled features
    config = DQNConfig(conv_channels=[8, 16], hidden_sizes=[32])
    assert DQNLearner(network, config).target.global_pool  # the target has the same layout


def test_each_head_gets_its_own_double_dqn_target() -> None:
    config = DQNConfig(lr=1e-9, target_update_interval=1000)
    learner = DQNLearner(_network(config, heads=3), config)
    assert learner.target.heads == 3
    with torch.no_grad():
        for p in learner.target.parameters():
            p.add_(0.05)
    batch = _batch([True, False, False, True], [3.0, 0.0, 0.0, -10.0])
    terrain, state = torch.as_tensor(batch.terrain), torch.as_tensor(batch.state)
    nxt = torch.as_tensor(batch.next_state)
    action = torch.as_tensor(batch.action)
    with torch.no_grad():
        online = learner.online.heads_from_features(learner.online.terrain_features(terrain), state)
        q = online[torch.arange(4), :, action]  # (batch, heads)
        online_next = learner.online.heads_from_features(
            learner.online.terrain_features(terrain), nxt
        )
        target_next = learner.target.heads_from_features(
            learner.target.terrain_features(terrain), nxt
        )
        value = target_next.gather(2, online_next.argmax(2, keepdim=True)).squeeze(2)
    reward = torch.as_tensor(batch.reward)[:, None]
    done = torch.as_tensor(batch.done)[:, None]
    expected = torch.where(done, reward.expand(-1, 3), value)
    _, errors = learner.update(batch)
    # A transition's priority is its |TD error| averaged over the heads.
    np.testing.assert_allclose(
        errors, (expected - q).abs().mean(dim=1).numpy(), rtol=1e-4, atol=1e-5
    )


def test_an_ensemble_learns_a_reward_with_every_head() -> None:
    config = DQNConfig(lr=3e-3, target_update_interval=5)
    learner = DQNLearner(_network(config, heads=4), config)
    batch = _batch([True, True, True, True], [4.0, 4.0, 4.0, 4.0])
    for _ in range(200):
        learner.update(batch)
    terrain, state = torch.as_tensor(batch.terrain), torch.as_tensor(batch.state)
    with torch.no_grad():
        heads = learner.online.heads_from_features(learner.online.terrain_features(terrain), state)
    taken = heads[torch.arange(4), :, torch.as_tensor(batch.action)]
    assert float((taken - 4.0).abs().max()) < 0.5


def test_thompson_rollouts_follow_their_head_greedily() -> None:
    from designrl.config.loading import load_config
    from designrl.rl.policy import roll_out_each
    from designrl.sim.factory import make_design_space

    space = make_design_space(load_config([]))
    torch.manual_seed(0)
    network = QNetwork((50, 20), space.state_size, space.n_modules, (4,), 3, (16,), heads=4)
    grids = np.random.default_rng(0).uniform(0, 0.1, (4, 50, 20)).astype(np.float32)
    heads = np.array([0, 1, 2, 3])
    rollout = roll_out_each(network, space, grids, None, np.random.default_rng(0), heads)
    features = network.terrain_features(torch.as_tensor(grids))
    for row, head in enumerate(heads):
        chosen: list[int] = []
        for _slot in range(space.n_slots):
            state = torch.as_tensor(space.encode(chosen)[None])
            with torch.no_grad():
                q = network.heads_from_features(features[row : row + 1], state)[0, head]
            chosen.append(int(q.argmax()))
        assert list(rollout.actions[row]) == chosen
    with pytest.raises(ValueError, match="heads"):
        roll_out_each(network, space, grids, None, None, np.array([0, 1, 2, 4]))


def test_thompson_needs_an_ensemble() -> None:
    from designrl.config.loading import load_config
    from designrl.errors import UsageError

    assert load_config(["dqn.exploration=thompson", "dqn.heads=3"]).dqn.heads == 3
    with pytest.raises(UsageError, match=r"dqn\.exploration=thompson: needs dqn\.heads >= 2"):
        load_config(["dqn.exploration=thompson", "dqn.heads=1"])


@pytest.mark.parametrize(
    ("loss", "expected", "tolerance"),
    # Three rewards of 0 and one of 10 on one (course, design): Huber with delta 1 settles
    # where 3 q = 1 (q = 1/3, near the median); squared error at their mean, 2.5.
    [("huber", 1 / 3, 0.15), ("squared", 2.5, 0.15)],
)
def test_the_terminal_loss_decides_what_a_noisy_reward_is_regressed_on(
    loss: str, expected: float, tolerance: float
) -> None:
    from designrl.config.loading import load_config

    config = load_config([f"dqn.terminal_loss={loss}", "dqn.lr=0.01"]).dqn
    learner = DQNLearner(_network(config), config)
    one = _batch([True], [0.0])
    batch = ReplaySample(
        np.arange(4),
        np.ones(4, np.float32),
        np.repeat(one.terrain, 4, axis=0),
        np.repeat(one.state, 4, axis=0),
        np.zeros(4, np.int64),
        np.array([0.0, 0.0, 0.0, 10.0], np.float32),
        np.repeat(one.next_state, 4, axis=0),
        np.ones(4, bool),
    )
    for _ in range(400):
        learner.update(batch)
    q = learner.q_values(batch.terrain[:1], batch.state[:1])[0, 0]
    assert abs(q - expected) < tolerance


def test_only_the_last_step_leaves_the_huber_loss() -> None:
    from designrl.config.loading import load_config

    config = load_config(["dqn.terminal_loss=squared", "dqn.lr=1e-9"]).dqn
    learner = DQNLearner(_network(config), config)
    # A terminal and a non-terminal step, both far beyond delta (1 m) from their targets.
    batch = _batch([True, False], [20.0, 20.0])
    _, errors = learner.update(batch)
    stats, again = learner.update(batch)  # lr 1e-9: the same errors, the loss they give
    np.testing.assert_allclose(again, errors, rtol=1e-4)
    terminal, other = (float(e) for e in errors)
    assert terminal > 5 and other > 5
    huber = other - 0.5  # delta (|e| - delta / 2) with delta 1
    assert stats.td_loss == pytest.approx((0.5 * terminal**2 + huber) / 2, rel=1e-3)
