"""The installed package carries what it needs: a wheel built from the checkout, installed
into a fresh virtual environment outside it, runs ``select``, ``simulate`` and a quick
training run from an empty folder (configs, reference network and URDF generation all come
from the installed package, not from the checkout)."""

from __future__ import annotations

import json
import shutil
import subprocess
import sys
import sysconfig
import venv
import zipfile
from pathlib import Path

import pytest

from tests.system.servers import clean_env

REPO = Path(__file__).resolve().parents[2]

pytestmark = pytest.mark.slow


def _run(args: list[str], cwd: Path, timeout: float = 600) -> subprocess.CompletedProcess[str]:
    return subprocess.run(
        args, cwd=cwd, capture_output=True, text=True, env=clean_env(), timeout=timeout
    )


@pytest.fixture(scope="module")
def installed(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """The ``bin/`` folder of a fresh venv with only the wheel installed in it; the heavy
    dependencies (torch, ray, ...) come from this test's environment through a .pth file,
    which adds their folder without running the checkout's editable-install hook."""
    root = tmp_path_factory.mktemp("wheel")
    # Built from a copy, so setuptools' build/ folder never lands in the checkout.
    source = root / "source"
    shutil.copytree(
        REPO / "designrl", source / "designrl", ignore=shutil.ignore_patterns("__pycache__")
    )
    for name in ("pyproject.toml", "README.md"):
        shutil.copy2(REPO / name, source / name)
    build = _run(
        [
            sys.executable,
            "-m",
            "pip",
            "wheel",
            "--no-deps",
            "--no-build-isolation",
            "-q",
            "-w",
            str(root / "dist"),
            str(source),
        ],
        cwd=root,
    )
    assert build.returncode == 0, build.stderr
    (wheel,) = (root / "dist").glob("designrl-*.whl")
    names = zipfile.ZipFile(wheel).namelist()
    assert "designrl/conf/config.yaml" in names and "designrl/conf/terrain/high.yaml" in names
    assert "designrl/select/reference_network/q_network.pt" in names
    assert "designrl/select/reference_network/wheel_leg_asymmetric/q_network.pt" in names
    assert "designrl/select/reference_network/wheel_leg_asymmetric/provenance.json" in names
    assert "designrl/sim/learned_controller/policy.json" in names
    assert "designrl/apps/explorer/static/index.html" in names
    env_dir = root / "venv"
    venv.EnvBuilder(with_pip=False).create(env_dir)
    site = Path(
        sysconfig.get_path("purelib", vars={"base": str(env_dir), "platbase": str(env_dir)})
    )
    (site / "designrl-test-dependencies.pth").write_text(sysconfig.get_path("purelib") + "\n")
    python = env_dir / "bin" / "python"
    install = _run(
        [
            sys.executable,
            "-m",
            "pip",
            "--python",
            str(python),
            "install",
            "-q",
            "--no-deps",
            "--no-index",
            str(wheel),
        ],
        cwd=root,
    )
    assert install.returncode == 0, install.stderr
    where = _run([str(python), "-c", "import designrl; print(designrl.__file__)"], cwd=root)
    assert where.stdout.strip().startswith(str(site)), where.stdout + where.stderr
    return env_dir / "bin"


def test_installed_select_and_simulate_from_an_empty_folder(
    installed: Path, tmp_path: Path
) -> None:
    select = _run([str(installed / "designrl"), "select", "terrain=high", "output=json"], tmp_path)
    assert select.returncode == 0, select.stderr
    designs = json.loads(select.stdout)["designs"]
    assert len(designs) == 5 and all(d["estimate"] > 0 for d in designs)
    # Another space's shipped reference, found by the space's name alone.
    large = _run(
        [
            str(installed / "designrl"),
            "select",
            "design_space=wheel_leg_asymmetric",
            "terrain=high",
            "output=json",
        ],
        tmp_path,
    )
    assert large.returncode == 0, large.stderr
    assert all(len(d["design"]) == 6 for d in json.loads(large.stdout)["designs"])
    simulate = _run(
        [str(installed / "designrl"), "simulate", "design=lwl", "output=json"], tmp_path
    )
    assert simulate.returncode == 0, simulate.stderr
    result = json.loads(simulate.stdout)
    assert result["design"] == "lwl" and len(result["trials"]) == 3 and result["mean"] > 0
    # The shipped learned policy drives with no checkpoint named.
    learned = _run(
        [
            str(installed / "designrl"),
            "simulate",
            "design=lwl",
            "controller=learned",
            "output=json",
        ],
        tmp_path,
    )
    assert learned.returncode == 0, learned.stderr
    assert json.loads(learned.stdout)["mean"] > 0
    assert sorted(p.name for p in tmp_path.iterdir()) == []


def test_installed_quick_training_from_an_empty_folder(installed: Path, tmp_path: Path) -> None:
    train = _run(
        [str(installed / "designrl"), "train", "experiment=quick", "ray.num_cpus=2"],
        tmp_path,
        timeout=900,
    )
    assert train.returncode == 0, train.stderr[-3000:]
    assert "trained 60 episodes" in train.stdout
    checkpoints = list((tmp_path / "checkpoints").glob("quick__seed0__*/checkpoint.pt"))
    assert len(checkpoints) == 1
    assert (tmp_path / "mlflow.db").is_file()
    assert f"sqlite:///{tmp_path.resolve() / 'mlflow.db'}" in train.stdout
