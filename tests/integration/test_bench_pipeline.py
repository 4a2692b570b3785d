"""``designrl bench pipeline`` end to end at a small size: real Ray actors (it starts and
stops its own runtimes), real PyBullet, a fresh training process for the start-up figure."""

from __future__ import annotations

import pytest

from designrl.config.loading import load_config

pytest.importorskip("ray")


@pytest.mark.long
def test_bench_pipeline_measures_training_against_the_limit_of_the_same_episodes() -> None:
    from designrl.apps.bench.pipeline import TARGETS, bench_pipeline
    from designrl.runtime.ray_pool import disconnect

    config = load_config(["experiment=quick", "sim.control_steps=20", "logger=none", "trials=2"])
    try:
        figures = bench_pipeline(config, evals_per_actor=8)
    finally:
        disconnect()
    assert figures["episodes_per_run"] == 16 and figures["trials_per_episode"] == 2
    # The limit comes from the trials of the very episodes trained, on both actors.
    assert figures["limit_evals_per_s"] == pytest.approx(2 / (2 * figures["trial_s"]), rel=0.01)
    assert 0 < figures["train_vs_limit"] <= 1.05 and 0 < figures["evaluate_vs_limit"] <= 1.05
    assert 0 < figures["actor_utilization"] <= 1 and 0 < figures["actor_utilization_1_actor"] <= 1
    assert figures["evals_per_s_2_actors_deterministic"] > 0
    cores = figures["cores_2_actor_run"]
    assert cores["actors"] > cores["ray"] and 0 < sum(cores.values()) < 2.5
    start_up = figures["start_up"]
    assert [line for _, line in start_up["stages_s"]][-1].startswith("first episode")
    assert 0 < start_up["first_episode_s"] == start_up["stages_s"][-1][0]
    over = figures["oversubscribed"]
    assert over["actors"] > over["cores"] and over["episodes_in_replay_once"] is True
    learner = figures["learner"]
    assert learner["episodes_per_s"] > 10 and learner["actors_per_learner"] > 0
    assert any(key.startswith("with_") for key in learner)
    missed = {name for name, target in TARGETS.items() if figures[name] < target}
    assert missed <= set(figures["missed"])
