"""Faults injected into real runs: the tracking server going away mid-run, the training
process SIGKILLed or SIGTERMed mid-run, a Ray worker node stopped mid-run. Each run must finish (or
resume) with every metric step logged exactly once and every episode in replay once."""

from __future__ import annotations

import contextlib
import os
import signal
import subprocess
import sys
import time
from pathlib import Path
from typing import Any

import pytest

from tests.system.servers import (
    HEAD_IP,
    clean_env,
    free_port,
    ray_cluster,
    start_mlflow,
    stop_mlflow,
)

pytestmark = pytest.mark.slow

STEP_KEYS = ("train/episode_reward", "train/replay_size", "perf/evals_per_s")


def _train(
    cwd: Path, env: dict[str, str], *overrides: str, timeout: float = 900
) -> subprocess.Popen[str]:
    return subprocess.Popen(
        [sys.executable, "-m", "designrl", "train", "experiment=quick", *overrides],
        cwd=cwd,
        env=env,
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
        start_new_session=True,
    )


def _finish(process: subprocess.Popen[str], timeout: float = 900) -> tuple[str, str]:
    try:
        out, err = process.communicate(timeout=timeout)
    except subprocess.TimeoutExpired:
        os.killpg(process.pid, signal.SIGKILL)
        out, err = process.communicate()
    assert process.returncode == 0, out[-2000:] + err[-3000:]
    return out, err


def _steps(client: Any, run_id: str, key: str) -> list[int]:
    return sorted(m.step for m in client.get_metric_history(run_id, key))


def _wait_for_step(client: Any, experiment: str, step: int, timeout: float = 300) -> str:
    """The id of the (only) run once its ``train/episode_reward`` has reached ``step``."""
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        with contextlib.suppress(Exception):
            found = client.get_experiment_by_name(experiment)
            runs = client.search_runs([found.experiment_id]) if found else []
            for run in runs:
                if any(s >= step for s in _steps(client, run.info.run_id, STEP_KEYS[0])):
                    return str(run.info.run_id)
        time.sleep(1)
    raise TimeoutError(f"no run reached step {step}")


@pytest.mark.long
def test_a_tracking_server_that_goes_away_mid_run_loses_no_metric(tmp_path: Path) -> None:
    from mlflow.tracking import MlflowClient

    port = free_port()
    uri = f"http://127.0.0.1:{port}"
    server = start_mlflow(tmp_path / "server", port)
    work = tmp_path / "work"
    work.mkdir()
    training = _train(
        work,
        clean_env(),
        "train.episodes=150",
        "train.checkpoint_interval=10",
        "train.eval_interval=50",
        f"logger.tracking_uri={uri}",
    )
    try:
        client = MlflowClient(tracking_uri=uri)
        run_id = _wait_for_step(client, "designrl", 20)
        stop_mlflow(server)  # away for a while, mid-run
        time.sleep(12)
        server = start_mlflow(tmp_path / "server", port)
        _, err = _finish(training)
    finally:
        if training.poll() is None:
            os.killpg(training.pid, signal.SIGKILL)
        stop_mlflow(server)
    server = start_mlflow(tmp_path / "server", port)
    try:
        client = MlflowClient(tracking_uri=uri)
        assert "is not answering" in err and "is back" in err, err[-3000:]
        run = client.get_run(run_id)
        assert run.info.status == "FINISHED"
        for key in STEP_KEYS:
            assert _steps(client, run_id, key) == list(range(5, 151, 5)), key
        # One evaluation per 50 episodes, logged at the step its results came back.
        evals = _steps(client, run_id, "eval/greedy_distance")
        assert len(evals) == len(set(evals)) == 3 and evals[-1] == 150
        assert client.get_metric_history(run_id, "train/replay_size")[-1].value == 450
    finally:
        stop_mlflow(server)


def test_a_killed_training_process_resumes_with_nothing_lost_or_twice(tmp_path: Path) -> None:
    from mlflow.tracking import MlflowClient

    training = _train(tmp_path, clean_env(), "train.episodes=120", "train.checkpoint_interval=20")
    client = MlflowClient(tracking_uri=f"sqlite:///{tmp_path / 'mlflow.db'}")
    try:
        run_id = _wait_for_step(client, "designrl", 40)
    finally:
        os.killpg(training.pid, signal.SIGKILL)  # the learner and its embedded Ray runtime
        training.communicate()
    assert client.get_run(run_id).info.status == "RUNNING"  # nobody closed it: it was killed
    resumed = _train(tmp_path, clean_env(), "train.episodes=120", f"resume={run_id}")
    out, _ = _finish(resumed)
    assert f"MLflow run: {run_id}" in out
    run = client.get_run(run_id)
    assert run.info.status == "FINISHED"
    for key in STEP_KEYS:
        assert _steps(client, run_id, key) == list(range(5, 121, 5)), key
    # Every episode entered replay once: three transitions each, none twice.
    assert client.get_metric_history(run_id, "train/replay_size")[-1].value == 360


