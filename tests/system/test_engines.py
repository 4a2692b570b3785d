"""The scale-out paths against the real engines: the ``quick`` experiment on a two-node Ray
cluster started with ``ray start``, and tracked by a real ``mlflow server``."""

from __future__ import annotations

import subprocess
import time
from pathlib import Path

import pytest

from tests.system.servers import (
    HEAD_IP,
    is_loopback,
    listening_addresses,
    mlflow_server,
    process_tree,
    run_designrl,
)
from tests.system.servers import ray_cluster as start_ray_cluster

pytestmark = pytest.mark.slow


def _train(cwd: Path, env: dict[str, str], *overrides: str) -> subprocess.CompletedProcess[str]:
    return run_designrl(cwd, "train", "experiment=quick", *overrides, env=env)


def _alive(pid: int) -> bool:
    """Alive and not a zombie, after a grace period for the last ones to exit."""
    for _ in range(20):
        try:
            state = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()[0]
        except OSError:
            return False
        if state == "Z":
            return False
        time.sleep(0.5)
    return True


def _run_id(result: subprocess.CompletedProcess[str]) -> str:
    assert result.returncode == 0, result.stdout[-2000:] + result.stderr[-3000:]
    return result.stdout.split("MLflow run: ")[1].split()[0]


def test_rollout_actors_run_on_both_nodes_of_a_real_two_node_cluster(tmp_path: Path) -> None:
    with start_ray_cluster() as cluster:
        result = _train(
            tmp_path,
            cluster.env(),
            "train.episodes=30",
            f"ray.address={cluster.address}",
            f"ray.node_ip_address={HEAD_IP}",
        )
        run_id = _run_id(result)
        nodes = process_tree(cluster.head.pid) | process_tree(cluster.worker.pid)
        assert len(nodes) > 4  # each node: its `ray start`, GCS or raylet, agents
    # Both nodes were stopped with the test, every process of theirs.
    assert not [pid for pid in nodes if _alive(pid)]
    from mlflow.tracking import MlflowClient

    run = MlflowClient(f"sqlite:///{tmp_path / 'mlflow.db'}").get_run(run_id)
    assert run.info.status == "FINISHED"
    assert run.data.tags["ray.address"] == cluster.address
    # One actor per cluster CPU: the head's and the worker's, so one on each node.
    assert len(run.data.tags["ray.actor_nodes"].split(",")) == 2
    assert len(run.data.tags["ray.actor_pids"].split(",")) == 2
    assert int(run.data.metrics["train/replay_size"]) == 90


def test_a_run_tracked_by_a_real_mlflow_server_reads_back(tmp_path: Path) -> None:
    from mlflow.tracking import MlflowClient

    from tests.system.servers import clean_env

    with mlflow_server(tmp_path / "server") as server:
        listening = listening_addresses(process_tree(server.process.pid))
        assert listening and all(is_loopback(host) for host, _ in listening), listening
        work = tmp_path / "work"
        work.mkdir()
        result = _train(
            work,
            clean_env(),
            "train.episodes=30",
            f"logger.tracking_uri={server.uri}",
        )
        run_id = _run_id(result)
        client = MlflowClient(tracking_uri=server.uri)
        run = client.get_run(run_id)
        assert run.info.status == "FINISHED"
        assert run.data.params["train.episodes"] == "30"
        assert run.data.params["logger.tracking_uri"] == server.uri
        steps = [m.step for m in client.get_metric_history(run_id, "train/episode_reward")]
        assert steps == list(range(5, 31, 5))
        assert client.get_metric_history(run_id, "eval/greedy_distance")
        # the config, the checkpoints, and the samples the uncertainty was fitted on
        listed = {a.path for a in client.list_artifacts(run_id)}
        assert listed == {"config.yaml", "checkpoints", "calibration"}
        kept = [a.path for a in client.list_artifacts(run_id, "calibration")]
        assert kept == ["calibration/checkpoint.calibration.json"]
        models = client.search_logged_models(experiment_ids=[run.info.experiment_id])
        assert [m.name for m in models if m.source_run_id == run_id] == ["q_network"]
        downloaded = Path(client.download_artifacts(run_id, "config.yaml", str(tmp_path)))
        assert "experiment_name: quick" in downloaded.read_text()
        checkpoint = Path(
            client.download_artifacts(run_id, "checkpoints/checkpoint.pt", str(tmp_path))
        )
        assert checkpoint.stat().st_size > 10_000
    # Artifacts went through the server into its own artifact folder, not the client's.
    assert list((tmp_path / "server" / "artifacts").rglob("checkpoint.pt"))
    assert not (work / "mlruns").exists() and not (work / "mlflow.db").exists()
