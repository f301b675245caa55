"""The textbook closed-form damped-least-squares baseline."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy.linalg import lapack

from tasks.rotations import quat_error
from tasks.twist_target import Leash

from .base import Controller, SolveOutput
from .exceptions import InvalidParameterError
from .params import build_params
from .robot import Robot
from .singularity import SingularityParams


@dataclass(frozen=True)
class DLSParams:
    """Parameters of the closed-form DLS step."""

    damping: float = 0.05
    """DLS lambda (the Day 3 lab's ``DAMPING``); enters as lambda^2 I."""
    nullspace_gain: float = 0.0
    """k [1/s] of the null-space posture term (I - J^+ J)(-k (q - q_home)); 0 = off."""
    clip_to_limits: bool = False
    """Clip q to the joint position limits after each step (post hoc)."""

    def __post_init__(self) -> None:
        if not (np.isfinite(self.damping) and self.damping >= 0.0):
            raise InvalidParameterError(f"DLS damping (lambda) must be >= 0, got {self.damping}")
        if not (np.isfinite(self.nullspace_gain) and self.nullspace_gain >= 0.0):
            raise InvalidParameterError(f"null-space gain must be >= 0, got {self.nullspace_gain}")


class DLSController(Controller):
    r"""Closed-form DLS: :math:`\Delta q = J^T (J J^T + \lambda^2 I)^{-1} e`.

    ``J`` is the world-aligned 6xN arm Jacobian ``[jacp; jacr]`` from ``mj_jacSite``
    and ``e = [p_target - p_tcp; log(R_target R_tcp^T)]`` the world-aligned pose error
    to the twist-commanded target [m, rad]. No limits are enforced (that is the point
    of the baseline); options add the Day 3 lab's null-space posture term and post-hoc
    clipping, both off by default.
    """

    name = "dls"

    def __init__(
        self,
        robot: Robot,
        leash: Leash | None = None,
        singularity: SingularityParams | str | None = None,
        command_timeout: float = 0.1,
        **params: float | bool,
    ):
        """Build the baseline; ``params`` are :class:`DLSParams` fields. Singularity
        slowdown is off by default (pass ``SingularityParams()``, or "robot" for the
        registry entry's thresholds, to turn it on).
        """
        self.params = build_params(DLSParams, "DLS", **params)
        self._lambda2_eye = self.params.damping**2 * np.eye(6)
        self._e = np.empty(6)
        self._dq = np.zeros(robot.model.nv)
        super().__init__(robot, leash, singularity, command_timeout)

    def _solve(
        self, jac: np.ndarray, p_tcp: np.ndarray, quat_tcp: np.ndarray, dt: float
    ) -> SolveOutput:
        robot, p = self.robot, self.params
        e = self._e
        e[:3] = self.target.p - p_tcp
        e[3:] = quat_error(self.target.quat, quat_tcp)
        _, y, info = lapack.dposv(jac @ jac.T + self._lambda2_eye, e)  # SPD solve
        if info != 0:  # lambda = 0 at an exact singularity: J J^T is not positive definite
            y = np.linalg.lstsq(jac @ jac.T, e, rcond=None)[0]
        dq_arm = jac.T @ y
        if p.nullspace_gain > 0.0:
            q_arm = self._qpos[robot.qpos_idx]
            q_home = robot.q_home[robot.qpos_idx]
            projector = np.eye(robot.n_arm) - np.linalg.pinv(jac, rcond=1e-10) @ jac
            dq_arm = dq_arm + projector @ (-p.nullspace_gain * (q_arm - q_home)) * dt
        if p.clip_to_limits:
            q_arm = self._qpos[robot.qpos_idx]
            dq_arm = np.clip(q_arm + dq_arm, robot.q_min, robot.q_max) - q_arm
        dq = self._dq.copy()
        dq[robot.dof_idx] = dq_arm
        return SolveOutput(dq, True)
