"""Tasks and limits of the differential-IK problem."""

from .limits import make_joint_limits
from .posture import make_posture_task
from .twist_target import Leash, TwistTarget

__all__ = ["Leash", "TwistTarget", "make_joint_limits", "make_posture_task"]
