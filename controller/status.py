"""Step status, carried in every step result and shown in the teleop HUD."""

from __future__ import annotations

from enum import Enum


class Status(str, Enum):
    """What the controller did this step (MoveIt Servo's status codes, and ours)."""

    TRACKING = "tracking"
    """Following the command with no limit active."""
    DECELERATING_TOWARD_SINGULARITY = "decelerating toward singularity"
    HALTED_AT_SINGULARITY = "halted at singularity"
    LEAVING_SINGULARITY = "decelerating while leaving singularity"
    AT_JOINT_LIMIT = "at joint limit"
    NEAR_COLLISION = "near collision"
    HALTED_FOR_COLLISION = "halted for collision"
    COMMAND_TIMEOUT = "command timed out"
    QP_FAILED = "QP failed (safe hold)"
    INVALID_COMMAND = "invalid command (safe hold)"
    HOMING = "returning home"

    def __str__(self) -> str:
        return self.value