def test_sigterm_stops_training_with_a_final_checkpoint_and_the_run_resumes(
    tmp_path: Path,
) -> None:
    """A batch scheduler's preemption: SIGTERM to the whole process group. The run stops at
    the next result with a checkpoint and exit code 143 (not Ray's abort, 134), its MLflow
    run KILLED; resumed, it ends with every episode in replay once."""
    import re

    from mlflow.tracking import MlflowClient

    from designrl.rl.checkpoint import load_checkpoint

    overrides = ("train.episodes=150", "train.checkpoint_interval=20")
    training = _train(tmp_path, clean_env(), *overrides)
    client = MlflowClient(tracking_uri=f"sqlite:///{tmp_path / 'mlflow.db'}")
    try:
        run_id = _wait_for_step(client, "designrl", 20)
        os.killpg(training.pid, signal.SIGTERM)
        _, err = training.communicate(timeout=120)
    finally:
        if training.poll() is None:
            os.killpg(training.pid, signal.SIGKILL)
            training.communicate()
    assert training.returncode == 143, err[-3000:]
    last = err.strip().splitlines()[-1]
    stopped = re.fullmatch(
        r"designrl: stopped by SIGTERM after (\d+) episodes, checkpoint written; "
        r"continue with: designrl train resume=(\S+)",
        last,
    )
    assert stopped, last
    episodes, checkpoint = int(stopped[1]), Path(stopped[2])
    assert 20 <= episodes < 150
    assert load_checkpoint(checkpoint)["counters"]["completed"] == episodes
    assert client.get_run(run_id).info.status == "KILLED"
    # The last metrics went to the store with the final checkpoint.
    assert client.get_metric_history(run_id, "train/replay_size")[-1].step == episodes
    resumed = _train(tmp_path, clean_env(), *overrides, f"resume={checkpoint}")
    _finish(resumed)
    assert client.get_run(run_id).info.status == "FINISHED"
    assert client.get_metric_history(run_id, "train/replay_size")[-1].value == 450


@pytest.mark.long
def test_a_worker_node_stopped_mid_run_moves_its_actor_to_the_head(tmp_path: Path) -> None:
    from mlflow.tracking import MlflowClient

    with ray_cluster(head_cpus=2, worker_cpus=1) as cluster:
        training = _train(
            tmp_path,
            cluster.env(),
            "train.episodes=150",
            "train.checkpoint_interval=30",
            f"ray.address={cluster.address}",
            f"ray.node_ip_address={HEAD_IP}",
            "ray.num_actors=2",
        )
        client = MlflowClient(tracking_uri=f"sqlite:///{tmp_path / 'mlflow.db'}")
        try:
            run_id = _wait_for_step(client, "designrl", 30)
            before = client.get_run(run_id).data.tags["ray.actor_nodes"].split(",")
            cluster.stop_worker()
            out, _ = _finish(training)
        finally:
            if training.poll() is None:
                os.killpg(training.pid, signal.SIGKILL)
    run = client.get_run(run_id)
    assert len(before) == 2  # one actor on each node before the worker went
    assert run.info.status == "FINISHED"
    assert client.get_metric_history(run_id, "train/replay_size")[-1].value == 450
    restarts = client.get_metric_history(run_id, "perf/actor_restarts")
    assert restarts[-1].value >= 1, out


def test_a_blown_up_simulation_never_puts_nan_into_replay_the_network_or_mlflow(
    tmp_path: Path,
) -> None:
    import numpy as np
    import torch
    from mlflow.tracking import MlflowClient

    from designrl.rl.checkpoint import load_checkpoint

    # Stiff position control with one physics step per control step: trials fly off,
    # flip and launch (tests/test_sim.py shows the same setting on its own).
    unstable = ["sim.position_gain=100", "sim.velocity_gain=0", "sim.physics_substeps=1"]
    out, _ = _finish(_train(tmp_path, clean_env(), "train.episodes=30", *unstable))
    run_id = out.split("MLflow run: ")[1].split()[0]
    client = MlflowClient(tracking_uri=f"sqlite:///{tmp_path / 'mlflow.db'}")
    run = client.get_run(run_id)
    assert run.info.status == "FINISHED"
    failures = client.get_metric_history(run_id, "train/trial_failures")
    assert sum(m.value for m in failures) > 0  # the setting really failed trials
    for key in run.data.metrics:
        assert all(np.isfinite(m.value) for m in client.get_metric_history(run_id, key)), key
    checkpoint = out.split("checkpoint: ")[1].split()[0]
    state = load_checkpoint(Path(checkpoint))
    rewards = torch.as_tensor(state["replay"]["reward"])
    assert torch.isfinite(rewards).all() and len(rewards) == 90
    for network in ("online", "target"):
        for name, tensor in state["learner"][network].items():
            assert torch.isfinite(tensor).all(), (network, name)


