"""What both controllers share: state, the twist target, the step pipeline, metrics."""

from __future__ import annotations

import abc
import math
import time
from dataclasses import dataclass

import mujoco
import numpy as np
from mink import SE3

from tasks.acceleration_limit import braking_speed
from tasks.coast import CoastStop
from tasks.collision import NEAR_COLLISION_SPEEDS, NEAR_DISTANCE, SPEED_CAP_DISTANCE
from tasks.rotations import mat_to_quat
from tasks.twist_target import Leash, TwistTarget

from .configuration import CachedConfiguration
from .exceptions import InvalidCommandError, InvalidParameterError
from .kinematics import JacobianMetrics, SvdScratch, cond_after, jacobian_metrics, tcp_jacobian
from .result import StepResult
from .robot import Robot
from .singularity import SingularityParams, singularity_scale, twist_in_frame
from .status import Status
from .step_summary import SCRATCH, step_summary
from .underactuated import remove_components, unavailable_rotation_axes

# Higher first: the status a step reports when several apply.
_STATUS_PRIORITY = (
    Status.COMMAND_TIMEOUT,
    Status.INVALID_COMMAND,
    Status.QP_FAILED,
    Status.HALTED_FOR_COLLISION,
    Status.HALTED_AT_SINGULARITY,
    Status.AT_JOINT_LIMIT,
    Status.NEAR_COLLISION,
    Status.DECELERATING_TOWARD_SINGULARITY,
    Status.LEAVING_SINGULARITY,
    Status.HOMING,
    Status.TRACKING,
)
_RANK = {s: i for i, s in enumerate(_STATUS_PRIORITY)}

REST_SPEED = 1e-3
"""Joint speed [rad/s] below which the arm counts as at rest (about 1 mm/s at the
Panda's TCP)."""


@dataclass(slots=True)
class SolveOutput:
    """What a controller's solve returns for one step."""

    dq: np.ndarray
    """Joint displacement over the step [rad], shape (nv,)."""
    ok: bool
    """False if the solve failed (the step then falls back to braking)."""
    deepens_a_leave: bool | None = None
    """Whether the step goes deeper into a singularity it counts as leaving
    (:meth:`Controller._deepens_a_leave`), where the solve has checked already; None: not
    checked."""


def clip_twist(
    twist_world: np.ndarray, v_lin_max: float, v_ang_max: float
) -> tuple[np.ndarray, bool]:
    """Scale a twist down uniformly so |v| <= v_lin_max [m/s] and |w| <= v_ang_max [rad/s]."""
    vx, vy, vz, wx, wy, wz = twist_world.tolist()  # six floats: plain Python is fastest
    v2 = vx * vx + vy * vy + vz * vz
    w2 = wx * wx + wy * wy + wz * wz
    if v2 <= v_lin_max**2 and w2 <= v_ang_max**2:
        return twist_world, False
    scale = min(
        v_lin_max / math.sqrt(v2) if v2 > 0 else 1.0, v_ang_max / math.sqrt(w2) if w2 > 0 else 1.0
    )
    return twist_world * min(scale, 1.0), True


