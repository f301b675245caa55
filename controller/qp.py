r"""The mink QP differential-IK controller.

Each step solves

.. math::

    \min_{\Delta q} \tfrac12 \Delta q^T H \Delta q + c^T \Delta q
    \quad \text{s.t.} \quad G \Delta q \le h, \; \Delta q_{\text{fingers}} = 0

from a ``mink.FrameTask`` on the TCP, a ``mink.PostureTask`` toward home, and the
``mink.ConfigurationLimit`` / ``mink.VelocityLimit`` limits (the problem
``mink.build_ik`` builds; :mod:`controller.arm_qp` assembles it without per-step
waste). mink's Hessian is

.. math::

    H = \sum_i J_i^T W_i^2 J_i + \big(d + \textstyle\sum_i \mu_i \lVert W_i e_i \rVert^2\big) I

with ``d = damping`` (``solve_ik(damping=...)``) and ``mu_i = lm_damping`` of task
``i`` (``FrameTask(lm_damping=...)``). With unit costs, no posture and no limits the
minimiser is :math:`\Delta q = -J^T (J J^T + d I)^{-1} e`, the closed-form DLS step
with :math:`\lambda^2 = d` (mink's body-frame ``J``, ``e``; the sign is mink's error
convention). ``lm_damping`` adds :math:`\mu \lVert e \rVert^2` on top: a lambda^2
that grows only while the target is far (it vanishes in ordinary tracking, where
``|e|`` is one step's motion).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import TYPE_CHECKING

import mink
import numpy as np
from mink import SE3

from .arm_qp import ArmQPBuilder
from .base import Controller, SolveOutput
from .exceptions import InvalidParameterError
from .qp_backends import make_backend
from .robot import Robot

if TYPE_CHECKING:
    from tasks.twist_target import Leash


@dataclass(frozen=True)
class QPParams:
    """Parameters of the mink QP step."""

    solver: str = "daqp"
    """QP backend: "daqp", "osqp" (persistent, warm-started) or any qpsolvers name."""
    damping: float = 0.05**2
    """Global LM damping d = lambda^2 (default: the Day 3 lab's lambda = 0.05)."""
    lm_damping: float = 1.0
    """FrameTask LM damping mu (unitless): adds mu |W e|^2 to the diagonal."""
    position_cost: float = 1.0
    """FrameTask position cost [1/m]."""
    orientation_cost: float = 1.0
    """FrameTask orientation cost [1/rad]."""
    posture_cost: float = 1e-2
    """PostureTask cost [1/rad] (0 disables the task)."""
    position_gain: float = 0.95
    """ConfigurationLimit gain in (0, 1]."""

    def __post_init__(self) -> None:
        for name in ("damping", "lm_damping", "position_cost", "orientation_cost", "posture_cost"):
            value = getattr(self, name)
            if not (np.isfinite(value) and value >= 0.0):
                raise InvalidParameterError(f"QP {name} must be a finite number >= 0, got {value}")
        if not 0.0 < self.position_gain <= 1.0:
            raise InvalidParameterError("QP position_gain must be in (0, 1]")


class QPController(Controller):
    """Differential IK as a mink QP; limit-safe by construction.

    A failed or non-finite solve yields status ``QP_FAILED`` and a zero-velocity
    step, never an exception. As a final guard, the solution is projected onto the
    box of the joint position and velocity limits (a no-op for an exact solver; it
    removes the tolerance-sized violations a first-order solver like OSQP can leave).
    """

    name = "qp"

    def __init__(
        self,
        robot: Robot,
        solver: str = "daqp",
        leash: Leash | None = None,
        limits: list[mink.Limit] | None = None,
        **params: float,
    ):
        from tasks.limits import make_joint_limits  # tasks imports controller: import late
        from tasks.posture import make_posture_task

        self.params = QPParams(solver=solver, **params)
        p = self.params
        self.frame_task = mink.FrameTask(
            robot.tcp_site,
            "site",
            position_cost=p.position_cost,
            orientation_cost=p.orientation_cost,
            lm_damping=p.lm_damping,
        )
        self.tasks: list[mink.Task] = [self.frame_task]
        if p.posture_cost > 0.0:
            self.tasks.append(make_posture_task(robot, p.posture_cost))
        self.limits = make_joint_limits(robot, p.position_gain) if limits is None else limits
        frozen = sorted(set(range(robot.model.nv)) - set(robot.dof_idx.tolist()))
        self.constraints = [mink.DofFreezingTask(robot.model, frozen)] if frozen else []
        """Equality constraints for ``mink.build_ik`` (the reference formulation)."""
        self.builder = ArmQPBuilder(robot, self.tasks, self.limits, p.damping)
        self.backend = make_backend(p.solver)
        self._dq = np.zeros(robot.model.nv)
        super().__init__(robot, leash)

    @property
    def solver(self) -> str:
        """Name of the QP backend."""
        return self.params.solver

    def _on_reset(self) -> None:
        self.backend.reset()

    def _solve(self, p_tcp: np.ndarray, quat_tcp: np.ndarray, dt: float) -> SolveOutput:
        target = self.target
        self.frame_task.set_target(SE3(wxyz_xyz=np.concatenate([target.quat, target.p])))
        qp = self.builder.build(self.configuration, dt)
        jac = self.configuration.get_frame_jacobian(self.robot.tcp_site, "site")
        jac_arm = jac[:, self._arm]
        x = self.backend.solve(qp)
        if x is None:
            return SolveOutput(self._dq, False, jac_arm)
        dq = self._dq.copy()
        # Final guard: the bounds themselves (exact solvers already satisfy them).
        dq[self._arm] = np.clip(x, np.minimum(qp.lb, 0.0), np.maximum(qp.ub, 0.0))
        return SolveOutput(dq, True, jac_arm)
