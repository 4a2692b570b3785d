"""Property-based fuzzing of the ``designrl`` command as a user runs it: generated override
lists, each in a fresh empty folder, for ``select`` (run for real with the shipped reference
network) and for ``train``, ``evaluate`` and ``simulate`` with ``--cfg job``.

Each run exits 0, or exits 2 with one ``designrl: error:`` line on stderr; no traceback
anywhere, and a refused run leaves its folder empty (no mlflow.db, checkpoints/, outputs/).
The inputs come from ``tests/fuzz_strategies.py``; a small fixed-seed sample runs by default,
a longer one in ``make fuzz``.
"""

from __future__ import annotations

import json
import os
import tempfile
from pathlib import Path

import pytest
import yaml
from hypothesis import given
from hypothesis import strategies as st

from tests.fuzz_strategies import (
    FIELDS,
    TALLY,
    KnownOpen,
    long_run,
    override_lists,
    register_report,
    sample,
)
from tests.system.servers import run_designrl

pytestmark = pytest.mark.slow
TIMEOUT_S = 300  # a run that takes longer is a hang, and the property fails

# What select reads: the course, the design space, the selection's own keys.
SELECT_KEYS = {"k", "samples", "mode", "seed", "output", "checkpoint", "design"}
SELECT_FIELDS = tuple(
    d for d in FIELDS if d.key.startswith(("terrain.", "design_space.")) or d.key in SELECT_KEYS
)


class RefusalWroteFilesError(AssertionError):
    """A refused run (exit 2) left files in its folder."""


# Findings still open (counted, not failed, by the properties); none at present.
CLI_OPEN: tuple[KnownOpen, ...] = ()


@pytest.fixture(scope="module", autouse=True)
def _tally_report(request: pytest.FixtureRequest) -> None:
    register_report(request.config)


def _strict_json(text: str) -> object:
    def refuse(name: str) -> object:
        raise ValueError(f"{name} is not JSON")

    return json.loads(text, parse_constant=refuse)


def check_run(command: str, args: list[str], cfg_job: bool) -> None:
    """``designrl COMMAND ARGS [--cfg job]`` in an empty folder."""
    surface = f"cli subprocess {command}{' --cfg job' if cfg_job else ''}"
    with TALLY.trying(surface, CLI_OPEN), tempfile.TemporaryDirectory() as folder:
        argv = [command, *args, *(["--cfg", "job"] if cfg_job else [])]
        result = run_designrl(Path(folder), *argv, timeout=TIMEOUT_S)
        written = sorted(os.listdir(folder))
        TALLY.outcome(surface, f"exit {result.returncode}")
        assert "Traceback" not in result.stderr + result.stdout, result.stderr[-3000:]
        if result.returncode == 0:
            if cfg_job:
                assert isinstance(yaml.safe_load(result.stdout), dict), result.stdout[:500]
            elif "output=json" in args:
                _strict_json(result.stdout)
            else:
                assert "estimate m" in result.stdout, result.stdout[:500]
            assert written == [], written
            return
        assert result.returncode == 2, (result.returncode, result.stderr[-3000:])
        lines = result.stderr.splitlines()
        assert len(lines) == 1 and result.stderr.endswith("\n"), result.stderr[-3000:]
        assert lines[0].startswith("designrl: error: ") and lines[0][17:].strip(), lines
        if written:
            raise RefusalWroteFilesError(f"exit 2 and written: {written} ({lines[0][:200]})")


@st.composite
def command_runs(draw: st.DrawFn) -> tuple[str, list[str], bool]:
    """``select`` run for real (keys select reads, mostly) or ``--cfg job`` of a command."""
    command = draw(st.sampled_from(["select", "select", "train", "evaluate", "simulate"]))
    if command == "select":
        fields = SELECT_FIELDS if draw(st.integers(0, 3)) else tuple(FIELDS)
        return command, draw(override_lists(3, fields)), False
    return command, draw(override_lists()), True


@sample(30)
@given(command_runs())
def test_generated_command_lines(run: tuple[str, list[str], bool]) -> None:
    check_run(*run)


@long_run
@sample(100)
@given(command_runs())
def test_long_generated_command_lines(run: tuple[str, list[str], bool]) -> None:
    check_run(*run)


@pytest.mark.parametrize("checkpoint", ["abc123", "models:/no_such_model/1"])
def test_a_missing_run_id_leaves_no_mlflow_db(tmp_path: Path, checkpoint: str) -> None:
    """Found by test_generated_command_lines: ``select checkpoint=<run id or model URI>``
    that does not exist was refused in one line, but first created ./mlflow.db (looking the
    run up opened, and so created, the default SQLite store). A run id is now looked up only
    in a store that exists (``runtime.tracking.existing_store``)."""
    result = run_designrl(tmp_path, "select", f"checkpoint={checkpoint}", timeout=TIMEOUT_S)
    assert result.returncode == 2 and len(result.stderr.splitlines()) == 1, result.stderr
    assert sorted(os.listdir(tmp_path)) == []


def test_a_checkpoint_whose_estimates_overflow_is_refused(tmp_path: Path) -> None:
    """Found while fuzzing checkpoints (tests/unit/test_fuzz_inputs.py): the reference
    network with its weights scaled by 1e30 is finite, so it loaded, but its Q-values
    overflow, and ``select output=json`` printed ``"estimate": NaN`` (not JSON). The
    selector now probes the network and refuses non-finite estimates in one line."""
    from designrl.rl.checkpoint import load_checkpoint, save_checkpoint
    from designrl.select.reference import reference_checkpoint

    payload = load_checkpoint(reference_checkpoint())
    payload.pop("format")
    payload["network"] = {k: v * 1e30 for k, v in payload["network"].items()}
    save_checkpoint(payload, tmp_path / "huge.pt")
    result = run_designrl(tmp_path, "select", "checkpoint=huge.pt", "output=json")
    assert result.returncode == 2, result.stderr[-3000:]
    assert result.stderr.strip().splitlines() == [
        "designrl: error: checkpoint huge.pt: not a usable designrl "
        "Q-network: its estimates are not finite numbers (its weights overflow)"
    ]
