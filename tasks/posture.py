"""Posture toward home: the null-space objective of the QP."""

from __future__ import annotations

import mink
import mujoco
import numpy as np
from numba import types

from .arm import Arm
from .jit import VECTOR_IN, compiled


@compiled(types.float64[::1](VECTOR_IN, VECTOR_IN, VECTOR_IN, types.float64))
def _weighted_error(qpos, q_target, cost, gain):
    """``cost * (-gain * (qpos - q_target))`` elementwise in numpy's order (a new array):
    mink's weighted posture error where ``q - q*`` is a plain difference.
    """
    if q_target.size != qpos.size or cost.size != qpos.size:
        raise ValueError("the posture error takes qpos, a target and a cost of one size")
    out = np.empty(qpos.size)
    minus_gain = -gain
    for k in range(qpos.size):
        out[k] = cost[k] * (minus_gain * (qpos[k] - q_target[k]))
    return out


class ArmPostureTask(mink.PostureTask):
    """``mink.PostureTask`` with its constant Jacobian built once.

    The identity Jacobian and its cost-weighted form are cached; the residual follows
    mink's ``Task._weighted_residual``.
    """

    def __init__(self, model, cost, gain: float = 1.0, lm_damping: float = 0.0):
        super().__init__(model, cost=cost, gain=gain, lm_damping=lm_damping)
        # Hinge and slide joints only (every supported arm): q - q* is mj_differentiatePos.
        scalar = {int(mujoco.mjtJoint.mjJNT_HINGE), int(mujoco.mjtJoint.mjJNT_SLIDE)}
        self._vector_space = model.nq == model.nv and all(int(t) in scalar for t in model.jnt_type)
        jac = super().compute_jacobian(mink.Configuration(model))
        jac.setflags(write=False)
        self._jacobian = jac
        weighted = self.cost[:, None] * jac
        weighted.setflags(write=False)
        self._weighted_jacobian = weighted

    def compute_jacobian(self, configuration: mink.Configuration) -> np.ndarray:
        """The posture Jacobian, identity on the non-floating dofs (read-only)."""
        return self._jacobian

    def set_cost(self, cost) -> None:
        """Set the cost and refresh the cached weighted Jacobian."""
        super().set_cost(cost)
        if hasattr(self, "_jacobian"):
            weighted = self.cost[:, None] * self._jacobian
            weighted.setflags(write=False)
            self._weighted_jacobian = weighted

    def compute_error(self, configuration: mink.Configuration) -> np.ndarray:
        """``q - q*`` where every joint is a hinge or slide (mink's ``q (-) q*`` otherwise)."""
        if self._vector_space and self.target_q is not None:
            return configuration.data.qpos - self.target_q
        return super().compute_error(configuration)

    def compute_qp_residual(
        self, configuration: mink.Configuration
    ) -> tuple[np.ndarray, np.ndarray, float]:
        """(cost * J, cost * (-gain * e), lm_damping * |cost * gain * e|^2), as mink's Task
        (the same object ``cost * J`` every call, until ``set_cost``).
        """
        if self._vector_space and self.target_q is not None:  # one compiled loop
            weighted_error = _weighted_error(
                configuration.data.qpos, self.target_q, self.cost, float(self.gain)
            )
        else:
            weighted_error = self.cost * (-self.gain * self.compute_error(configuration))
        mu = self.lm_damping * float(weighted_error @ weighted_error) if self.lm_damping else 0.0
        return self._weighted_jacobian, weighted_error, mu


def make_posture_task(robot: Arm, cost: float = 1e-2, gain: float = 1.0) -> ArmPostureTask:
    """A posture task toward ``robot.q_home`` on the arm joints only.

    Args:
        robot: The robot.
        cost: Weight of the posture residual [1/rad] relative to the TCP frame task;
            small, so that it acts in the task's null space and never visibly resists
            commanded motion.
        gain: Fraction of the posture error to close per step, in [0, 1].

    """
    cost_nv = np.zeros(robot.model.nv)
    cost_nv[robot.dof_idx] = cost
    task = ArmPostureTask(robot.model, cost=cost_nv, gain=gain)
    task.set_target(robot.q_home)
    return task
