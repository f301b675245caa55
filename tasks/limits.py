"""Joint position and velocity limits as mink limits."""

from __future__ import annotations

import mink

from .arm import Arm


def make_joint_limits(
    robot: Arm, position_gain: float = 0.95
) -> list[mink.ConfigurationLimit | mink.VelocityLimit]:
    """Position limits from the model and datasheet velocity limits on the arm joints.

    Args:
        robot: The robot.
        position_gain: ``ConfigurationLimit`` gain in (0, 1]: the fraction of the
            remaining distance to a limit a joint may cover in one step.

    """
    velocities = dict(zip(robot.arm_joints, robot.v_max.tolist(), strict=True))
    return [
        mink.ConfigurationLimit(robot.model, gain=position_gain),
        mink.VelocityLimit(robot.model, velocities),
    ]
