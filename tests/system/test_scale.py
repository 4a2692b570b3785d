"""A learner feeding more rollout actors than the machine has cores: a loopback Ray cluster
of two nodes with three CPUs each on a two-core machine, six actors. Every episode lands in
replay exactly once, with nothing lost or doubled while six actors answer out of order."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from designrl.rl.checkpoint import load_checkpoint
from tests.system.servers import HEAD_IP, ray_cluster

pytestmark = pytest.mark.slow

EPISODES = 90


@pytest.mark.long
def test_six_actors_on_an_oversubscribed_loopback_cluster_put_every_episode_in_replay_once(
    tmp_path: Path,
) -> None:
    with ray_cluster(head_cpus=3, worker_cpus=3) as cluster:
        result = subprocess.run(
            [
                sys.executable,
                "-m",
                "designrl",
                "train",
                "experiment=quick",
                "logger=none",
                f"train.episodes={EPISODES}",
                f"train.checkpoint_dir={tmp_path / 'checkpoints'}",
                f"ray.address={cluster.address}",
                f"ray.node_ip_address={HEAD_IP}",
                "ray.num_actors=6",
            ],
            cwd=tmp_path,
            env=cluster.env(),
            capture_output=True,
            text=True,
            timeout=900,
        )
    assert result.returncode == 0, result.stderr[-3000:]
    assert "Ray: cluster at" in result.stdout and "6 CPUs; 6 rollout actors" in result.stdout
    checkpoint = Path(result.stdout.split("checkpoint: ")[1].split()[0])
    state = load_checkpoint(checkpoint)
    ids = np.asarray(state["replay"]["episode_id"])
    assert np.bincount(ids).tolist() == [3] * EPISODES  # N_max transitions per episode, once
    assert sorted(np.asarray(state["completed_ids"]).tolist()) == list(range(EPISODES))
    assert state["pending"] == [] and int(state["counters"]["duplicates"]) == 0
