"""``--help`` and ``--cfg job`` of a real ``designrl`` process (the in-process checks of
every command are in tests/unit/test_help.py; the console script itself in test_wheel.py)."""

from __future__ import annotations

from pathlib import Path

import yaml

from tests.system.servers import run_designrl


def test_help_and_cfg_job_in_a_subprocess(tmp_path: Path) -> None:
    helped = run_designrl(tmp_path, "select", "--help")
    assert helped.returncode == 0, helped.stderr
    assert helped.stdout.startswith("usage: designrl select")
    assert "  samples: int = 100" in helped.stdout and "examples:" in helped.stdout
    shown = run_designrl(tmp_path, "train", "experiment=quick", "--cfg", "job")
    assert shown.returncode == 0, shown.stderr
    assert yaml.safe_load(shown.stdout)["experiment_name"] == "quick"
    refused = run_designrl(tmp_path, "train", "--cfg", "job", "dqn.batch_size=0")
    assert refused.returncode == 2
    assert refused.stderr.strip().splitlines() == [
        "designrl: error: dqn.batch_size=0: must be between 1 and 65536"
    ]
    assert list(tmp_path.iterdir()) == []  # neither printed config wrote anything
