"""What both controllers share: state, the twist target, the step pipeline, metrics."""

from __future__ import annotations

import abc
import time
from dataclasses import dataclass

import mink
import numpy as np
from mink import SE3

from tasks.twist_target import Leash, TwistTarget

from .exceptions import InvalidCommandError, InvalidParameterError
from .kinematics import jacobian_metrics, site_pose, tcp_jacobian
from .result import StepResult
from .robot import Robot
from .status import Status


@dataclass(frozen=True)
class SolveOutput:
    """What a controller's solve returns for one step."""

    dq: np.ndarray
    """Joint displacement over the step [rad], shape (nv,)."""
    ok: bool
    """False if the solve failed (the step then holds still)."""


def clip_twist(
    twist_world: np.ndarray, v_lin_max: float, v_ang_max: float
) -> tuple[np.ndarray, bool]:
    """Scale a twist down uniformly so |v| <= v_lin_max [m/s] and |w| <= v_ang_max [rad/s]."""
    scale = 1.0
    v = float(np.linalg.norm(twist_world[:3]))
    w = float(np.linalg.norm(twist_world[3:]))
    if v > v_lin_max:
        scale = v_lin_max / v
    if w > v_ang_max:
        scale = min(scale, v_ang_max / w)
    if scale < 1.0:
        return twist_world * scale, True
    return twist_world, False


