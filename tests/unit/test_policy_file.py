"""Policy files: exact round trips, a stable hash, and one-line refusals of anything else."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

from designrl.config.schema import CONTROLLER_CHOICE_KEYS, ControllerConfig
from designrl.errors import UsageError
from designrl.sim.controllers import (
    controller_identity,
    identity_from_record,
    identity_mismatch,
)
from designrl.sim.modular_policy import PolicyShape
from designrl.sim.policy_file import PolicyFile, read_policy, write_policy


def _policy(hidden: int = 0, seed: int = 0) -> PolicyFile:
    shape = PolicyShape(hidden)
    parameters = np.random.default_rng(seed).normal(0, 0.1, shape.size)
    return PolicyFile(shape, parameters, ControllerConfig(name="learned"), {"seed": seed})


@pytest.mark.parametrize("hidden", [0, 4])
def test_a_policy_reads_back_exactly_and_is_named_by_its_hash(tmp_path: Path, hidden: int) -> None:
    policy = _policy(hidden)
    digest = write_policy(policy, tmp_path / "policy.json")
    again = read_policy(tmp_path / "policy.json")
    assert again.shape == policy.shape and again.sha256 == digest
    np.testing.assert_array_equal(again.parameters, policy.parameters)  # bit for bit
    assert again.base.gait_frequency == policy.base.gait_frequency
    assert write_policy(again, tmp_path / "copy.json") == digest  # same policy, same bytes
    assert write_policy(_policy(hidden, seed=1), tmp_path / "other.json") != digest


def _refusal(tmp_path: Path, document: object | bytes) -> str:
    path = tmp_path / "bad.json"
    path.write_bytes(document if isinstance(document, bytes) else json.dumps(document).encode())
    with pytest.raises(UsageError) as error:
        read_policy(path)
    message = str(error.value)
    assert "\n" not in message and str(path) in message
    return message


def test_anything_but_a_policy_file_is_refused_in_one_line(tmp_path: Path) -> None:
    write_policy(_policy(), tmp_path / "good.json")
    good = json.loads((tmp_path / "good.json").read_text())
    assert "not JSON" in _refusal(tmp_path, b"\x80\x04pickle")
    assert "format" in _refusal(tmp_path, {"parameters": []})
    assert "version 2" in _refusal(tmp_path, {**good, "version": 2})
    assert "hidden=-1" in _refusal(tmp_path, {**good, "hidden": -1})
    assert "hidden=True" in _refusal(tmp_path, {**good, "hidden": True})
    assert "72 numbers" in _refusal(tmp_path, {**good, "parameters": good["parameters"][:-1]})
    nan = json.dumps({**good, "parameters": [float("nan")] * len(good["parameters"])})
    assert "finite numbers" in _refusal(tmp_path, nan.encode())
    assert "gait" in _refusal(tmp_path, {**good, "gait": {"duty_factor": 0.5}})
    assert "duty_factor" in _refusal(
        tmp_path, {**good, "gait": {**good["gait"], "duty_factor": 1.5}}
    )
    assert "no such policy file" in _refusal_of_missing(tmp_path)
    # Numbers no float can hold, and documents no parser should recurse through.
    huge = (
        b'{"format": "designrl-controller", "version": 1, "hidden": 0, "parameters": [1'
        + b"0" * 400
        + b"]}"
    )
    assert "parameters" in _refusal(tmp_path, huge)
    assert "not a policy file (ValueError)" in _refusal(tmp_path, b"[" + b"1" * 5000 + b"]")
    assert "RecursionError" in _refusal(tmp_path, b"[" * 100_000)
    assert "version True" in _refusal(tmp_path, {**good, "version": True})
    gait = {**good["gait"], "duty_factor": 10**400}
    assert "gait: every constant must be a number" in _refusal(tmp_path, {**good, "gait": gait})


def _refusal_of_missing(tmp_path: Path) -> str:
    with pytest.raises(UsageError) as error:
        read_policy(tmp_path / "missing.json")
    return str(error.value)


def test_an_oversized_file_is_refused_before_it_is_read(tmp_path: Path) -> None:
    path = tmp_path / "huge.json"
    with path.open("wb") as handle:
        handle.truncate(5 << 20)
    with pytest.raises(UsageError, match="over 4 MB"):
        read_policy(path)


def test_a_policy_is_named_by_what_it_does_not_by_its_provenance(tmp_path: Path) -> None:
    policy = _policy()
    first = write_policy(policy, tmp_path / "a.json")
    again = PolicyFile(policy.shape, policy.parameters, policy.base, {"resumed": True})
    assert write_policy(again, tmp_path / "b.json") == first
    assert read_policy(tmp_path / "b.json").sha256 == first


def test_a_damaged_record_of_a_plug_in_matches_nothing_and_does_not_crash() -> None:
    record = {"name": "mine", "factory": "m:f", "options": 5}
    mine = {"name": "mine", "factory": "m:f", "options": {}}
    assert identity_mismatch(identity_from_record(record), mine) is not None


def test_identities_tell_controllers_apart(tmp_path: Path) -> None:
    scripted = ControllerConfig()
    assert identity_mismatch(controller_identity(scripted), controller_identity(scripted)) is None
    other_gait = controller_identity(ControllerConfig(wheel_speed=10.0))
    assert "wheel_speed=14.0" in str(identity_mismatch(controller_identity(scripted), other_gait))
    write_policy(_policy(), tmp_path / "a.json")
    write_policy(_policy(seed=1), tmp_path / "b.json")
    a = controller_identity(ControllerConfig(name="learned", checkpoint=str(tmp_path / "a.json")))
    b = controller_identity(ControllerConfig(name="learned", checkpoint=str(tmp_path / "b.json")))
    assert identity_mismatch(a, b) is not None and identity_mismatch(a, dict(a)) is None
    # A record without a hash (a path alone) matches no policy.
    assert identity_mismatch(identity_from_record({"name": "learned", "checkpoint": "a.json"}), a)
    # A record of the scripted controller from before identities were recorded.
    legacy = {k: v for k, v in vars(scripted).items() if k not in CONTROLLER_CHOICE_KEYS}
    assert identity_mismatch(identity_from_record(legacy), controller_identity(scripted)) is None
