"""What a controller senses in a trial (``designrl.sim.control.Sensors``), read from the
PyBullet client on request: the scripted controller asks for nothing, so it pays nothing."""

from __future__ import annotations

import math
from typing import Any

import numpy as np

from designrl.sim.control import BodyMotion, JointReadings
from designrl.sim.terrain import HeightMap


class TrialSensors:
    """The robot's body and joints as PyBullet has them now, and the ground from the
    course's height map (what a robot's terrain sensing would see)."""

    def __init__(
        self,
        client: Any,
        body: int,
        position_joints: list[int],
        velocity_joints: list[int],
        height_map: HeightMap | None,
        floor: float,
    ) -> None:
        self._client = client
        self._body = body
        self._positions = len(position_joints)
        self._joints = position_joints + velocity_joints
        self._height_map = height_map
        self._floor = floor

    def body_motion(self) -> BodyMotion:
        client, body = self._client, self._body
        (_, _, z), orientation = client.getBasePositionAndOrientation(body)
        roll, pitch, yaw = client.getEulerFromQuaternion(orientation)
        (vx, vy, _), (_, _, yaw_rate) = client.getBaseVelocity(body)
        cos_yaw, sin_yaw = math.cos(yaw), math.sin(yaw)
        return BodyMotion(
            roll,
            pitch,
            z,
            cos_yaw * vx + sin_yaw * vy,
            -sin_yaw * vx + cos_yaw * vy,
            yaw_rate,
        )

    def joints(self) -> JointReadings:
        states = self._client.getJointStates(self._body, self._joints)
        n = self._positions
        return JointReadings(
            np.array([state[0] for state in states[:n]]),
            np.array([state[1] for state in states[:n]]),
            np.array([state[1] for state in states[n:]]),
        )

    def ground_heights(self, x: np.ndarray, y: np.ndarray) -> np.ndarray:
        """Height of the cell under each point, never below the floor (which goes on past
        the map's edges)."""
        if self._height_map is None:
            return np.full(np.shape(x), self._floor)
        return np.asarray(np.maximum(self._height_map.heights_at(x, y, self._floor), self._floor))
