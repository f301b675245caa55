r"""The mink QP differential-IK controller.

Each step solves

.. math::

    \min_{\Delta q} \tfrac12 \Delta q^T H \Delta q + c^T \Delta q
    \quad \text{s.t.} \quad G \Delta q \le h, \; \Delta q_{\text{fingers}} = 0

built by ``mink.build_ik`` from a ``FrameTask`` on the TCP, a ``PostureTask``
toward home and the ``ConfigurationLimit`` / ``VelocityLimit`` limits. mink's
Hessian is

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

import mink
import numpy as np
from mink import SE3

from tasks.limits import make_joint_limits
from tasks.posture import make_posture_task
from tasks.twist_target import Leash

from .base import Controller, SolveOutput
from .exceptions import InvalidParameterError
from .qp_backends import make_backend
from .robot import Robot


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
        self.backend = make_backend(p.solver)
        nv = robot.model.nv
        self._box_lo = np.full(nv, -np.inf)
        self._box_hi = np.full(nv, np.inf)
        super().__init__(robot, leash)

    @property
    def solver(self) -> str:
        """Name of the QP backend."""
        return self.params.solver

    def _on_reset(self) -> None:
        self.backend.reset()

    def _update_box(self, dt: float) -> None:
        """Box of arm displacements allowed by position and velocity limits [rad]."""
        r = self.robot
        q_arm = self.configuration.q[r.qpos_idx]
        v = r.v_max * dt
        self._box_lo[r.dof_idx] = np.maximum(r.q_min - q_arm, -v)
        self._box_hi[r.dof_idx] = np.minimum(r.q_max - q_arm, v)

    def _solve(self, jac_world: np.ndarray, T_world_tcp: SE3, dt: float) -> SolveOutput:
        self.frame_task.set_target(self.target.T_world_target)
        problem = mink.build_ik(
            self.configuration,
            self.tasks,
            dt,
            damping=self.params.damping,
            limits=self.limits,
            constraints=self.constraints,
        )
        x = self.backend.solve(problem)
        if x is None:
            return SolveOutput(np.zeros(self.robot.model.nv), False)
        self._update_box(dt)
        lo = np.minimum(self._box_lo, 0.0)
        hi = np.maximum(self._box_hi, 0.0)
        return SolveOutput(np.clip(x, lo, hi), True)
