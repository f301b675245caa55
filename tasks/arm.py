"""What the tasks and limits need to know about an arm: a structural type.

``controller.Robot`` satisfies it; the tasks never import ``controller`` (the
dependency points down: ``controller`` composes ``tasks``).
"""

from __future__ import annotations

from typing import Protocol

import mujoco
import numpy as np


class Arm(Protocol):
    """A compiled model with its arm joints, home and limits.

    Arrays of shape (n_arm,) are ordered like ``arm_joints``; angles in [rad].
    """

    name: str
    model: mujoco.MjModel
    arm_joints: tuple[str, ...]
    qpos_idx: np.ndarray
    """qpos addresses of the arm joints."""
    qpos_sel: slice | np.ndarray
    """The same, as a slice (a view, no copy) when contiguous."""
    dof_idx: np.ndarray
    """dof (qvel) addresses of the arm joints."""
    q_home: np.ndarray
    """Full home configuration, shape (nq,)."""
    q_min: np.ndarray
    q_max: np.ndarray
    v_max: np.ndarray
    """Joint velocity limits [rad/s]."""
    a_max: np.ndarray
    """Joint acceleration limits [rad/s^2]."""
