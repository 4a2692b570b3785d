from __future__ import annotations

import numpy as np
import pytest

from designrl.config.loading import load_config
from designrl.errors import UsageError
from designrl.rl.trainer import check_mirror
from designrl.sim.design import Design, DesignSpace, slot_sides

PAPER_VALID = "lll llw lwl lww wll wlw wwl www lnl lnw wnl wnw".split()


def test_symmetric_space_has_the_papers_twelve_valid_designs(space: DesignSpace) -> None:
    assert sorted(str(d) for d in space.valid_designs()) == sorted(PAPER_VALID)
    assert len(space.all_designs()) == 27


def test_asymmetric_space_is_a_config_change_with_144_valid_designs() -> None:
    space = DesignSpace.from_config(load_config(["design_space=asymmetric"]).design_space)
    assert space.n_slots == 6
    assert len(space.valid_designs()) == 144
    assert str(space.parse("lwlwnw")) == "lwlwnw"


@pytest.mark.parametrize(
    ("name", "valid", "total"),
    [
        ("symmetric", 12, 3**3),
        ("asymmetric", 144, 3**6),
        ("wheel_leg_symmetric", 36, 4**3),
        ("wheel_leg_asymmetric", 1296, 4**6),
    ],
)
def test_every_design_of_every_space_is_valid_or_refused_by_the_rule(
    name: str, valid: int, total: int
) -> None:
    space = DesignSpace.from_config(load_config([f"design_space={name}"]).design_space)
    designs = space.all_designs()
    assert len(designs) == total
    required = [space.slots[i].name for i in sorted(space.required)]
    accepted = 0
    for design in designs:
        empty = [s.name for s, m in zip(space.slots, design.modules, strict=True) if m == "n"]
        if set(empty) & set(required):
            with pytest.raises(UsageError, match="must hold a module"):
                space.parse(str(design))
        else:
            assert space.parse(str(design)) == design
            accepted += 1
    assert accepted == len(space.valid_designs()) == valid


def test_the_wheel_leg_is_letter_h() -> None:
    space = DesignSpace.from_config(load_config(["design_space=wheel_leg_symmetric"]).design_space)
    assert space.module_kinds["h"] == "wheel_leg"
    assert space.mount_kinds(space.parse("hnw"))["front_left"] == "wheel_leg"
    # The paper's space does not know the letter.
    with pytest.raises(UsageError, match="unknown module 'h'"):
        DesignSpace.from_config(load_config([]).design_space).parse("hwh")


def test_a_slots_side_is_read_from_its_mounts_positions() -> None:
    paper = load_config([])
    assert slot_sides(paper.design_space.slots, paper.robot.chassis.mounts) == ["both"] * 3
    independent = load_config(["design_space=wheel_leg_asymmetric"])
    sides = slot_sides(independent.design_space.slots, independent.robot.chassis.mounts)
    assert sides == ["left"] * 3 + ["right"] * 3
    # A pair whose mounts are not mirror images (one moved forward) mounts both sides unlike.
    moved = load_config(["robot.chassis.mounts.front_right.x=0.10", "train.mirror=true"])
    assert slot_sides(moved.design_space.slots, moved.robot.chassis.mounts)[0] == "mixed"
    with pytest.raises(UsageError, match=r"train\.mirror=true: design space 'symmetric'"):
        check_mirror(moved.train, DesignSpace.from_config(moved.design_space), moved.robot)
    mirrored = load_config(["train.mirror=true"])
    check_mirror(mirrored.train, DesignSpace.from_config(mirrored.design_space), mirrored.robot)


def test_parse_round_trips_and_maps_mounts(space: DesignSpace) -> None:
    design = space.parse("lwl")
    assert design == Design(("l", "w", "l"))
    assert space.mount_kinds(design) == {
        "front_left": "leg",
        "front_right": "leg",
        "middle_left": "wheel",
        "middle_right": "wheel",
        "back_left": "leg",
        "back_right": "leg",
    }
    assert "middle_left" not in space.mount_kinds(space.parse("lnl"))


@pytest.mark.parametrize(
    ("text", "fragment"),
    [
        ("lxl", "unknown module 'x' at position 2 (allowed: l, w, n)"),
        ("lw", "has 2 modules; this design space needs 3"),
        ("lwlw", "has 4 modules"),
        ("nln", "slot front must hold a module"),
        ("lnn", "slot back must hold a module"),
        ("", "has 0 modules"),
    ],
)
def test_bad_designs_are_refused_with_the_reason(
    space: DesignSpace, text: str, fragment: str
) -> None:
    with pytest.raises(UsageError, match=None) as error:
        space.parse(text)
    assert fragment in str(error.value)
    assert repr(text) in str(error.value)


def test_encoding_follows_section_3_1(space: DesignSpace) -> None:
    empty = space.encode([])
    assert empty.shape == (space.state_size,) == (12,)
    assert empty.tolist() == [0] * 9 + [1, 0, 0]
    partial = space.encode([space.modules.index("w")])
    assert partial.tolist() == [0, 1, 0] + [0] * 6 + [0, 1, 0]
    full = space.encode(list(space.to_actions(Design(("l", "w", "n")))))
    assert full.tolist() == [1, 0, 0, 0, 1, 0, 0, 0, 1, 0, 0, 0]
    assert np.all((full == 0) | (full == 1))


def test_actions_and_designs_convert_both_ways(space: DesignSpace) -> None:
    for design in space.all_designs():
        assert space.from_actions(space.to_actions(design)) == design


def test_design_space_config_errors_name_the_entry() -> None:
    config = load_config([]).design_space
    config.required = ["nose"]
    with pytest.raises(ValueError, match="unknown slots"):
        DesignSpace.from_config(config)