@pytest.mark.long
def test_a_short_soak_kills_actors_and_loses_no_episode(tmp_path: Path) -> None:
    import json

    result = subprocess.run(
        [sys.executable, "-m", "designrl", "bench", "soak", "soak.minutes=0.6",
         "soak.kill_interval_s=10", "soak.sample_interval_s=2", "logger=none"],
        cwd=tmp_path, capture_output=True, text=True, env=clean_env(), timeout=600,
    )  # fmt: skip
    assert result.returncode == 0, result.stderr[-3000:]
    figures = json.loads(result.stdout)
    assert figures["actor_kills"] >= 2
    assert figures["actor_restarts"] == figures["actor_kills"]
    assert figures["episodes_submitted"] > 20
    assert figures["episodes_lost"] == 0 and figures["episodes_duplicated"] == 0
    assert figures["episodes_in_replay"] == figures["episodes_submitted"]
    assert figures["replay_transitions_per_episode_ok"]
    assert figures["memory_samples"] >= 5 and figures["memory_growth"]["learner_mb"] is not None


def _tag(client: Any, experiment: str, key: str, timeout: float = 300) -> tuple[str, str]:
    """(run id, value) once the experiment's run has tag ``key``."""
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        with contextlib.suppress(Exception):
            found = client.get_experiment_by_name(experiment)
            for run in client.search_runs([found.experiment_id]) if found else []:
                if key in run.data.tags:
                    return str(run.info.run_id), str(run.data.tags[key])
        time.sleep(0.5)
    raise TimeoutError(f"no run got tag {key}")


def test_a_killed_actor_mid_run_is_restarted_and_its_episode_run_again(tmp_path: Path) -> None:
    from mlflow.tracking import MlflowClient

    from tests.system.servers import is_loopback, listening_addresses, process_tree

    training = _train(tmp_path, clean_env(), "train.episodes=120")
    client = MlflowClient(tracking_uri=f"sqlite:///{tmp_path / 'mlflow.db'}")
    try:
        run_id, pids = _tag(client, "designrl", "ray.actor_pids")
        # The embedded Ray runtime (GCS, raylet, agents, workers) listens on loopback only.
        listening = listening_addresses(process_tree(training.pid))
        assert listening and all(is_loopback(host) for host, _ in listening), listening
        _wait_for_step(client, "designrl", 20)
        os.kill(int(pids.split(",")[0]), signal.SIGKILL)
        _finish(training)
    finally:
        if training.poll() is None:
            os.killpg(training.pid, signal.SIGKILL)
    run = client.get_run(run_id)
    assert run.info.status == "FINISHED"
    assert run.data.metrics["perf/actor_restarts"] >= 1
    assert run.data.metrics["perf/resubmitted"] >= 1  # the evaluations it held ran again
    # Every episode entered replay once: 120 episodes x 3 transitions.
    assert client.get_metric_history(run_id, "train/replay_size")[-1].value == 360
    for key in STEP_KEYS:
        assert _steps(client, run_id, key) == list(range(5, 121, 5)), key


def test_a_killed_bench_curve_resumes_its_run_and_keeps_every_snapshot(tmp_path: Path) -> None:
    """Hours of curve training are not lost to one kill: the second ``bench curve`` resumes
    the stopped run from its checkpoint instead of training it again."""
    import json

    from designrl.rl.checkpoint import load_checkpoint

    overrides = [
        "experiment=quick",
        "logger=none",
        "evaluation=small",
        "evaluation.classes=[high]",
        "evaluation.train_terrains=0",
        "train.calibration_terrains=0",
        "train.checkpoint_interval=20",
        "curve.seeds=[3]",
        "curve.episodes=[60,120]",
        "curve.run=[default]",
        "ray.num_actors=2",
    ]
    command = [sys.executable, "-m", "designrl", "bench", "curve", *overrides]
    folder = tmp_path / "curves" / "default" / "seed3"
    first = subprocess.Popen(
        command,
        cwd=tmp_path,
        env=clean_env(),
        text=True,
        start_new_session=True,
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
    )
    try:
        deadline = time.monotonic() + 300
        saved = 0
        while saved < 40 and time.monotonic() < deadline and first.poll() is None:
            time.sleep(0.5)
            for path in folder.glob("*/checkpoint.pt"):
                with contextlib.suppress(Exception):  # a file being renamed into place
                    saved = int(load_checkpoint(path)["counters"]["completed"])
    finally:
        os.killpg(first.pid, signal.SIGKILL)
        first.communicate()
    assert 40 <= saved < 120, "the run was not caught part-way"
    second = subprocess.run(
        command, cwd=tmp_path, env=clean_env(), text=True, capture_output=True, timeout=900
    )
    assert second.returncode == 0, second.stderr[-3000:]
    assert "default seed 3: resuming" in second.stderr
    figures = json.loads((tmp_path / "curves" / "curve.json").read_text())
    assert [(r["variant"], r["resumed"]) for r in figures["runs"]] == [("default", True)]
    (run,) = folder.glob("*/checkpoint.pt")  # logger=none: the run goes on in its folder
    assert int(load_checkpoint(run)["counters"]["completed"]) == 120
    assert sorted(p.name for p in folder.rglob("snapshot_*.pt")) == [
        "snapshot_000060.pt",
        "snapshot_000120.pt",
    ]
