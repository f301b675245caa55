"""The result of one controller step."""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
from mink import SE3

from .status import Status


@dataclass(slots=True)
class StepResult:
    """Outcome and metrics of one differential-IK step (a plain record: a frozen
    dataclass cost 2.5 us of every 50-90 us step to build).

    Conditioning metrics are of the 6xN TCP Jacobian ``[jacp; jacr]`` (arm columns)
    at the configuration the step started from (the Jacobian the step used).
    """

    q: np.ndarray
    """New configuration, shape (nq,)."""
    qdot: np.ndarray
    """Joint velocity applied over the step [rad/s], shape (nv,)."""
    status: Status
    target_wxyz_xyz: np.ndarray
    """Twist-commanded TCP target after this step, as mink's ``wxyz_xyz`` (7,)."""
    cond: float
    sigma_min: float
    manipulability: float
    pos_error: float
    """Distance TCP to target after the step [m]."""
    rot_error: float
    """Angle TCP to target after the step [rad]."""
    limit_margin: float
    """Smallest distance of an arm joint to its limit after the step [rad]; < 0 violated."""
    vel_ratio: float
    """max_i |qdot_i| / v_max_i over the arm joints."""
    solve_time: float
    """Wall time of the whole step [s]."""
    twist_applied: np.ndarray
    """Twist [v; w] (m/s, rad/s, world axes) that drove the target this step."""
    command_clipped: bool = False
    """True if the command exceeded the Cartesian speed limits and was scaled down."""
    limited_joints: tuple[str, ...] = ()
    """Arm joints at (within ``limit_tolerance`` of) a position limit."""
    unavailable_axes: np.ndarray = field(default_factory=lambda: np.zeros((0, 3)))
    """World axes (k, 3) of commanded rotations the arm cannot make at this pose
    (arms with fewer than 6 joints; empty otherwise)."""

    @property
    def target(self) -> SE3:
        """Twist-commanded TCP target ``T_world_target`` after this step."""
        return SE3(wxyz_xyz=self.target_wxyz_xyz)
