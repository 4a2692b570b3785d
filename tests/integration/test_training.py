"""The training loop with an in-process pool: exactly-once episodes, checkpoints, resume."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
import torch

from designrl.config.loading import load_config
from designrl.errors import UsageError
from designrl.rl.builder import make_trainer
from designrl.rl.checkpoint import load_checkpoint, save_checkpoint
from designrl.rl.episodes import EpisodeResult, LocalPool
from designrl.rl.trainer import Trainer
from designrl.select.selector import selector_from_checkpoint
from designrl.sim.factory import make_design_space

TINY = [
    "experiment=quick",
    "sim.control_steps=4",
    "sim.settle_steps=1",
    "logger=none",
    "train.learning_starts=4",
    "train.eval_interval=8",
    "train.eval_terrains=1",
    "train.checkpoint_interval=6",
    "dqn.batch_size=8",
]


class CrashingPool(LocalPool):
    """Dies (like a killed learner process) after a number of results."""

    def __init__(self, config, crash_after: int) -> None:  # type: ignore[no-untyped-def]
        super().__init__(config)
        self.left = crash_after

    def wait(self, timeout: float) -> list[EpisodeResult]:
        if self.left == 0:
            raise RuntimeError("learner process killed")
        self.left -= 1
        return super().wait(timeout)


def _trainer(tmp_path: Path, episodes: int, pool=None) -> Trainer:  # type: ignore[no-untyped-def]
    learning_starts = f"train.learning_starts={min(4, episodes)}"  # at most the episodes
    config = load_config([*TINY, f"train.episodes={episodes}", learning_starts])
    space = make_design_space(config)
    checkpoint = tmp_path / "run" / "checkpoint.pt"
    return make_trainer(config, space, pool or LocalPool(config), checkpoint)


def test_every_episode_enters_replay_exactly_once(tmp_path: Path) -> None:
    trainer = _trainer(tmp_path, 14)
    summary = trainer.run()
    assert summary.episodes == 14 == trainer.completed
    ids = trainer.replay.episode_id[: len(trainer.replay)]
    assert sorted(set(ids.tolist())) == list(range(14))
    assert np.bincount(ids).tolist() == [3] * 14  # N_max transitions per episode
    # Rewards sit on the last transition only; invalid designs get -10 and no simulation.
    last = trainer.replay.done[: len(trainer.replay)]
    assert np.all(trainer.replay.reward[: len(trainer.replay)][~last] == 0)
    assert summary.updates == 14 - 4 + 1
    assert summary.duplicates == 0
    assert trainer.last_eval and np.isfinite(trainer.last_eval["eval/greedy_distance"])
    assert trainer.checkpoint_path.is_file()


def test_a_result_delivered_twice_enters_replay_once(tmp_path: Path) -> None:
    trainer = _trainer(tmp_path, 3)
    trainer.run()
    before = len(trainer.replay)
    trainer._finish(1, 5.0, None)
    assert len(trainer.replay) == before and trainer.duplicates == 1


def test_a_killed_run_resumes_from_its_checkpoint_with_nothing_lost(tmp_path: Path) -> None:
    config = load_config([*TINY, "train.episodes=20"])
    crashed = _trainer(tmp_path, 20, CrashingPool(config, crash_after=9))
    with pytest.raises(RuntimeError, match="killed"):
        crashed.run()
    checkpoint = load_checkpoint(crashed.checkpoint_path)
    saved = int(checkpoint["counters"]["completed"])
    assert 6 <= saved < 20
    resumed = _trainer(tmp_path, 20)
    resumed.load(crashed.checkpoint_path)
    assert resumed.completed == saved
    assert len(resumed.replay) == int(checkpoint["replay"]["count"])
    np.testing.assert_array_equal(
        resumed.replay.tree.leaves()[: len(resumed.replay)],
        checkpoint["replay"]["priorities"].numpy(),
    )
    resumed.run()
    ids = resumed.replay.episode_id[: len(resumed.replay)]
    assert np.bincount(ids).tolist() == [3] * 20
    assert resumed.completed_ids == set(range(20))


def test_resume_refuses_another_design_space(tmp_path: Path) -> None:
    trainer = _trainer(tmp_path, 2)
    trainer.run()
    config = load_config([*TINY, "design_space=asymmetric"])
    other = make_trainer(config, make_design_space(config), LocalPool(config), tmp_path / "o.pt")
    with pytest.raises(UsageError, match="does not match"):
        other.load(trainer.checkpoint_path)


def test_checkpoints_refuse_pickled_code_and_truncation(tmp_path: Path) -> None:
    marker = tmp_path / "pwned"

    class Payload:
        def __reduce__(self):  # type: ignore[no-untyped-def]
            return (marker.write_text, ("ran",))

    evil = tmp_path / "evil.pt"
    torch.save({"format": "designrl/checkpoint/1", "x": Payload()}, evil)
    with pytest.raises(UsageError, match="refused"):
        load_checkpoint(evil)
    assert not marker.exists()
    good = tmp_path / "good.pt"
    save_checkpoint({"a": np.arange(3)}, good)
    assert load_checkpoint(good)["a"].tolist() == [0, 1, 2]
    truncated = tmp_path / "truncated.pt"
    truncated.write_bytes(good.read_bytes()[:100])
    with pytest.raises(UsageError, match="unreadable or truncated"):
        load_checkpoint(truncated)
    with pytest.raises(UsageError, match="no such file"):
        load_checkpoint(tmp_path / "missing.pt")
    assert sorted(p.name for p in tmp_path.iterdir()) == ["evil.pt", "good.pt", "truncated.pt"]


class ShufflingPool(LocalPool):
    """Claims several workers and answers a random share of the queue in a random order, as
    Ray actors finishing at their own pace do."""

    def __init__(self, config, workers: int, seed: int) -> None:  # type: ignore[no-untyped-def]
        super().__init__(config)
        self._workers = workers
        self._rng = np.random.default_rng(seed)

    @property
    def num_workers(self) -> int:
        return self._workers

    def wait(self, timeout: float) -> list[EpisodeResult]:
        if not self._queue:
            return []
        order = self._rng.permutation(len(self._queue))[: int(self._rng.integers(1, 4))]
        picked = [self._queue[i] for i in order]
        for request in picked:
            self._queue.remove(request)
        return [self._worker.run(request) for request in picked]


def _weights(trainer: Trainer) -> list[torch.Tensor]:
    return [p.detach().clone() for p in trainer.learner.online.parameters()]


def _shuffled_run(tmp_path: Path, deterministic: bool, seed: int) -> Trainer:
    config = load_config([*TINY, "train.episodes=24", f"train.deterministic={deterministic}"])
    trainer = make_trainer(
        config,
        make_design_space(config),
        ShufflingPool(config, workers=3, seed=seed),
        tmp_path / f"{deterministic}-{seed}" / "checkpoint.pt",
    )
    trainer.run()
    return trainer


def test_deterministic_training_ends_with_equal_weights_whatever_order_results_come_in(
    tmp_path: Path,
) -> None:
    first = _shuffled_run(tmp_path, deterministic=True, seed=1)
    second = _shuffled_run(tmp_path, deterministic=True, seed=2)
    assert first.completed == second.completed == 24
    for a, b in zip(_weights(first), _weights(second), strict=True):
        torch.testing.assert_close(a, b, rtol=0, atol=0)
    np.testing.assert_array_equal(first.replay.episode_id, second.replay.episode_id)
    np.testing.assert_array_equal(first.replay.action, second.replay.action)
    # The check can fail: taken in arrival order, the same two arrival orders part ways.
    third = _shuffled_run(tmp_path, deterministic=False, seed=1)
    fourth = _shuffled_run(tmp_path, deterministic=False, seed=2)
    assert any(
        not torch.equal(a, b) for a, b in zip(_weights(third), _weights(fourth), strict=True)
    )


def test_courses_are_generated_by_the_workers_once_each_and_never_by_the_learner(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    import designrl.rl.trainer as trainer_module

    def refuse(*_: object) -> None:
        raise AssertionError("the learner generated a course")

    monkeypatch.setattr(trainer_module, "generate_height_map", refuse)
    config = load_config([*TINY, "train.episodes=12", "train.eval_terrains=0"])
    pool = LocalPool(config)
    trainer = make_trainer(config, make_design_space(config), pool, tmp_path / "c.pt")
    trainer.run()
    assert trainer.completed == 12
    assert pool._worker.courses_generated == 12


def test_mirror_augmentation_adds_each_episode_on_its_mirrored_course(tmp_path: Path) -> None:
    config = load_config([*TINY, "train.episodes=8", "train.eval_terrains=0", "train.mirror=true"])
    pool = LocalPool(config)
    try:
        trainer = make_trainer(config, make_design_space(config), pool, tmp_path / "c.pt")
        trainer.run()
    finally:
        pool.close()
    space = make_design_space(config)
    replay = trainer.replay
    assert replay.count == 8 * space.n_slots * 2
    # Each episode's two grids are mirror images: the same heights, columns reversed.
    slots = sorted(set(replay.terrain_slot[: replay.count].tolist()))
    grids = [replay.terrain_grids[s] for s in slots]
    pairs = [(a, b) for a in grids for b in grids if np.array_equal(a[:, ::-1], b)]
    assert len(pairs) >= 8
    asymmetric = load_config(["design_space=asymmetric", "train.mirror=true"])
    with pytest.raises(UsageError, match=r"train\.mirror=true: design space .asymmetric."):
        make_trainer(
            asymmetric, make_design_space(asymmetric), LocalPool(asymmetric), tmp_path / "a.pt"
        )


def test_thompson_exploration_trains_an_ensemble(tmp_path: Path) -> None:
    config = load_config(
        [
            *TINY,
            "train.episodes=12",
            "train.eval_terrains=0",
            "dqn.heads=3",
            "dqn.exploration=thompson",
        ]
    )
    pool = LocalPool(config)
    try:
        trainer = make_trainer(config, make_design_space(config), pool, tmp_path / "c.pt")
        summary = trainer.run()
    finally:
        pool.close()
    assert summary.episodes == 12 and trainer.learner.online.heads == 3


def test_a_weight_averaged_run_hands_on_its_average(tmp_path: Path) -> None:
    """The checkpoint keeps the average beside the online network, a snapshot and select
    take the average, and a resume carries it on."""
    config = load_config(
        [
            *TINY,
            "train.episodes=12",
            "train.eval_terrains=0",
            "dqn.weight_average=0.9",
            "train.snapshots=[12]",
        ]
    )
    pool = CrashingPool(config, crash_after=9)
    checkpoint = tmp_path / "avg" / "checkpoint.pt"
    trainer = make_trainer(config, make_design_space(config), pool, checkpoint)
    with pytest.raises(RuntimeError, match="killed"):
        trainer.run()
    saved = load_checkpoint(checkpoint)
    assert set(saved["learner"]) >= {"online", "averaged"}
    resumed = make_trainer(config, make_design_space(config), LocalPool(config), checkpoint)
    resumed.load(checkpoint)
    assert resumed.learner.averaged is not None
    for name, value in saved["learner"]["averaged"].items():
        assert torch.equal(resumed.learner.averaged.state_dict()[name], value)
    resumed.run()
    final = load_checkpoint(checkpoint)
    averaged, online = final["learner"]["averaged"], final["learner"]["online"]
    assert any(not torch.equal(averaged[k], online[k]) for k in averaged)
    selected = selector_from_checkpoint(checkpoint).network.state_dict()
    assert all(torch.equal(selected[k], averaged[k]) for k in averaged)
    # The last episode's snapshot is taken after every update: the final average itself.
    snapshot = load_checkpoint(resumed.snapshot_path(12))["network"]
    assert all(torch.equal(snapshot[k], averaged[k]) for k in averaged)


def test_a_resume_drops_restored_metrics_the_store_already_holds(tmp_path: Path) -> None:
    """A process killed after its checkpoint but before (or while) writing the metrics the
    checkpoint also holds: the resumed run logs each of those steps once (real SQLite)."""
    from mlflow.tracking import MlflowClient

    from designrl.runtime.tracking import MlflowTracker

    logger = load_config([f"logger.tracking_uri=sqlite:///{tmp_path / 'mlflow.db'}"]).logger
    first = MlflowTracker.start(logger, "killed", {}, {})
    first.log_metrics({"train/x": 1.0, "train/y": 2.0}, step=5)
    rows = first.unlogged_metrics()  # what the checkpoint holds
    assert first.flush()  # ... and then the store took them, just before the kill
    resumed = MlflowTracker.start(logger, "killed", {}, {}, resume_run_id=first.run_id)
    resumed.restore_metrics([*rows, ["train/x", 3.0, 0, 10]])
    assert resumed.unlogged_metrics() == [["train/x", 3.0, 0, 10]]
    assert resumed.flush()
    client = MlflowClient(tracking_uri=logger.tracking_uri)
    assert sorted(m.step for m in client.get_metric_history(first.run_id, "train/x")) == [5, 10]
    assert [m.step for m in client.get_metric_history(first.run_id, "train/y")] == [5]
    resumed.finish("FINISHED")
