"""Reference networks, one per design space: ``designrl reference`` files a training
checkpoint's network under its space's name, and a command with no checkpoint takes its own
space's reference or is refused in one line naming the spaces that have one."""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from designrl.apps.commands import reference as reference_command
from designrl.config.loading import load_config
from designrl.errors import UsageError
from designrl.rl.builder import make_trainer
from designrl.rl.checkpoint import load_checkpoint, save_checkpoint
from designrl.rl.episodes import LocalPool
from designrl.select import reference
from designrl.select.selector import check_compatible, load_selector
from designrl.sim.factory import make_design_space
from tests.integration.test_training import TINY

LARGE = "design_space=wheel_leg_asymmetric"


@pytest.fixture()
def large_checkpoint(tmp_path: Path) -> Path:
    """A real training checkpoint (6 episodes, in process) on the 1296-design space."""
    config = load_config([*TINY, LARGE, "train.episodes=6"])
    checkpoint = tmp_path / "run" / "checkpoint.pt"
    make_trainer(config, make_design_space(config), LocalPool(config), checkpoint).run()
    return checkpoint


@pytest.fixture()
def reference_dir(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> Path:
    """An empty stand-in for the package's reference folder, so nothing shipped changes."""
    folder = tmp_path / "reference_network"
    folder.mkdir()
    monkeypatch.setattr(reference, "REFERENCE_DIR", folder)
    return folder


def test_the_default_space_keeps_its_place_and_others_have_a_folder() -> None:
    assert reference.reference_path("symmetric") == reference.REFERENCE_DIR / "q_network.pt"
    assert reference.reference_path("wheel_leg_asymmetric") == (
        reference.REFERENCE_DIR / "wheel_leg_asymmetric" / "q_network.pt"
    )
    assert reference.shipped_references()[0] == "symmetric"
    assert reference.reference_checkpoint().is_file()
    # The 1296-design space ships one too, in its own folder, with its provenance.
    assert "wheel_leg_asymmetric" in reference.shipped_references()
    large = reference.reference_checkpoint("wheel_leg_asymmetric")
    config = load_config([LARGE])
    selector = load_selector(str(large), config.logger)
    check_compatible(
        selector, make_design_space(config), config.terrain.observation, config.controller
    )
    provenance = json.loads((large.parent / "provenance.json").read_text())
    assert provenance["config"]["design_space"]["name"] == "wheel_leg_asymmetric"
    # A finished run of experiment=large: every episode, and a calibrated uncertainty.
    experiment = load_config(["experiment=large"])
    assert provenance["episodes"] == experiment.train.episodes == selector.episodes
    assert selector.uncertainty is not None


@pytest.mark.parametrize("name", ["../evil", "a/b", "", ".", "x" * 65])
def test_a_space_name_that_is_not_one_plain_word_is_refused(name: str) -> None:
    with pytest.raises(UsageError, match=r"design_space\.name=.*letters, digits"):
        reference.reference_path(name)


def test_an_exported_network_is_filed_under_its_space_and_found_from_the_config(
    large_checkpoint: Path, reference_dir: Path
) -> None:
    code = reference_command.run(
        [f"checkpoint={large_checkpoint}", "logger=none", f"train_command=designrl train {LARGE}"]
    )
    assert code == 0
    shipped = reference_dir / "wheel_leg_asymmetric" / "q_network.pt"
    assert shipped.is_file()
    provenance = json.loads((shipped.parent / "provenance.json").read_text())
    assert provenance["train_command"] == f"designrl train {LARGE}"
    assert provenance["episodes"] == 6
    assert provenance["config"]["design_space"]["name"] == "wheel_leg_asymmetric"
    assert reference.shipped_references() == ["wheel_leg_asymmetric"]

    config = load_config([LARGE])
    assert reference.checkpoint_or_reference(config) == str(shipped)
    selector = load_selector(reference.checkpoint_or_reference(config), config.logger)
    check_compatible(
        selector, make_design_space(config), config.terrain.observation, config.controller
    )
    # A space without a reference of its own is told which spaces have one.
    with pytest.raises(UsageError, match=r"design_space=asymmetric: .*networks: wheel_leg_asym"):
        reference.checkpoint_or_reference(load_config(["design_space=asymmetric"]))
    # An explicit checkpoint is used as given, in any space.
    given = load_config(["design_space=asymmetric", "checkpoint=mine.pt"])
    assert reference.checkpoint_or_reference(given) == "mine.pt"


def test_a_checkpoint_whose_space_name_is_a_path_writes_nothing(
    large_checkpoint: Path, reference_dir: Path
) -> None:
    payload = load_checkpoint(large_checkpoint)
    payload["design_space"]["name"] = "../../escaped"
    hostile = large_checkpoint.with_name("hostile.pt")
    save_checkpoint(payload, hostile)
    with pytest.raises(UsageError, match="escaped"):
        reference_command.run([f"checkpoint={hostile}", "logger=none"])
    assert list(reference_dir.iterdir()) == []
    assert not (reference_dir.parent.parent / "escaped").exists()
