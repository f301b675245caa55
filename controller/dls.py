"""The textbook closed-form damped-least-squares baseline."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from mink import SE3

from tasks.twist_target import Leash

from .base import Controller, SolveOutput
from .exceptions import InvalidParameterError
from .kinematics import pose_error_world
from .robot import Robot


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

    def __init__(self, robot: Robot, leash: Leash | None = None, **params: float | bool):
        self.params = DLSParams(**params)  # type: ignore[arg-type]
        self._eye6 = np.eye(6)
        super().__init__(robot, leash)

    def _solve(self, jac_world: np.ndarray, T_world_tcp: SE3, dt: float) -> SolveOutput:
        robot = self.robot
        p = self.params
        e = pose_error_world(self.target.T_world_target, T_world_tcp)
        jjt = jac_world @ jac_world.T
        jjt.flat[::7] += p.damping**2
        dq_arm = jac_world.T @ np.linalg.solve(jjt, e)
        if p.nullspace_gain > 0.0:
            q_arm = self.configuration.q[robot.qpos_idx]
            q_home = robot.q_home[robot.qpos_idx]
            projector = np.eye(robot.n_arm) - np.linalg.pinv(jac_world, rcond=1e-10) @ jac_world
            dq_arm = dq_arm + projector @ (-p.nullspace_gain * (q_arm - q_home)) * dt
        dq = np.zeros(robot.model.nv)
        dq[robot.dof_idx] = dq_arm
        if p.clip_to_limits:
            q_arm = self.configuration.q[robot.qpos_idx]
            dq[robot.dof_idx] = np.clip(q_arm + dq_arm, robot.q_min, robot.q_max) - q_arm
        return SolveOutput(dq, True)
