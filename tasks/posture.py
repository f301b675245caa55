"""Posture toward home: the null-space objective of the QP."""

from __future__ import annotations

import mink
import numpy as np

from controller.robot import Robot


def make_posture_task(robot: Robot, cost: float = 1e-2, gain: float = 1.0) -> mink.PostureTask:
    """A ``mink.PostureTask`` toward ``robot.q_home`` on the arm joints only.

    Args:
        robot: The robot.
        cost: Weight of the posture residual [1/rad] relative to the TCP frame task;
            small, so that it acts in the task's null space and never visibly resists
            commanded motion.
        gain: Fraction of the posture error to close per step, in [0, 1].

    """
    cost_nv = np.zeros(robot.model.nv)
    cost_nv[robot.dof_idx] = cost
    task = mink.PostureTask(robot.model, cost=cost_nv, gain=gain)
    task.set_target(robot.q_home)
    return task
