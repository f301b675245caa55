"""What both controllers share: state, the twist target, the step pipeline, metrics."""

from __future__ import annotations

import abc
import time
from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np
from mink import SE3

from .configuration import CachedConfiguration
from .exceptions import InvalidCommandError, InvalidParameterError
from .kinematics import jacobian_metrics, tcp_jacobian
from .result import StepResult
from .robot import Robot
from .rotations import mat_to_quat, quat_error
from .status import Status

if TYPE_CHECKING:
    from tasks.twist_target import Leash


@dataclass(frozen=True)
class SolveOutput:
    """What a controller's solve returns for one step."""

    dq: np.ndarray
    """Joint displacement over the step [rad], shape (nv,)."""
    ok: bool
    """False if the solve failed (the step then holds still)."""
    jac_arm: np.ndarray | None = None
    """The 6xN TCP Jacobian (arm columns) the step used, for the metrics; any frame
    (world-aligned or body) since the singular values are the same."""


def clip_twist(
    twist_world: np.ndarray, v_lin_max: float, v_ang_max: float
) -> tuple[np.ndarray, bool]:
    """Scale a twist down uniformly so |v| <= v_lin_max [m/s] and |w| <= v_ang_max [rad/s]."""
    v2 = float(twist_world[:3] @ twist_world[:3])
    w2 = float(twist_world[3:] @ twist_world[3:])
    if v2 <= v_lin_max**2 and w2 <= v_ang_max**2:
        return twist_world, False
    scale = min(
        v_lin_max / np.sqrt(v2) if v2 > 0 else 1.0, v_ang_max / np.sqrt(w2) if w2 > 0 else 1.0
    )
    return twist_world * min(scale, 1.0), True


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
    Any exception inside a solve is a safe hold with status ``QP_FAILED``.
    """

    name: str = "controller"
    max_dt: float = 0.1
    """Largest step duration integrated at once [s]."""
    limit_tolerance: float = 0.01
    """A joint closer than this to a position limit counts as "at joint limit" [rad]."""

    def __init__(self, robot: Robot, leash: Leash | None = None):
        from tasks.twist_target import TwistTarget  # tasks imports controller: import late

        self.robot = robot
        self.configuration = CachedConfiguration(robot.model)
        self.target = TwistTarget(leash)
        self._jac_full = np.empty((6, robot.model.nv))
        self._zeros_nv = np.zeros(robot.model.nv)
        self._zeros_nv.setflags(write=False)
        self._inv_v_max = 1.0 / robot.v_max
        self._arm = robot.dof_sel
        self.reset(robot.q_home)

    # -- state ---------------------------------------------------------------------
    @property
    def q(self) -> np.ndarray:
        """Current configuration (a copy), shape (nq,)."""
        return self.configuration.q.copy()

    def tcp_pose_arrays(self) -> tuple[np.ndarray, np.ndarray]:
        """Current TCP position [m] and orientation (wxyz), as fresh arrays."""
        data, sid = self.configuration.data, self.robot.tcp_site_id
        return data.site_xpos[sid].copy(), mat_to_quat(data.site_xmat[sid])

    @property
    def T_world_tcp(self) -> SE3:
        """Current TCP pose."""
        p, quat = self.tcp_pose_arrays()
        return SE3(wxyz_xyz=np.concatenate([quat, p]))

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
    def _solve(self, p_tcp: np.ndarray, quat_tcp: np.ndarray, dt: float) -> SolveOutput:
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
        p_tcp, quat_tcp = self.tcp_pose_arrays()
        if not (np.isfinite(twist).all() and np.isfinite(dt) and dt > 0.0):
            return self._hold(Status.INVALID_COMMAND, 1.0, np.zeros(6), False, t0)
        dt = min(float(dt), self.max_dt)
        twist, clipped = clip_twist(twist, *self.robot.v_cartesian_max)
        self.target.advance_to(twist, dt, p_tcp, quat_tcp)
        try:
            out = self._solve(p_tcp, quat_tcp, dt)
        except Exception:
            out = SolveOutput(self._zeros_nv, False)
        if not (out.ok and np.isfinite(out.dq).all()):
            return self._hold(Status.QP_FAILED, dt, twist, clipped, t0)
        qdot = out.dq / dt
        jac = out.jac_arm if out.jac_arm is not None else self.tcp_jacobian()
        metrics = jacobian_metrics(jac)  # at the configuration the step started from
        self.configuration.integrate_inplace(qdot, dt)
        return self._result(qdot, None, metrics, twist, clipped, t0)

    def _hold(
        self, status: Status, dt: float, twist: np.ndarray, clipped: bool, t0: float
    ) -> StepResult:
        """A zero-velocity step: the target re-anchors to the TCP (no jump on resume)."""
        p, quat = self.tcp_pose_arrays()
        self.target.reset_to(p, quat)
        metrics = jacobian_metrics(self.tcp_jacobian())
        return self._result(np.zeros(self.robot.model.nv), status, metrics, twist, clipped, t0)

    def move_toward(self, q_goal: np.ndarray, dt: float, speed_fraction: float = 0.3) -> StepResult:
        """Move the arm joints straight toward ``q_goal`` at <= speed_fraction * v_max.

        Used to return home smoothly; the target follows the TCP so tracking resumes
        without a jump. Status ``HOMING`` until the goal is reached.
        """
        t0 = time.perf_counter()
        robot = self.robot
        metrics = jacobian_metrics(self.tcp_jacobian())
        q = self.configuration.q.copy()
        dt = min(float(dt), self.max_dt) if np.isfinite(dt) and dt > 0 else 0.0
        step_max = speed_fraction * robot.v_max * dt
        dq_arm = np.clip(q_goal[robot.qpos_idx] - q[robot.qpos_idx], -step_max, step_max)
        q[robot.qpos_idx] += dq_arm
        self.configuration.update(q)
        self.target.reset_to(*self.tcp_pose_arrays())
        qdot = np.zeros(robot.model.nv)
        if dt > 0:
            qdot[robot.dof_idx] = dq_arm / dt
        done = bool(np.all(np.abs(dq_arm) < 1e-9))
        return self._result(
            qdot, Status.TRACKING if done else Status.HOMING, metrics, np.zeros(6), False, t0
        )

    def _result(
        self,
        qdot: np.ndarray,
        status: Status | None,
        metrics,
        twist: np.ndarray,
        clipped: bool,
        t0: float,
    ) -> StepResult:
        robot = self.robot
        q = self.configuration.q.copy()
        q_arm = q[robot.qpos_idx]
        margins = np.minimum(q_arm - robot.q_min, robot.q_max - q_arm)
        min_margin = min(margins.tolist())
        limited: tuple[str, ...] = ()
        if min_margin < self.limit_tolerance:
            limited = tuple(
                robot.arm_joints[i] for i in np.flatnonzero(margins < self.limit_tolerance)
            )
        if status is None:
            status = Status.AT_JOINT_LIMIT if limited else Status.TRACKING
        p_tcp, quat_tcp = self.tcp_pose_arrays()
        target = self.target
        d = target.p - p_tcp
        w = quat_error(target.quat, quat_tcp)
        return StepResult(
            q=q,
            qdot=qdot,
            status=status,
            target_wxyz_xyz=np.concatenate([target.quat, target.p]),
            cond=metrics.cond,
            sigma_min=metrics.sigma_min,
            manipulability=metrics.manipulability,
            pos_error=float(np.sqrt(d @ d)),
            rot_error=float(np.sqrt(w @ w)),
            limit_margin=min_margin,
            vel_ratio=float((np.abs(qdot[self._arm]) * self._inv_v_max).max()),
            solve_time=time.perf_counter() - t0,
            twist_applied=twist,
            command_clipped=clipped,
            limited_joints=limited,
        )
