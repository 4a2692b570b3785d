from __future__ import annotations

from collections.abc import Iterator
from pathlib import Path

import numpy as np
import pybullet
import pytest

from designrl.config.loading import load_config
from designrl.config.schema import AppConfig
from designrl.sim.control import ScriptedController
from designrl.sim.design import Design, DesignSpace
from designrl.sim.factory import make_design_space, make_simulator
from designrl.sim.robot import describe_robot, write_urdfs
from designrl.sim.simulator import Simulator

REPO = Path(__file__).resolve().parents[2]
JOINTS_PER_MODULE = {"leg": 3, "wheel": 2, "wheel_leg": 5, "none": 0}


def _implied_joints(space: DesignSpace, design: Design) -> int:
    """The movable joints a design's modules imply, over every mount each slot fills."""
    return sum(
        JOINTS_PER_MODULE[space.module_kinds[letter]] * len(slot.mounts)
        for slot, letter in zip(space.slots, design.modules, strict=True)
    )


def _movable_joints(simulator: Simulator, body: int) -> int:
    client = simulator.client
    return sum(
        client.getJointInfo(body, j)[2] != pybullet.JOINT_FIXED
        for j in range(client.getNumJoints(body))
    )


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
    expected = _implied_joints(space, design)
    robot = simulator.load_robot(design)
    client = simulator.client
    assert _movable_joints(simulator, robot.body) == expected
    assert len(robot.position_joints) + len(robot.velocity_joints) == expected
    total_mass = sum(
        client.getDynamicsInfo(robot.body, link)[0]
        for link in range(-1, client.getNumJoints(robot.body))
    )
    assert 3.4 < total_mass < 12.0


@pytest.fixture(scope="module")
def wheel_leg_simulator() -> Iterator[Simulator]:
    config = load_config(["design_space=wheel_leg_asymmetric"])
    with make_simulator(config, make_design_space(config)) as simulator:
        yield simulator


@pytest.mark.parametrize("design_text", ["hhhhhh", "hnhlwl", "lnhwnh", "wwwlll"])
def test_wheel_leg_designs_load_with_the_joint_count_their_modules_imply(
    design_text: str, wheel_leg_simulator: Simulator
) -> None:
    simulator = wheel_leg_simulator
    space = simulator.space
    design = space.parse(design_text)
    urdf = describe_robot(design, space, simulator.robot_config).urdf
    assert urdf == describe_robot(design, space, simulator.robot_config).urdf  # deterministic
    assert "<mesh" not in urdf
    expected = _implied_joints(space, design)
    robot = simulator.load_robot(design)
    assert _movable_joints(simulator, robot.body) == expected
    # One driven wheel per wheel and per wheel-leg; every other joint holds a position.
    wheels = sum(space.module_kinds[m] in ("wheel", "wheel_leg") for m in design.modules)
    assert len(robot.velocity_joints) == wheels
    assert len(robot.position_joints) == expected - wheels


def test_a_wheel_leg_stands_on_its_wheel_with_the_axle_level(
    wheel_leg_simulator: Simulator,
) -> None:
    """In the nominal pose the ankle cancels the tibia's pitch, the wheel's bottom is at the
    feet's depth, and its axle (the drive's axis) is horizontal."""
    simulator = wheel_leg_simulator
    design = simulator.space.parse("hhhhhh")
    robot = simulator.load_robot(design)
    controller = simulator.controller
    assert isinstance(controller, ScriptedController)
    controller.reset(robot.description.modules)
    nominal = controller.nominal()
    for module_index in range(6):
        _hip, shoulder, knee, ankle = nominal.positions[4 * module_index : 4 * module_index + 4]
        assert ankle == pytest.approx(-(shoulder + knee))
    client = simulator.client
    client.resetBasePositionAndOrientation(robot.body, (0, 0, 1.0), (0, 0, 0, 1))
    for joint, angle in zip(robot.position_joints, nominal.positions, strict=True):
        client.resetJointState(robot.body, joint, angle)
    standing = controller.standing_height()
    for joint in robot.velocity_joints:
        state = client.getLinkState(robot.body, joint, computeForwardKinematics=True)
        centre, orientation = state[4], state[5]
        axis = client.getJointInfo(robot.body, joint)[13]  # in the wheel's frame
        world_axis = np.array(client.getMatrixFromQuaternion(orientation)).reshape(3, 3) @ axis
        assert abs(world_axis[2]) < 1e-6
        bottom = centre[2] - simulator.robot_config.wheel.wheel_radius
        assert bottom == pytest.approx(1.0 - standing, abs=1e-6)


def test_bench_wheel_leg_measures_every_way_on_every_class(tmp_path: Path) -> None:
    from designrl.apps.bench.wheel_leg import CLASSES, WITH_WHEEL_LEGS, bench_wheel_leg
    from designrl.sim.control import WHEEL_LEG_GAITS

    config = load_config(["trials=1", "sim.control_steps=20", f"evaluation.output_dir={tmp_path}"])
    figures = bench_wheel_leg(config)
    expected = {"lll", "www"} | {f"{d}/{way}" for d in WITH_WHEEL_LEGS for way in WHEEL_LEG_GAITS}
    assert set(figures["table"]) == set(CLASSES)
    for rows in figures["table"].values():
        assert set(rows) == expected
    assert figures["best_way"] in WHEEL_LEG_GAITS
    assert set(figures["mean_over_wheel_leg_designs"]) == set(WHEEL_LEG_GAITS)
    assert Path(figures["plot"]).stat().st_size > 10_000