class Controller(abc.ABC):
    """A differential-IK controller stepping a kinematic configuration.

    The controller owns a ``mink.Configuration`` (its own ``MjData``) and a
    :class:`~tasks.twist_target.TwistTarget`. It starts at ``robot.q_home`` so a
    ``step`` before any ``reset`` is defined (it steps from home).

    Bad input policy: a twist of the wrong shape raises ``InvalidCommandError`` (a
    programming error); a twist or ``dt`` that is NaN/inf, or ``dt <= 0``, makes the
    step a *safe hold*: zero joint velocity, the target re-anchored to the TCP, status
    ``INVALID_COMMAND``. ``dt`` above ``max_dt`` is clamped to ``max_dt``. A twist faster
    than the robot's Cartesian limits is scaled down and flagged ``command_clipped``.
    """

    name: str = "controller"
    max_dt: float = 0.1
    """Largest step duration integrated at once [s]."""
    limit_tolerance: float = 0.01
    """A joint closer than this to a position limit counts as "at joint limit" [rad]."""

    def __init__(self, robot: Robot, leash: Leash | None = None):
        self.robot = robot
        self.configuration = mink.Configuration(robot.model)
        self.target = TwistTarget(leash)
        self._jac_full = np.empty((6, robot.model.nv))
        self.reset(robot.q_home)

    # -- state ---------------------------------------------------------------------
    @property
    def q(self) -> np.ndarray:
        """Current configuration (a copy), shape (nq,)."""
        return self.configuration.q.copy()

    @property
    def T_world_tcp(self) -> SE3:
        """Current TCP pose."""
        return site_pose(self.configuration.data, self.robot.tcp_site_id)

    def reset(self, q: np.ndarray, target: SE3 | None = None) -> None:
        """Set the configuration (nq,) and the target (default: the TCP pose at ``q``)."""
        q = np.asarray(q, dtype=float)
        if q.shape != (self.robot.model.nq,) or not np.all(np.isfinite(q)):
            raise InvalidParameterError(
                f"reset needs a finite configuration of shape ({self.robot.model.nq},), "
                f"got shape {q.shape}"
            )
        self.configuration.update(q)
        self.target.reset(self.T_world_tcp if target is None else target)
        self._on_reset()

    def _on_reset(self) -> None:
        """Hook for subclasses to clear per-run state (warm starts, previous velocity)."""

    def set_gripper(self, finger_qpos: float) -> None:
        """Set the finger joints' position [m] (they are not moved by the IK)."""
        idx = self.robot.gripper_qpos_idx
        if len(idx):
            q = self.configuration.q.copy()
            q[idx] = finger_qpos
            self.configuration.update(q)

    def move_toward(self, q_goal: np.ndarray, dt: float, speed_fraction: float = 0.3) -> StepResult:
        """Move the arm joints straight toward ``q_goal`` at <= speed_fraction * v_max.

        Used to return home smoothly; the target follows the TCP so tracking resumes
        without a jump. Status ``HOMING`` until the goal is reached.
        """
        t0 = time.perf_counter()
        robot = self.robot
        jac_world = self.tcp_jacobian()
        q = self.configuration.q.copy()
        dt = min(float(dt), self.max_dt) if np.isfinite(dt) and dt > 0 else 0.0
        step_max = speed_fraction * robot.v_max * dt
        dq_arm = np.clip(q_goal[robot.qpos_idx] - q[robot.qpos_idx], -step_max, step_max)
        q[robot.qpos_idx] += dq_arm
        self.configuration.update(q)
        self.target.reset(self.T_world_tcp)
        qdot = np.zeros(robot.model.nv)
        if dt > 0:
            qdot[robot.dof_idx] = dq_arm / dt
        done = bool(np.all(np.abs(dq_arm) < 1e-9))
        return self._result(
            qdot, dt, Status.TRACKING if done else Status.HOMING, jac_world, np.zeros(6), False, t0
        )

    def tcp_jacobian(self) -> np.ndarray:
        """World-aligned TCP Jacobian [jacp; jacr] at the current q, shape (6, n_arm)."""
        return tcp_jacobian(
            self.robot.model,
            self.configuration.data,
            self.robot.tcp_site_id,
            self.robot.dof_idx,
            self._jac_full,
        )

    # -- the step --------------------------------------------------------------------
    @abc.abstractmethod
    def _solve(self, jac_world: np.ndarray, T_world_tcp: SE3, dt: float) -> SolveOutput:
        """Compute this step's joint displacement toward ``self.target``."""

    def step(self, twist_world: np.ndarray, dt: float) -> StepResult:
        """Advance the target by ``twist_world`` over ``dt`` [s] and take one IK step.

        Args:
            twist_world: ``[vx, vy, vz, wx, wy, wz]`` in [m/s] and [rad/s], world axes,
                linear velocity of the TCP point.
            dt: Step duration [s].

        """
        t0 = time.perf_counter()
        twist = np.asarray(twist_world, dtype=float)
        if twist.shape != (6,):
            raise InvalidCommandError(f"twist must have shape (6,), got {twist.shape}")
        T_tcp = self.T_world_tcp
        jac_world = self.tcp_jacobian()
        nv = self.robot.model.nv
        if not (np.all(np.isfinite(twist)) and np.isfinite(dt) and dt > 0.0):
            self.target.reset(T_tcp)
            return self._result(
                np.zeros(nv), 1.0, Status.INVALID_COMMAND, jac_world, np.zeros(6), False, t0
            )
        dt = min(float(dt), self.max_dt)
        twist, clipped = clip_twist(twist, *self.robot.v_cartesian_max)
        self.target.advance(twist, dt, T_tcp)
        try:
            out = self._solve(jac_world, T_tcp, dt)
        except Exception:
            out = SolveOutput(np.zeros(nv), False)
        dq = out.dq
        if not out.ok or not np.all(np.isfinite(dq)):
            self.target.reset(T_tcp)
            return self._result(np.zeros(nv), dt, Status.QP_FAILED, jac_world, twist, clipped, t0)
        qdot = dq / dt
        self.configuration.integrate_inplace(qdot, dt)
        return self._result(qdot, dt, None, jac_world, twist, clipped, t0)

    def _result(
        self,
        qdot: np.ndarray,
        dt: float,
        status: Status | None,
        jac_world: np.ndarray,
        twist: np.ndarray,
        clipped: bool,
        t0: float,
    ) -> StepResult:
        robot = self.robot
        q = self.configuration.q.copy()
        margins = robot.arm_limit_margin(q)
        limited = tuple(robot.arm_joints[i] for i in np.flatnonzero(margins < self.limit_tolerance))
        if status is None:
            status = Status.AT_JOINT_LIMIT if limited else Status.TRACKING
        metrics = jacobian_metrics(jac_world)
        target = self.target.T_world_target
        T_tcp = self.T_world_tcp
        err = (target.rotation() @ T_tcp.rotation().inverse()).log()
        return StepResult(
            q=q,
            qdot=qdot,
            status=status,
            target=target,
            cond=metrics.cond,
            sigma_min=metrics.sigma_min,
            manipulability=metrics.manipulability,
            pos_error=float(np.linalg.norm(target.translation() - T_tcp.translation())),
            rot_error=float(np.linalg.norm(err)),
            limit_margin=float(margins.min()),
            vel_ratio=float(np.max(np.abs(qdot[robot.dof_idx]) / robot.v_max)),
            solve_time=time.perf_counter() - t0,
            twist_applied=twist,
            command_clipped=clipped,
            limited_joints=limited,
        )
