"""``launchers/``: the cluster launcher's YAML against Ray's own schema, the shell launchers'
argument handling, and the SLURM batch script run for real on this machine, with
``scontrol`` and ``srun`` replaced by stand-ins that run each step here (two "nodes" on
the loopback addresses 127.0.0.2 and 127.0.0.3)."""

from __future__ import annotations

import contextlib
import os
import shutil
import signal
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import pytest
import yaml

from tests.system.servers import clean_env, free_port

LAUNCHERS = Path(__file__).resolve().parents[2] / "launchers"
VENV = Path(sys.executable).parent.parent


def test_the_cluster_yaml_is_valid_for_rays_cluster_launcher() -> None:
    from ray.autoscaler._private.util import prepare_config, validate_config

    config = yaml.safe_load((LAUNCHERS / "cluster.yaml").read_text())
    assert config["provider"]["type"] == "local"
    validate_config(prepare_config(config))
    commands = " ".join(config["head_start_ray_commands"])
    assert "--dashboard-host=127.0.0.1" in commands and "ray stop" not in commands


def test_every_launcher_the_readme_names_exists_and_parses() -> None:
    readme = (LAUNCHERS / "README.md").read_text()
    for name in ("local.sh", "ray_address.sh", "cluster.yaml", "slurm.sbatch"):
        assert f"`{name}`" in readme
    for script in ("local.sh", "ray_address.sh", "slurm.sbatch"):
        assert subprocess.run(["bash", "-n", str(LAUNCHERS / script)]).returncode == 0


def test_the_local_launcher_passes_overrides_through(tmp_path: Path) -> None:
    result = subprocess.run(
        ["bash", str(LAUNCHERS / "local.sh"), "dqn.lrr=1"],
        cwd=tmp_path,
        capture_output=True,
        text=True,
        env=clean_env(DESIGNRL=str(VENV / "bin" / "designrl")),
        timeout=120,
    )
    assert result.returncode == 2
    assert "Key 'lrr' not in 'DQNConfig'" in result.stderr


def test_the_ray_address_launcher_needs_an_address(tmp_path: Path) -> None:
    result = subprocess.run(
        ["bash", str(LAUNCHERS / "ray_address.sh")],
        cwd=tmp_path,
        capture_output=True,
        text=True,
        env=clean_env(),
        timeout=60,
    )
    assert result.returncode != 0 and "set RAY_ADDRESS=host:port" in result.stderr


SCONTROL = """#!/usr/bin/env bash
# scontrol show hostnames LIST: the stand-in allocation's two nodes.
[ "$1 $2" = "show hostnames" ] && printf 'node1\\nnode2\\n'
"""

SRUN = """#!/usr/bin/env bash
# srun [options] -w NODE command...: run the command here, as NODE would.
while [ $# -gt 0 ]; do
  case "$1" in
    -w) node="$2"; shift 2 ;;
    -*) shift ;;
    *) break ;;
  esac
done
if [ "$1" = hostname ]; then
  case "$node" in node1) echo 127.0.0.2 ;; node2) echo 127.0.0.3 ;; esac
  exit 0
fi
exec "$@"
"""


@pytest.mark.slow
def test_the_slurm_script_starts_a_cluster_and_trains_on_it(tmp_path: Path) -> None:
    temp_dir = Path(tempfile.mkdtemp(prefix="drls", dir="/tmp"))  # short: unix socket paths
    stubs = tmp_path / "bin"
    stubs.mkdir()
    for name, text in (("scontrol", SCONTROL), ("srun", SRUN)):
        (stubs / name).write_text(text)
        (stubs / name).chmod(0o755)
    env = clean_env(
        PATH=f"{stubs}:{os.environ['PATH']}",
        SLURM_JOB_NODELIST="node[1-2]",
        SLURM_CPUS_PER_TASK="1",
        DESIGNRL_VENV=str(VENV),
        RAY_PORT=str(free_port("127.0.0.2")),
        RAY_TEMP_DIR=str(temp_dir),
    )
    process = subprocess.Popen(
        ["bash", str(LAUNCHERS / "slurm.sbatch"), "experiment=quick", "train.episodes=30"],
        cwd=tmp_path,
        env=env,
        stdout=subprocess.PIPE,
        stderr=subprocess.STDOUT,
        text=True,
        start_new_session=True,
    )
    try:
        output, _ = process.communicate(timeout=900)
        # The script stops the Ray nodes it started when it exits.
        time.sleep(5)
        leftovers = _processes_using(temp_dir)
    finally:
        with contextlib.suppress(ProcessLookupError):
            os.killpg(process.pid, signal.SIGKILL)
        for pid in _processes_using(temp_dir):
            with contextlib.suppress(ProcessLookupError):
                os.kill(pid, signal.SIGKILL)
        shutil.rmtree(temp_dir, ignore_errors=True)
    assert process.returncode == 0, output[-4000:]
    assert "designrl: 2 Ray nodes, 2 CPUs" in output
    run_id = output.split("MLflow run: ")[1].split()[0]
    from mlflow.tracking import MlflowClient

    run = MlflowClient(f"sqlite:///{tmp_path / 'mlflow.db'}").get_run(run_id)
    assert run.info.status == "FINISHED"
    assert run.data.tags["ray.address"] == f"127.0.0.2:{env['RAY_PORT']}"
    assert len(run.data.tags["ray.actor_nodes"].split(",")) == 2
    assert not leftovers, leftovers


def _processes_using(folder: Path) -> list[int]:
    """Processes whose command line names ``folder``: the Ray nodes of this test."""
    found = []
    for entry in Path("/proc").iterdir():
        if entry.name.isdigit():
            with contextlib.suppress(OSError):
                if str(folder).encode() in (entry / "cmdline").read_bytes():
                    found.append(int(entry.name))
    return found
