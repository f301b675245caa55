"""The last guard before a real arm: every command clipped to the arm's published limits.

The same bounds the QP is built with (``tasks.AccelerationLimit``: velocity, acceleration,
braking toward the position limits, and Franka's position-dependent velocity and jerk
limits where the registry gives them), applied to whatever the controller sends. For the
QP it is a no-op; for plain DLS on a real arm it is what keeps the stream legal.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from controller import Robot
from tasks.acceleration_limit import AccelerationLimit


@dataclass
class _Joints:
    """What ``AccelerationLimit.box_bounds`` reads of a configuration: ``data.qpos``."""

    qpos: np.ndarray

    @property
    def data(self) -> _Joints:
        """Itself, in the place of a configuration's ``MjData``."""
        return self


class LimitFilter:
    """Clip arm joint velocities [rad/s] to the robot's limits, step by step."""

    def __init__(self, robot: Robot):
        profile = robot.spec.velocity_profile
        self.robot = robot
        self.limit = AccelerationLimit(
            robot,
            max_stopping_distance=robot.spec.max_stopping_distance,
            velocity_profile=None
            if profile is None
            else tuple(
                np.array(x, float)
                for x in (profile.dq_offset, profile.ddq_dec, profile.q_low, profile.q_up)
            ),
            j_max=None if robot.spec.j_max is None else np.array(robot.spec.j_max),
        )
        self.clipped_steps = 0
        """Steps where the command had to be changed."""

    def reset(self, qdot_arm: np.ndarray | None = None) -> None:
        """Start from rest (or from ``qdot_arm``)."""
        self.limit.set_previous_velocity(
            np.zeros(self.robot.n_arm) if qdot_arm is None else qdot_arm
        )

    def __call__(self, q: np.ndarray, qdot_arm: np.ndarray, dt: float) -> np.ndarray:
        """The arm velocity to send for configuration ``q`` (nq,)."""
        lo, hi = self.limit.box_bounds(_Joints(q), dt)
        v = np.clip(qdot_arm, lo / dt, hi / dt)
        v = np.clip(v, -self.robot.v_max, self.robot.v_max)
        self.clipped_steps += bool(np.any(np.abs(v - qdot_arm) > 1e-12))
        self.limit.set_previous_velocity(v, dt)
        return v
