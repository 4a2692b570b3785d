"""When ``bench curve`` may reuse a run: the identity of a training configuration."""

from __future__ import annotations

import dataclasses
import json
from typing import Any

import pytest

from designrl.apps.bench.curve import training_identity
from designrl.config.loading import load_config
from designrl.config.records import differences as _differences
from designrl.rl.builder import recorded_config

pytestmark = pytest.mark.unit


def _record(*overrides: str) -> dict[str, Any]:
    return dict(json.loads(json.dumps(dataclasses.asdict(load_config(list(overrides))))))


def test_the_checkpoint_folder_and_the_evaluation_do_not_make_another_experiment() -> None:
    a = _record("train.checkpoint_dir=/a", "evaluation.truth_trials=3", "logger=none")
    b = _record("train.checkpoint_dir=/b")
    assert _differences(training_identity(a), training_identity(b)) == []


def test_a_training_setting_does_and_is_named() -> None:
    a, b = _record("dqn.heads=3", "seed=1"), _record("seed=2")
    assert _differences(training_identity(a), training_identity(b)) == ["dqn.heads", "seed"]


def test_a_setting_added_after_the_run_counts_at_its_default() -> None:
    current = _record()
    old = json.loads(json.dumps(current))
    del old["dqn"]["heads"], old["train"]["mirror"]  # a record from before these existed
    assert _differences(training_identity(old), training_identity(current)) == []
    assert _differences(training_identity(old), training_identity(_record("dqn.heads=3"))) == [
        "dqn.heads"
    ]


def test_a_setting_whose_default_changed_behaviour_counts_as_it_ran() -> None:
    """A run from before the coverage fit and the course-height bands calibrated by
    likelihood with the step model: it matches a config that asks for those, not today's
    defaults."""
    old = _record()
    del old["train"]["calibration_fit"], old["train"]["calibration_bands"]
    assert _differences(training_identity(old), training_identity(_record())) == [
        "train.calibration_bands",
        "train.calibration_fit",
    ]
    as_it_ran = _record("train.calibration_fit=likelihood", "train.calibration_bands=[]")
    assert _differences(training_identity(old), training_identity(as_it_ran)) == []


def test_a_damaged_record_is_another_configuration_not_a_crash() -> None:
    current = _record()
    damaged = {**current, "train": None}
    assert _differences(training_identity(damaged), training_identity(current)) == ["train"]
    not_a_mapping = training_identity([])  # type: ignore[arg-type]
    assert "design_space.slots" in _differences(not_a_mapping, training_identity(current))


def test_runs_under_another_simulator_revision_or_policy_are_other_experiments() -> None:
    config = load_config([])
    now = json.loads(json.dumps(recorded_config(config)))
    before = _record()  # a record from before revisions and controller identities
    assert _differences(training_identity(before), training_identity(now)) == [
        "controller_identity",
        "simulation_revision",
    ]
    older = {**now, "simulation_revision": now["simulation_revision"] - 1}
    assert _differences(training_identity(older), training_identity(now)) == ["simulation_revision"]
