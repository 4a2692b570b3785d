"""Commands held to the actuators' rated speeds, whatever a controller asks for."""

from __future__ import annotations

import numpy as np
from hypothesis import given
from hypothesis import strategies as st

from designrl.sim.control import ActuatorLimits, JointCommands

angles = st.lists(st.floats(-10, 10), min_size=3, max_size=3)


@given(
    st.lists(angles, min_size=1, max_size=20),
    st.lists(st.floats(-100, 100), min_size=2, max_size=2),
)
def test_no_target_moves_faster_than_its_joint_can(
    targets: list[list[float]], wheels: list[float]
) -> None:
    steps = np.array([0.75, 0.5, 0.25])
    limits = ActuatorLimits(
        steps, np.array([15.0, 15.0]), JointCommands([0.0, 0.0, 0.0], [0.0, 0.0])
    )
    previous = np.zeros(3)
    for target in targets:
        held = limits.hold(JointCommands(target, wheels))
        moved = np.abs(np.array(held.positions) - previous)
        assert np.all(moved <= steps + 1e-12)
        assert all(abs(v) <= 15.0 for v in held.velocities)
        previous = np.array(held.positions)


def test_commands_within_the_limits_pass_bit_for_bit() -> None:
    start = JointCommands([0.1, -0.2], [3.0])
    limits = ActuatorLimits(np.array([1.0, 1.0]), np.array([15.0]), start)
    asked = JointCommands([0.1 + 1 / 3, -0.2 - 0.7], [14.999])
    assert limits.hold(asked) == asked
    assert limits.hold(JointCommands([5.0, -0.9], [40.0])) == JointCommands(
        [0.1 + 1 / 3 + 1.0, -0.9], [15.0]
    )
