"""Long runs keep their data: a disk that fills while a checkpoint is written leaves the last
good checkpoint loadable and the run resumable, and two runs never write one checkpoint.

The full disk is real: the training process runs under ``RLIMIT_FSIZE`` (with ``SIGXFSZ``
ignored, so an over-long write fails with ``EFBIG`` instead of killing the process), sized so
that the first checkpoint fits and the next does not. Ray's own processes would hit the
limit too (its object store is a file), so the rollout actors run on a Ray cluster started
outside the limit, which the training process joins.
"""

from __future__ import annotations

import resource
import signal
import subprocess
import sys
from collections.abc import Callable, Iterator
from pathlib import Path

import pytest

from designrl.config.loading import load_config
from designrl.rl.builder import make_trainer
from designrl.rl.checkpoint import load_checkpoint
from designrl.rl.episodes import LocalPool
from designrl.sim.factory import make_design_space
from tests.system.servers import HEAD_IP, RayCluster, ray_cluster

pytestmark = pytest.mark.slow

# Two checkpoints 40 episodes apart: the replay grows by about 4.4 kB an episode (one
# terrain grid and three transitions), so the second is about 175 kB larger than the first.
RUN = [
    "experiment=quick",
    "logger=none",
    "train.episodes=80",
    "train.checkpoint_interval=40",
    "train.eval_interval=40",
]


@pytest.fixture(scope="module")
def cluster() -> Iterator[RayCluster]:
    with ray_cluster() as running:
        yield running


def _train(
    cwd: Path,
    cluster: RayCluster,
    *overrides: str,
    preexec_fn: Callable[[], None] | None = None,
) -> subprocess.Popen[str]:
    return subprocess.Popen(
        [
            sys.executable,
            "-m",
            "designrl",
            "train",
            *RUN,
            f"ray.address={cluster.address}",
            f"ray.node_ip_address={HEAD_IP}",
            *overrides,
        ],
        cwd=cwd,
        env=cluster.env(),
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
        preexec_fn=preexec_fn,
    )


def _finish(process: subprocess.Popen[str], timeout: float = 600) -> tuple[int, str, str]:
    stdout, stderr = process.communicate(timeout=timeout)
    return process.returncode, stdout, stderr


def _messages(stderr: str) -> list[str]:
    """designrl's own lines on stderr (the progress bar redraws itself with carriage returns)."""
    return [line for line in stderr.replace("\r", "\n").splitlines() if line.startswith("designrl")]


def _checkpoint_sizes(folder: Path) -> tuple[int, int]:
    """The sizes of this run's first and last checkpoints, measured in process: the same
    config, a shorter simulation (which does not change what a checkpoint holds)."""
    config = load_config([*RUN, "sim.control_steps=2", "train.eval_terrains=0"])
    path = folder / "checkpoint.pt"
    trainer = make_trainer(config, make_design_space(config), LocalPool(config), path)
    trainer.run(should_stop=path.is_file)  # stops (and saves) once the first one is written
    first = path.stat().st_size
    trainer.run()
    return first, path.stat().st_size


def test_a_full_disk_keeps_the_last_good_checkpoint_and_the_run_resumes(
    tmp_path: Path, cluster: RayCluster
) -> None:
    first, second = _checkpoint_sizes(tmp_path / "measure")
    assert second - first > 100_000, (first, second)
    limit = (first + second) // 2

    def full_disk() -> None:
        resource.setrlimit(resource.RLIMIT_FSIZE, (limit, resource.RLIM_INFINITY))
        signal.signal(signal.SIGXFSZ, signal.SIG_IGN)

    cwd = tmp_path / "run"
    cwd.mkdir()
    code, stdout, stderr = _finish(_train(cwd, cluster, preexec_fn=full_disk))
    assert "Traceback" not in stderr + stdout, stderr[-3000:]
    assert code == 1, (code, stderr[-3000:])
    lines = _messages(stderr)
    assert len(lines) == 1, lines
    [kept] = list((cwd / "checkpoints").glob("*/checkpoint.pt"))
    assert lines[0].startswith("designrl: error: could not write the checkpoint at episode 80")
    assert f"kept the last good checkpoint {kept} (episode " in lines[0], lines[0]
    assert "(File too large, EFBIG)" in lines[0] and f"resume={kept}" in lines[0]
    # Nothing half-written beside it: no temporary file, no lock left behind.
    assert sorted(p.name for p in kept.parent.iterdir()) == ["checkpoint.pt"]
    saved = load_checkpoint(kept)
    episodes = int(saved["counters"]["completed"])
    assert 40 <= episodes < 80
    assert kept.stat().st_size <= limit

    code, stdout, stderr = _finish(_train(cwd, cluster, f"resume={kept}"))
    assert code == 0, stderr[-3000:]
    assert "trained 80 episodes" in stdout
    assert int(load_checkpoint(kept)["counters"]["completed"]) == 80


@pytest.mark.long
def test_two_resumes_of_one_checkpoint_the_second_is_refused(
    tmp_path: Path, cluster: RayCluster
) -> None:
    code, _, stderr = _finish(_train(tmp_path, cluster, "train.episodes=40"))
    assert code == 0, stderr[-3000:]
    [checkpoint] = list((tmp_path / "checkpoints").glob("*/checkpoint.pt"))
    longer = ("train.episodes=160", f"resume={checkpoint}")
    # Started together: whichever takes the lock first trains, the other is refused.
    started = [_train(tmp_path, cluster, *longer), _train(tmp_path, cluster, *longer)]
    results = [_finish(process) for process in started]
    codes = sorted(code for code, _, _ in results)
    assert codes == [0, 2], [(c, e[-2000:]) for c, _, e in results]
    _, _, refused = next(result for result in results if result[0] == 2)
    lines = _messages(refused)
    assert len(lines) == 1 and "Traceback" not in refused, refused[-3000:]
    assert lines[0].startswith(f"designrl: error: checkpoint {checkpoint}: in use by another")
    assert f"lock {checkpoint}.lock" in lines[0]
    # The winner wrote every episode once, to the one checkpoint, and let go of the lock.
    assert int(load_checkpoint(checkpoint)["counters"]["completed"]) == 160
    assert not Path(f"{checkpoint}.lock").exists()
