"""The kinematic plant: the IK's configuration written to a copy of the model (the lab's loop)."""

from __future__ import annotations

import mujoco
import numpy as np

from .base import Plant


class KinematicPlant(Plant):
    """``qpos = q`` and ``mj_kinematics`` (only poses are displayed)."""

    mode = "kinematic"

    def reset(self, q: np.ndarray) -> None:
        """Put the model at ``q``."""
        self.data.qpos[:] = q
        self.data.qvel[:] = 0.0
        mujoco.mj_forward(self.model, self.data)

    def apply(self, q: np.ndarray, qdot: np.ndarray, dt: float, gripper_closed: bool) -> None:
        """Write the reference configuration."""
        self.data.qpos[:] = q
        mujoco.mj_kinematics(self.model, self.data)
