from __future__ import annotations

from pathlib import Path

import pybullet
import pytest

from designrl.config.schema import AppConfig
from designrl.sim.design import DesignSpace
from designrl.sim.robot import describe_robot, write_urdfs
from designrl.sim.simulator import Simulator

REPO = Path(__file__).resolve().parents[2]
JOINTS_PER_MODULE = {"leg": 3, "wheel": 2, "none": 0}


def test_urdf_generation_is_deterministic(space: DesignSpace, app_config: AppConfig) -> None:
    for design in space.valid_designs():
        first = describe_robot(design, space, app_config.robot).urdf
        assert first == describe_robot(design, space, app_config.robot).urdf


def test_checked_in_urdfs_equal_the_generator(
    space: DesignSpace, app_config: AppConfig, tmp_path: Path
) -> None:
    written = write_urdfs(space, app_config.robot, tmp_path)
    assert len(written) == 12
    for path in written:
        checked_in = REPO / "urdf" / path.name
        assert checked_in.is_file(), f"{checked_in} missing: run `designrl urdf urdf`"
        assert checked_in.read_text() == path.read_text(), f"{path.name} differs from generator"
    assert sorted(p.name for p in (REPO / "urdf").glob("*.urdf")) == sorted(p.name for p in written)


def test_urdf_uses_primitive_shapes_only(space: DesignSpace, app_config: AppConfig) -> None:
    text = describe_robot(space.parse("lwl"), space, app_config.robot).urdf
    assert "<mesh" not in text
    assert "<box" in text and "<cylinder" in text and "<sphere" in text


@pytest.mark.parametrize("design_text", "lll llw lwl lww wll wlw wwl www lnl lnw wnl wnw".split())
def test_every_design_loads_with_the_joint_count_its_modules_imply(
    design_text: str, space: DesignSpace, simulator: Simulator
) -> None:
    design = space.parse(design_text)
    expected = sum(
        JOINTS_PER_MODULE[space.module_kinds[letter]] * len(slot.mounts)
        for slot, letter in zip(space.slots, design.modules, strict=True)
    )
    robot = simulator.load_robot(design)
    client = simulator.client
    movable = [
        j
        for j in range(client.getNumJoints(robot.body))
        if client.getJointInfo(robot.body, j)[2] != pybullet.JOINT_FIXED
    ]
    assert len(movable) == expected
    assert len(robot.position_joints) + len(robot.velocity_joints) == expected
    total_mass = sum(
        client.getDynamicsInfo(robot.body, link)[0]
        for link in range(-1, client.getNumJoints(robot.body))
    )
    assert 3.4 < total_mass < 12.0