class Controller(abc.ABC):
    """A differential-IK controller stepping a kinematic configuration.

    The controller owns a ``mink.Configuration`` (its own ``MjData``) and a
    :class:`~tasks.twist_target.TwistTarget`. It starts at ``robot.q_home`` so a
    ``step`` before any ``reset`` is defined (it steps from home).

    Input policy (MoveIt Servo's, where it has one):

    - ``twist_world=None`` means no fresh command this step: the last command is
      repeated for up to ``command_timeout`` [s], then the target stops at the TCP and
      the arm decelerates to rest (status ``COMMAND_TIMEOUT``) until a command comes.
      An arm at rest clear of every limit keeps its target: it sits where that target
      holds it.
    - A twist of the wrong shape raises ``InvalidCommandError`` (a programming error).
    - A twist with NaN/inf, or a ``dt`` that is NaN/inf or <= 0, is refused: a safe
      hold (status ``INVALID_COMMAND``), braking within the acceleration limits where
      the controller has them, the target re-anchored to the TCP.
    - ``dt`` above ``max_dt`` is clamped to ``max_dt``.
    - A twist faster than the robot's Cartesian limits is scaled down (``command_clipped``).
    - Any failure inside a solve is a safe hold with status ``QP_FAILED``.
    """

    name: str = "controller"
    max_dt: float = 0.1
    """Largest step duration integrated at once [s]."""
    limit_tolerance: float = 0.01
    """A joint closer than this to a position limit counts as "at joint limit" [rad]."""

    def __init__(
        self,
        robot: Robot,
        leash: Leash | None = None,
        singularity: SingularityParams | str | None = None,
        command_timeout: float = 0.1,
    ):
        if not (np.isfinite(command_timeout) and command_timeout > 0):
            raise InvalidParameterError(f"command_timeout must be > 0 s, got {command_timeout}")
        if singularity == "robot":
            singularity = robot.spec.singularity
        if singularity is not None and not isinstance(singularity, SingularityParams):
            raise InvalidParameterError(
                f"singularity takes SingularityParams, 'robot' (the registry entry's) or None "
                f"(off); got {singularity!r}"
            )
        self.robot = robot
        self.configuration = CachedConfiguration(robot.model)
        self.target = TwistTarget(leash)
        self.singularity = singularity
        """Singularity slowdown thresholds, or None (off)."""
        self.command_timeout = command_timeout
        self._jac_full = np.empty((6, robot.model.nv))
        self._unavailable = np.zeros((0, 3))
        """World axes of the rotations the arm cannot make at this pose (fewer than 6 joints)."""
        self._inv_v_max = 1.0 / robot.v_max
        self._underactuated = robot.n_arm < 6
        self._a_cartesian_max = robot.spec.a_cartesian_max
        self._arm = robot.dof_sel
        self._qsel = robot.qpos_sel
        self._scratch = mujoco.MjData(robot.model)
        """The look-ahead's copy of the state (made here: the first look-ahead, as the arm
        nears a singularity, would otherwise allocate it mid-session, 3.3 M instructions)."""
        self._scratch_jac = np.empty((6, robot.model.nv))
        self._svd = SvdScratch.for_shape(6, robot.n_arm)
        """The SVDs' buffers (every step's metrics, the look-ahead's cond)."""
        self._qpos_arm = np.arange(robot.model.nq)[self._qsel]
        """The arm joints' qpos indices (the look-ahead displaces them)."""
        self._dof_arm = np.arange(robot.model.nv)[self._arm]
        """The arm joints' dof indices (the look-ahead's Jacobian columns)."""
        self._make_views()
        self._quat_tcp = np.empty(4)
        """Scratch: the TCP orientation at the end of a step (for its error metric)."""
        self._summary_scratch = np.empty(SCRATCH)
        self._margins = np.empty(robot.n_arm)
        """Each arm joint's margin to its nearer limit after the last step [rad]."""
        self._coast = CoastStop()
        """On release, the arm rests where its braking coast ends (:mod:`tasks.coast`)."""
        self.reset(robot.q_home)

    # -- state ---------------------------------------------------------------------
    @property
    def q(self) -> np.ndarray:
        """Current configuration (a copy), shape (nq,)."""
        return self.configuration.data.qpos.copy()

    @property
    def qdot_arm(self) -> np.ndarray:
        """Arm joint velocity of the last step [rad/s] (a copy)."""
        return self._qdot_prev.copy()

    def tcp_pose_arrays(self) -> tuple[np.ndarray, np.ndarray]:
        """Current TCP position [m] and orientation (wxyz), as fresh arrays."""
        return self._p_tcp.copy(), mat_to_quat(self._xmat_tcp)

    @property
    def T_world_tcp(self) -> SE3:
        """Current TCP pose."""
        p, quat = self.tcp_pose_arrays()
        return SE3(wxyz_xyz=np.concatenate([quat, p]))

    def reset(
        self, q: np.ndarray, target: SE3 | None = None, qdot_arm: np.ndarray | None = None
    ) -> None:
        """Set the configuration (nq,), the target (default: the TCP at ``q``) and the
        arm velocity the next step starts from (default: at rest) [rad/s].
        """
        q = self._configuration_arg(q, "reset")
        self.configuration.update(q)
        self.target.reset(self.T_world_tcp if target is None else target)
        self._qdot_prev = (
            np.zeros(self.robot.n_arm) if qdot_arm is None else np.array(qdot_arm, float)
        )
        self._since_command = 0.0
        self._last_twist = np.zeros(6)
        self._twist_ramped = np.zeros(6)
        self._last_dt: float | None = None
        self._sing_scale = 1.0
        self._leaving_singularity = False
        """The slowdown's look-ahead found this step's command leads out of a singularity."""
        self._cond_now = 1.0
        """cond(J) where this step started."""
        self._coast.reset()
        self._on_reset()

    def _configuration_arg(self, q, what: str) -> np.ndarray:
        """``q`` as a finite configuration (nq,), or InvalidParameterError naming ``what``."""
        nq = self.robot.model.nq
        try:
            q = np.asarray(q, dtype=float)
        except (TypeError, ValueError):
            raise InvalidParameterError(f"{what} needs {nq} numbers (a configuration)") from None
        if q.shape != (nq,) or not np.all(np.isfinite(q)):
            raise InvalidParameterError(
                f"{what} needs a finite configuration of shape ({nq},), got shape {q.shape}"
            )
        return q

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

    # -- hooks -----------------------------------------------------------------------
    @abc.abstractmethod
    def _solve(
        self, jac: np.ndarray, p_tcp: np.ndarray, quat_tcp: np.ndarray, dt: float
    ) -> SolveOutput:
        """Compute this step's joint displacement toward ``self.target``."""

    def _step_jacobian(self) -> tuple[np.ndarray, np.ndarray | None]:
        """The 6xN arm Jacobian the step uses, and the rotation R_world_frame of its
        rows (None: world-aligned). Subclasses may return a body Jacobian.
        """
        return self.tcp_jacobian(), None

    def _fallback_dq(self, dt: float) -> np.ndarray:
        """Displacement of a safe hold [rad] (nv,): at rest by default."""
        return np.zeros(self.robot.model.nv)

    def _after_step(self, qdot: np.ndarray) -> None:
        """Hook: the joint velocity (nv,) just applied [rad/s]."""

    def _joint_margins(self, q: np.ndarray) -> np.ndarray:
        """Each arm joint's distance to its nearer position limit [rad] at ``q`` (nq,)."""
        q_arm = q[self._qsel]
        return np.minimum(q_arm - self.robot.q_min, self.robot.q_max - q_arm)

    def _rests_off_its_target(self) -> bool:
        """Hook: whether the arm rests where its tasks balance, off its target (a hold then
        keeps the target). False by default: the DLS step converges onto its target.
        """
        return False

    def _coast_time(self) -> float:
        """Hook: the longest the arm can take to brake to rest from now [s] (how long a
        release waits for the stop, :mod:`tasks.coast`). 0 by default: the DLS step lands on
        its target, so nothing coasts past it.
        """
        return 0.0

    def _clear_of_collisions(self, dq_arm: np.ndarray, dt: float) -> np.ndarray:
        """Hook: an arm displacement [rad] planned outside the QP (a brake, a move home),
        bent where needed to keep clear of collisions (unchanged by default).
        """
        return dq_arm

    def _speed_limits(self) -> tuple[float, float]:
        """Cartesian speed caps [m/s, rad/s]: the robot's, lowered near a collision.

        Within ``SPEED_CAP_DISTANCE`` of a collision (as of the last step) the caps drop to
        ``NEAR_COLLISION_SPEEDS``: the collision bounds are first order, and a fast
        rotation sweeping the hand toward an obstacle changes them faster than the arm
        can brake within its acceleration limits.
        """
        v_lin, v_ang = self.robot.v_cartesian_max
        if self._collision_distance()[0] < SPEED_CAP_DISTANCE:
            near_lin, near_ang = self.robot.spec.near_collision_speeds or NEAR_COLLISION_SPEEDS
            return min(v_lin, near_lin), min(v_ang, near_ang)
        return v_lin, v_ang

    def _collision_distance(self) -> tuple[float, float]:
        """(smallest distance to a collision [m], its minimum allowed distance [m])."""
        return float("inf"), 0.0

    # -- the step --------------------------------------------------------------------
    def step(self, twist_world: np.ndarray | None, dt: float) -> StepResult:
        """Advance the target by ``twist_world`` over ``dt`` [s] and take one IK step.

        Args:
            twist_world: ``[vx, vy, vz, wx, wy, wz]`` in [m/s] and [rad/s], world axes,
                linear velocity of the TCP point; None if no fresh command arrived.
            dt: Step duration [s].

        """
        t0 = time.perf_counter()
        p_tcp, quat_tcp = self.tcp_pose_arrays()
        if not (math.isfinite(dt) and dt > 0.0):
            return self._hold(
                Status.INVALID_COMMAND, 1.0 / 60.0, np.zeros(6), False, t0, move=False
            )
        dt = min(float(dt), self.max_dt)
        self._last_dt = dt
        if twist_world is None:
            self._since_command += dt
            if self._since_command > self.command_timeout:
                # Stop: brake within the acceleration limits (no null-space motion either).
                return self._hold(Status.COMMAND_TIMEOUT, dt, np.zeros(6), False, t0)
            else:
                twist = self._last_twist
        else:
            try:
                twist = np.asarray(twist_world, dtype=float)
            except (TypeError, ValueError):
                raise InvalidCommandError("twist must be 6 numbers [v; w]") from None
            if twist.shape != (6,):
                raise InvalidCommandError(f"twist must have shape (6,), got {twist.shape}")
            if not all(map(math.isfinite, twist.tolist())):
                return self._hold(Status.INVALID_COMMAND, dt, np.zeros(6), False, t0)
            self._since_command = 0.0
        twist, clipped = clip_twist(twist, *self._speed_limits())
        if twist_world is not None:
            self._last_twist = twist
        self._coast.command(twist, self._coast_time)
        if self._a_cartesian_max is not None:
            twist = self._ramp(twist, dt)
        jac, R_world_jac = self._step_jacobian()
        metrics = jacobian_metrics(jac, self._svd)  # at the configuration the step starts from
        self._cond_now = metrics.cond
        if self._underactuated:
            # Rotations this pose cannot make: dropped from the command and the backlog.
            jac_world = jac if R_world_jac is None else self.tcp_jacobian()
            self._unavailable = unavailable_rotation_axes(jac_world)
            twist = np.concatenate([twist[:3], remove_components(twist[3:], self._unavailable)])
            self.target.drop_rotation_about(self._unavailable, quat_tcp)
        sing_status = None
        if self.singularity is not None:
            scale = 1.0
            if metrics.cond > 0.5 * self.singularity.lower:
                scale, sing_status = self._singularity_scale(jac, R_world_jac, metrics, twist, dt)
            self._leaving_singularity = sing_status is Status.LEAVING_SINGULARITY
            # The scale drops at once but recovers at most RECOVERY_RATE per second, so
            # the arm does not hunt in and out of the slowdown band.
            recovered = self._sing_scale + self.singularity.recovery_rate * dt
            if scale > recovered:
                scale = recovered
                if sing_status is None or sing_status is Status.TRACKING:
                    sing_status = Status.LEAVING_SINGULARITY
            self._sing_scale = scale
            twist = twist * scale
            if sing_status in (
                Status.HALTED_AT_SINGULARITY,
                Status.DECELERATING_TOWARD_SINGULARITY,
            ):
                # The backlog shrinks with the command: none pushes further in at a halt.
                self.target.shrink_toward(p_tcp, quat_tcp, scale)
            if sing_status is Status.HALTED_AT_SINGULARITY:
                # A halt brakes the joints to rest within their acceleration limits. Holding
                # the TCP still is not enough: along the singular direction joints move at
                # almost no TCP cost, and with no posture task (6 joints) nothing else would
                # stop them (measured on the UR5e: the elbow coasted through 0 at 0.6 rad/s).
                return self._hold(Status.HALTED_AT_SINGULARITY, dt, twist, clipped, t0, metrics)
        self._coast.watch(self.target, p_tcp, quat_tcp, dt)
        self.target.advance_to(twist, dt, p_tcp, quat_tcp)
        try:
            out = self._solve(jac, p_tcp, quat_tcp, dt)
        except Exception:
            out = SolveOutput(np.zeros(self.robot.model.nv), False)
        if not (out.ok and math.isfinite(out.dq @ out.dq)):  # no NaN, no inf
            return self._hold(Status.QP_FAILED, dt, twist, clipped, t0, metrics=metrics)
        deepens = out.deepens_a_leave
        if deepens is None:
            deepens = self._deepens_a_leave(out.dq)
        if deepens:
            return self._hold(Status.HALTED_AT_SINGULARITY, dt, twist, clipped, t0, metrics)
        qdot = out.dq / dt
        self.configuration.integrate_inplace(qdot, dt)
        statuses = [sing_status, *self._collision_statuses(twist, p_tcp, dt)]
        return self._result(qdot, statuses, metrics, twist, clipped, t0)

    def _deepens_a_leave(self, dq: np.ndarray) -> bool:
        """Whether this step counts as leaving a singularity, inside the slowdown band, and
        yet its displacement ``dq`` (nv,) raises cond, with the robot's slowdown set to
        hold such steps (``SingularityParams.hold_deepening_leaves``).
        """
        sing, cond = self.singularity, self._cond_now
        return (
            sing is not None
            and self._leaving_singularity
            and sing.hold_deepening_leaves
            and cond > sing.lower
            and self._cond_after(dq[self._arm]) > cond
        )

    def _ramp(self, twist: np.ndarray, dt: float) -> np.ndarray:
        """The command, its change per step bounded by the robot's ``a_cartesian_max``."""
        a_lin, a_ang = self._a_cartesian_max
        change = twist - self._twist_ramped
        for part, a in ((slice(0, 3), a_lin), (slice(3, 6), a_ang)):
            norm = float(np.linalg.norm(change[part]))
            if norm > a * dt:
                change[part] *= a * dt / norm
        self._twist_ramped = self._twist_ramped + change
        return self._twist_ramped

    def _singularity_scale(self, jac, R_world_jac, metrics: JacobianMetrics, twist, dt: float):
        """MoveIt Servo's scale and status, on the cond the arm will reach if it brakes
        now (its momentum carries it on: with acceleration limits it cannot stop at once,
        and near a singularity joint speeds are high).
        """
        cond = metrics.cond
        stop = self._stopping_displacement(dt)
        carried_in = False
        if stop is not None:
            cond_stop = self._cond_after(stop)
            carried_in = cond_stop > metrics.cond
            cond = max(cond, cond_stop)
        if cond <= self.singularity.lower:
            return 1.0, None
        twist_jac = twist
        if R_world_jac is not None:  # express the command in the Jacobian's frame
            twist_jac = np.empty(6)
            twist_in_frame(twist, R_world_jac, twist_jac)  # R^T v, R^T w
        return singularity_scale(
            jac,
            cond,
            twist_jac,
            self.singularity,
            self._cond_after,
            cond_now=metrics.cond,
            carried_in=carried_in,
        )

    def _stopping_displacement(self, dt: float) -> np.ndarray | None:
        """Arm displacement [rad] before the arm can be at rest: one step by default
        (None: at rest).
        """
        stop = self._qdot_prev * dt
        return stop if stop.any() else None

    def _make_views(self) -> None:
        """The views of the state (the configuration's and the look-ahead's scratch) and
        the structs' addresses, made once (each attribute access or slice makes a new
        view, about 1 k instructions; a copy's structs have their own addresses).
        """
        self._scratch_qpos = self._scratch.qpos
        self._addresses = (self.robot.model._address, self._scratch._address)
        data, sid = self.configuration.data, self.robot.tcp_site_id
        self._qpos = data.qpos
        self._site_xpos, self._site_xmat = data.site_xpos, data.site_xmat
        self._p_tcp, self._xmat_tcp = data.site_xpos[sid], data.site_xmat[sid]
        self._R_world_tcp = self._xmat_tcp.reshape(3, 3)

    def __setstate__(self, state: dict) -> None:
        # copy.deepcopy and pickle copy a view as a fresh array: make the views again.
        self.__dict__.update(state)
        self._make_views()

    def _cond_after(self, dq_arm: np.ndarray) -> float:
        """Cond of the TCP Jacobian after an arm displacement (a scratch copy of the state)."""
        return cond_after(
            *self._addresses,
            self._qpos,
            self._scratch_qpos,
            self._qpos_arm,
            dq_arm,
            self.robot.tcp_site_id,
            self._scratch_jac,
            self._dof_arm,
            *self._svd,
        )

    def _collision_statuses(
        self, twist: np.ndarray, p_before: np.ndarray, dt: float
    ) -> list[Status]:
        distance, minimum = self._collision_distance()
        if distance == float("inf"):
            return []
        if distance >= NEAR_DISTANCE:
            return []
        commanded = float(np.linalg.norm(twist[:3])) * dt
        moved = float(np.linalg.norm(self._p_tcp - p_before))
        if distance <= minimum + 0.003 and commanded > 0 and moved < 0.3 * commanded:
            return [Status.HALTED_FOR_COLLISION]
        return [Status.NEAR_COLLISION]

    def _hold(
        self,
        status: Status,
        dt: float,
        twist: np.ndarray,
        clipped: bool,
        t0: float,
        metrics: JacobianMetrics | None = None,
        move: bool = True,
    ) -> StepResult:
        """A safe hold: the fallback displacement, the target re-anchored to the TCP (no
        jump on resume), unless the arm rests off its target only by its tasks' balance
        (:meth:`_rests_off_its_target`).
        """
        if metrics is None:
            metrics = jacobian_metrics(self._step_jacobian()[0], self._svd)
        keep_target = self._rests_off_its_target()
        qdot = np.zeros(self.robot.model.nv)
        if move:
            dq = self._fallback_dq(dt)
            qdot = dq / dt
            self.configuration.integrate_inplace(qdot, dt)
        if not keep_target:
            self.target.reset_to(*self.tcp_pose_arrays())
        self._coast.reset()  # a hold brakes on its own; the next command starts afresh
        self._twist_ramped = np.zeros(6)  # a hold brakes: the command ramps up again after
        return self._result(qdot, [status], metrics, twist, clipped, t0)

    def move_toward(self, q_goal: np.ndarray, dt: float, speed_fraction: float = 0.3) -> StepResult:
        """Move the arm joints straight toward ``q_goal`` at <= speed_fraction * v_max,
        accelerating and braking within the acceleration limits.

        Used to return home smoothly; the target follows the TCP so tracking resumes
        without a jump. Status ``HOMING`` until the goal is reached. The straight joint
        path can pass through the floor or the arm itself: a controller with collision
        limits bends each step to keep clear (it may then stop short of the goal).
        """
        t0 = time.perf_counter()
        q_goal = self._configuration_arg(q_goal, "move_toward")
        robot = self.robot
        metrics = jacobian_metrics(self._step_jacobian()[0], self._svd)
        dt = min(float(dt), self.max_dt) if np.isfinite(dt) and dt > 0 else 1.0 / 60.0
        self._last_dt = dt
        q = self.configuration.data.qpos.copy()
        remaining = q_goal[robot.qpos_idx] - q[robot.qpos_idx]
        v_cap = np.minimum(
            speed_fraction * robot.v_max, braking_speed(np.abs(remaining), robot.a_max, dt)
        )
        v = np.clip(remaining / dt, -v_cap, v_cap)
        v = np.clip(v, self._qdot_prev - robot.a_max * dt, self._qdot_prev + robot.a_max * dt)
        dq_arm = v * dt
        done = bool(np.all(np.abs(remaining) < 1e-9))
        # The last sliver: land exactly, if that is within the acceleration limits.
        a_dt = robot.a_max * dt
        small = (np.abs(remaining) <= a_dt * dt) & (
            np.abs(remaining / dt - self._qdot_prev) <= a_dt
        )
        dq_arm = np.where(small, remaining, dq_arm)
        dq_arm = self._clear_of_collisions(dq_arm, dt)
        q[robot.qpos_idx] += dq_arm
        self.configuration.update(q)
        self.target.reset_to(*self.tcp_pose_arrays())
        self._coast.reset()
        qdot = np.zeros(robot.model.nv)
        qdot[self._arm] = dq_arm / dt
        return self._result(
            qdot, [Status.TRACKING if done else Status.HOMING], metrics, np.zeros(6), False, t0
        )

    def _result(
        self,
        qdot: np.ndarray,
        statuses: list,
        metrics: JacobianMetrics,
        twist: np.ndarray,
        clipped: bool,
        t0: float,
    ) -> StepResult:
        robot = self.robot
        qdot_arm = qdot[self._arm]
        self._qdot_prev = qdot_arm.copy()
        self._after_step(qdot)
        target = self.target
        target_wxyz_xyz = np.empty(7)
        min_margin, vel_ratio, pos_error, rot_error = step_summary(
            self._qpos, self._qpos_arm, robot.q_min, robot.q_max, qdot, self._dof_arm,
            self._inv_v_max, target.p, target.quat, self._site_xpos, self._site_xmat,
            robot.tcp_site_id, self._quat_tcp, self._summary_scratch, self._margins,
            target_wxyz_xyz,
        )  # fmt: skip
        limited: tuple[str, ...] = ()
        if min_margin < self.limit_tolerance:
            margins = self._margins
            limited = tuple(
                robot.arm_joints[i] for i in np.flatnonzero(margins < self.limit_tolerance)
            )
            statuses.append(Status.AT_JOINT_LIMIT)
        if len(statuses) == 1:  # the common case: one status or none
            status = statuses[0] or Status.TRACKING
        else:
            present = [s for s in statuses if s is not None]
            status = min(present, key=_RANK.__getitem__) if present else Status.TRACKING
        return StepResult(
            q=self._qpos.copy(),
            qdot=qdot,
            status=status,
            target_wxyz_xyz=target_wxyz_xyz,
            cond=metrics.cond,
            sigma_min=metrics.sigma_min,
            manipulability=metrics.manipulability,
            pos_error=pos_error,
            rot_error=rot_error,
            limit_margin=min_margin,
            vel_ratio=vel_ratio,
            solve_time=time.perf_counter() - t0,
            twist_applied=twist,
            command_clipped=clipped,
            limited_joints=limited,
            unavailable_axes=self._unavailable,
        )
