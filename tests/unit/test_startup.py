"""Start-up stage lines: seconds since the process started, on stdout, or nothing."""

from __future__ import annotations

import re
import time

import pytest

from designrl.apps.startup import StageLog, parse_stage_lines, process_age


def test_the_process_age_counts_from_the_process_start_and_grows() -> None:
    first = process_age()
    time.sleep(0.05)
    second = process_age()
    # This process started before the test ran (imports alone take a second), and not
    # before the machine did.
    assert 0.0 < first <= second and second - first < 5
    assert first < 24 * 3600


def test_a_stage_line_names_the_stage_with_its_time_and_a_disabled_log_is_silent(
    capsys: pytest.CaptureFixture[str],
) -> None:
    StageLog()("Ray: starting a runtime")
    StageLog(enabled=False)("never shown")
    out, err = capsys.readouterr()
    assert re.fullmatch(r"designrl: \[\s*\d+\.\d s\] Ray: starting a runtime\n", out), out
    assert err == ""


def test_stage_lines_read_back_from_a_command_output(capsys: pytest.CaptureFixture[str]) -> None:
    StageLog()("MLflow: run abc ready")
    out = capsys.readouterr().out
    stages = parse_stage_lines("trained 60 episodes\n" + out + "checkpoint: x\n")
    assert len(stages) == 1 and stages[0][1] == "MLflow: run abc ready" and stages[0][0] > 0
