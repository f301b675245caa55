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

import contextlib
import functools
import math
from collections.abc import Callable
from dataclasses import dataclass

import mink
import numpy as np
from mink import SE3

from tasks.acceleration_limit import AccelerationLimit, brake, braking_displacement
from tasks.collision import make_collision_limits
from tasks.limits import make_joint_limits
from tasks.posture import make_posture_task
from tasks.twist_target import Leash

from .arm_qp import ArmQP, ArmQPBuilder, without_implied_rows
from .base import REST_SPEED, Controller, SolveOutput
from .exceptions import InvalidParameterError
from .params import build_params
from .qp_backends import make_backend, solve_soft_rows
from .robot import Robot
from .singularity import SingularityParams


@dataclass(frozen=True)
class QPParams:
    """Parameters of the mink QP step."""

    solver: str = "daqp"
    """QP backend: "daqp", "osqp" (persistent, warm-started) or any qpsolvers name."""
    damping: float = 0.05**2
    """Global LM damping d = lambda^2 (default: the Day 3 lab's lambda = 0.05)."""
    lm_damping: float = 1.0
    """FrameTask LM damping mu (unitless): adds mu |W e|^2 to the diagonal."""
    leaving_damping: float | None = None
    """Global damping d while the arm leaves a singularity it rested at: from a step at
    rest whose command the slowdown's look-ahead finds leads out, for as long as the steps
    keep leaving and each such step lowers cond (else the step is solved with ``damping``
    and the leave ends). None: the robot's (``RobotSpec.leaving_damping``), and where that
    is None too, ``damping`` always; pass ``damping`` itself to turn it off. Leading out
    takes large joint motion along the singular direction, which ``damping`` keeps short:
    the QP's step went a little deeper, the next step was carried in and halted, and the
    arm stayed at the hard stop, halted every few steps (see README, the arms section).
    The limits are constraints: they hold whatever the damping."""
    position_cost: float = 1.0
    """FrameTask position cost [1/m]."""
    orientation_cost: float | None = None
    """FrameTask orientation cost [1/rad]; None: the robot's (1, or 0.1 on 5-DoF arms)."""
    posture_cost: float | None = None
    """PostureTask cost [1/rad] (0 disables the task); None: the robot's (1e-2 for
    redundant arms, 0 where there is no null space: 6 joints or fewer)."""
    position_gain: float = 0.95
    """ConfigurationLimit gain in (0, 1]."""

    def __post_init__(self) -> None:
        for name in (
            "damping",
            "leaving_damping",
            "lm_damping",
            "position_cost",
            "orientation_cost",
            "posture_cost",
        ):
            value = getattr(self, name)
            if value is None and name in ("posture_cost", "orientation_cost", "leaving_damping"):
                continue
            if not (np.isfinite(value) and value >= 0.0):
                raise InvalidParameterError(f"QP {name} must be a finite number >= 0, got {value}")
        if not 0.0 < self.position_gain <= 1.0:
            raise InvalidParameterError("QP position_gain must be in (0, 1]")


FALLBACK_COUNTERS = (
    "fallback_solves",
    "recovery_drops",
    "margin_relaxations",
    "soft_row_solves",
    "acceleration_relaxations",
)
"""The counters of :class:`QPController` a step's fallbacks raise (see its attributes)."""

COAST_MARGIN = 0.1
"""Time [s] added to a release's coast window (see :meth:`QPController._coast_time`)."""


def _profile_arrays(robot: Robot) -> tuple[np.ndarray, ...] | None:
    profile = robot.spec.velocity_profile
    if profile is None:
        return None
    return tuple(
        np.array(x, float)
        for x in (profile.dq_offset, profile.ddq_dec, profile.q_low, profile.q_up)
    )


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
        singularity: SingularityParams | str | None = "robot",
        command_timeout: float = 0.1,
        acceleration_limits: bool = True,
        collision_avoidance: bool = True,
        **params: float,
    ):
        """Build the QP controller.

        Args:
            robot: The robot.
            solver: QP backend name.
            leash: Target leash (default :class:`~tasks.twist_target.Leash`).
            limits: Replace the default limits (joint position and velocity, plus
                acceleration and collision avoidance as enabled below).
            singularity: Slowdown thresholds; "robot" (default): the registry entry's
                calibrated ones; None turns the slowdown off.
            command_timeout: Stop after this long without a fresh command [s].
            acceleration_limits: Add the datasheet joint acceleration limits.
            collision_avoidance: Add floor and self-collision limits (Panda).
            **params: :class:`QPParams` fields.

        """
        if params.get("posture_cost") is None:
            params["posture_cost"] = robot.spec.posture_cost
        if params.get("orientation_cost") is None:
            params["orientation_cost"] = robot.spec.orientation_cost
        if params.get("leaving_damping") is None:
            params["leaving_damping"] = robot.spec.leaving_damping
        self.params = build_params(QPParams, "QP", solver=solver, **params)
        p = self.params
        self.frame_task = mink.FrameTask(
            robot.tcp_site,
            "site",
            position_cost=p.position_cost,
            orientation_cost=p.orientation_cost,
            lm_damping=p.lm_damping,
        )
        self.tasks: list[mink.Task] = [self.frame_task]
        self.posture_task = make_posture_task(robot, p.posture_cost) if p.posture_cost > 0 else None
        if self.posture_task is not None:
            self.tasks.append(self.posture_task)
        self.acceleration_limit = (
            AccelerationLimit(
                robot,
                max_stopping_distance=robot.spec.max_stopping_distance,
                velocity_profile=_profile_arrays(robot),
                j_max=None if robot.spec.j_max is None else np.array(robot.spec.j_max),
            )
            if acceleration_limits
            else None
        )
        self.collision_limits = (
            make_collision_limits(
                robot,
                robot.spec.collision_groups,
                robot.spec.collision_meshes_only,
                robot.spec.collision_braking,
            )
            if collision_avoidance
            else []
        )
        if limits is None:
            limits = make_joint_limits(robot, p.position_gain) + self.collision_limits
            if self.acceleration_limit is not None:
                limits.append(self.acceleration_limit)
        else:
            self.collision_limits = [lim for lim in limits if hasattr(lim, "min_distance")]
            accel = [lim for lim in limits if isinstance(lim, AccelerationLimit)]
            self.acceleration_limit = accel[0] if accel else None
        self.limits = limits
        frozen = sorted(set(range(robot.model.nv)) - set(robot.dof_idx.tolist()))
        self.constraints = [mink.DofFreezingTask(robot.model, frozen)] if frozen else []
        """Equality constraints for ``mink.build_ik`` (the reference formulation)."""
        self.builder = ArmQPBuilder(robot, self.tasks, self.limits, p.damping)
        self.backend = make_backend(p.solver)
        # Collision rows: at most one per pair (other row limits' counts come when seen).
        self.backend.prepare(
            robot.n_arm, sum(len(lim.geom_id_pairs) for lim in self.collision_limits)
        )
        self._dq = np.zeros(robot.model.nv)
        self._T_world_target = SE3.identity()
        """The frame task's target, updated in place each step."""
        self.fallback_backend = make_backend("daqp") if p.solver != "daqp" else None
        """An exact active-set solver tried when the chosen backend fails."""
        self.fallback_solves = 0
        self.acceleration_relaxations = 0
        """Steps where collision avoidance overrode the acceleration limit."""
        self.margin_relaxations = 0
        """Steps where the approach ate into a collision margin to keep the acceleration limit."""
        self.soft_row_solves = 0
        """Steps that braked as hard as the acceleration limits allow with the collision
        rows soft (no margin slack was enough)."""
        self.recovery_drops = 0
        """Steps where moving apart inside a margin did not fit the acceleration limits
        (solved with no further approach instead)."""
        self.collision_bends = 0
        """Brakes and moves home bent to keep clear of a collision."""
        self._two_a_max = 2.0 * robot.a_max
        super().__init__(robot, leash, singularity, command_timeout)

    def set_posture_target(self, q: np.ndarray) -> None:
        """Pull the null space toward ``q`` (nq,) instead of home (a real arm keeps the
        posture it was started in).
        """
        q = self._configuration_arg(q, "set_posture_target")
        if self.posture_task is not None:
            self.posture_task.set_target(q)

    @property
    def solver(self) -> str:
        """Name of the QP backend."""
        return self.params.solver

    def _on_reset(self) -> None:
        self._leave_from_rest = False
        """A leave from a singularity that began at rest is under way (``leaving_damping``)."""
        self.backend.reset()
        for limit in self.collision_limits:
            limit.reset_motion()
        if self.acceleration_limit is not None:
            self.acceleration_limit.set_previous_velocity(self._qdot_prev)

    def _step_jacobian(self) -> tuple[np.ndarray, np.ndarray]:
        """Mink's body Jacobian of the TCP (cached: the frame task reuses it)."""
        jac = self.configuration.get_frame_jacobian(self.robot.tcp_site, "site")
        return jac[:, self._arm], self._R_world_tcp

    def _after_step(self, qdot: np.ndarray) -> None:
        if self.acceleration_limit is not None:
            self.acceleration_limit.set_previous_velocity(qdot[self._arm], self._last_dt)

    def _rests_off_its_target(self) -> bool:
        """At rest (joints below ``REST_SPEED``) clear of every limit (no collision pair in
        range, no joint within ``limit_tolerance`` of its limit, no singularity slowdown):
        only the posture task holds the TCP off its target, by up to millimetres, and
        re-anchoring the target there shifted that balance, so the arm moved on every
        resume (measured on the Panda, idle, a command lapsing for 0.2 s every 0.7 s:
        60 mm toward home over 100 lapses). Where a limit holds the arm, its backlog is
        dropped as before (30-minute UR5e soaks keeping it there too: closest pairs under
        3 mm in 5 of 14 runs against 1 of 14, margin relaxations 360 -> 860; the same
        signature as the pinch a conflict met while it still tracked the push, since
        fixed, so worth measuring again).
        """
        if self.posture_task is None:  # a free arm rests on its target
            return False
        if float(np.abs(self._qdot_prev).max()) > REST_SPEED or self._sing_scale < 1.0:
            return False
        if self._collision_distance()[0] < math.inf:
            return False
        return min(self._joint_margins(self._qpos).tolist()) >= self.limit_tolerance

    def _leaves_from_rest(self) -> bool:
        """Whether the step's command leads out of a singularity (the slowdown's look-ahead)
        in a leave that began with the arm at rest (this step, or an unbroken run of
        leaving steps before it).
        """
        at_rest = float(np.abs(self._qdot_prev).max()) < REST_SPEED
        self._leave_from_rest = self._leaving_singularity and (at_rest or self._leave_from_rest)
        return self._leave_from_rest

    def _coast_time(self) -> float:
        """Twice the time the slowest-braking joint needs at its ``a_max`` (plus its jerk
        ramp and what remains of the Cartesian command ramp), and ``COAST_MARGIN`` [s].
        """
        if self.acceleration_limit is None:
            return 0.0
        a_max, j_max = self.robot.a_max, self.acceleration_limit.j_max
        t = float(np.max(np.abs(self._qdot_prev) / a_max))
        if j_max is not None:
            t += float(np.max(a_max / j_max))
        if self._a_cartesian_max is not None:
            a_lin, a_ang = self._a_cartesian_max
            ramped = self._twist_ramped
            t += max(np.linalg.norm(ramped[:3]) / a_lin, np.linalg.norm(ramped[3:]) / a_ang)
        return 2.0 * t + COAST_MARGIN

    def _stopping_displacement(self, dt: float) -> np.ndarray | None:
        """Braking distance at the acceleration limits, plus one step of latency [rad]
        (None: at rest).
        """
        if self.acceleration_limit is None:
            return super()._stopping_displacement(dt)
        stop = np.empty(len(self._qdot_prev))
        return stop if braking_displacement(self._qdot_prev, self._two_a_max, dt, stop) else None

    def _collision_distance(self) -> tuple[float, float]:
        distance, minimum = float("inf"), 0.0
        for limit in self.collision_limits:  # the first nearest, as min() would pick
            if limit.min_distance < distance:
                distance, minimum = limit.min_distance, limit.minimum_distance_from_collisions
        return distance, minimum

    def _fallback_dq(self, dt: float) -> np.ndarray:
        """Brake within the acceleration limits, inside the position and velocity box,
        clear of collisions.

        Each joint brakes at its own ``a_max``; that changes the direction of the motion
        (the slower joints stop first), and the curved path can run into the floor or the
        arm itself (measured in a 30-minute soak: a halt at a singularity with the joints
        at 2 rad/s carried the hand 11 mm into the floor). Where that joint brake would
        break a collision row, the hold takes the displacement nearest to it that keeps
        every row, within the same bounds (:meth:`_clear_of_collisions`).
        """
        dq = np.zeros(self.robot.model.nv)
        if self.acceleration_limit is not None:
            dq[self._arm] = self._clear_of_collisions(self._brake_displacement(dt), dt)
        return dq

    def _brake_displacement(self, dt: float) -> np.ndarray:
        """Arm displacement [rad] of one step braking every joint at its ``a_max``, inside
        the position and velocity box.
        """
        lb, ub = self.builder.hard_bounds(self.configuration, dt)
        v = brake(self._qdot_prev, self.robot.a_max, dt)
        return np.clip(v * dt, np.minimum(lb, 0.0), np.maximum(ub, 0.0))

    @contextlib.contextmanager
    def _collision_rule(self, recover: bool = True, slack_fraction: float | None = None):
        """Build rows under another rule: no separation demanded inside a margin
        (``recover=False``; mink's rule), the approach allowed ``slack_fraction`` of each
        margin (None: the slack as it is). Both restored on exit to what they were, so
        rules nest (a hold's rows are built under mink's rule inside a slack search).
        """
        saved = [(limit.recover, limit.margin_slack) for limit in self.collision_limits]
        try:
            for limit in self.collision_limits:
                limit.recover = recover
                if slack_fraction is not None:
                    limit.margin_slack = slack_fraction * limit.minimum_distance_from_collisions
            yield
        finally:
            for limit, (recover_was, slack_was) in zip(self.collision_limits, saved, strict=True):
                limit.recover, limit.margin_slack = recover_was, slack_was

    def _nearest_qp(self, dq_arm: np.ndarray, dt: float) -> ArmQP:
        """``min |dq - dq_arm|^2`` within the step's bounds and collision rows, no pair
        approaching (a step inside a margin must also move apart; a hold may rest).
        """
        with self._collision_rule(recover=False):
            G, h = self.builder.rows(self.configuration, dt)
        lb, ub = self.builder.bounds(self.configuration, dt)
        return ArmQP(np.eye(len(lb)), -dq_arm, lb, ub, G, h)

    def _clear_of_collisions(self, dq_arm: np.ndarray, dt: float) -> np.ndarray:
        """``dq_arm`` [rad] (a brake, a move home) if it keeps every collision row, else
        the nearest displacement that does within the acceleration limits (up to 90 % of
        the margins used, as in a step). Where none does, ``dq_arm`` as planned: a hold
        never jerks the arm beyond its acceleration limits.
        """
        if not self.collision_limits:
            return dq_arm
        try:
            qp = self._nearest_qp(dq_arm, dt)
        except Exception:  # a hold never raises: the rows failed, the plain brake holds
            return dq_arm
        if qp.G is None or np.all(qp.G @ dq_arm <= qp.h):
            return dq_arm
        x = self._solve_qp(qp)
        if x is None:
            x = self._solve_with_margin_slack(functools.partial(self._nearest_qp, dq_arm, dt))
        if x is None:  # no bend keeps every row within the acceleration limits: the one
            # that breaks them least
            x = self._solve_soft_rows(functools.partial(self._nearest_qp, dq_arm, dt))
        if x is None:
            return dq_arm
        self.collision_bends += 1
        return np.minimum(np.maximum(x, qp.lb), qp.ub)

    def _solve_qp(self, qp: ArmQP) -> np.ndarray | None:
        """The chosen backend, then DAQP where it fails (e.g. OSQP at max_iter); without the
        rows the QP's own bounds imply (the same minimiser, a smaller problem).
        """
        qp = without_implied_rows(qp)
        x = self.backend.solve(qp)
        if x is None and self.fallback_backend is not None:
            x = self.fallback_backend.solve(qp)
            self.fallback_solves += x is not None
        return x

    def _solve_soft_rows(self, build: Callable[[], ArmQP]) -> np.ndarray | None:
        """The collision rows of ``build()``'s QP soft at 90 % of each margin, the
        acceleration box hard.
        """
        with self._collision_rule(recover=False, slack_fraction=0.9):
            relaxed = build()
        return solve_soft_rows(relaxed)

    def _solve_without_recovery(self, dt: float) -> np.ndarray | None:
        """Solve with mink's rule inside the margins (no further approach, no separation
        demanded).
        """
        with self._collision_rule(recover=False):
            relaxed = self.builder.build(self.configuration, dt)
        return self._solve_qp(relaxed)

    def _solve_with_margin_slack(self, build: Callable[[], ArmQP]) -> np.ndarray | None:
        """Solve ``build()``'s QP letting the approach use 1, 2, 4, ... mm of the collision
        margins (at most 90 % of them: the arm stays clear of contact), with mink's rule
        inside them.
        """
        largest = 0.9 * max(lim.minimum_distance_from_collisions for lim in self.collision_limits)
        slack = 0.001
        while True:
            with self._collision_rule(recover=False):
                for limit in self.collision_limits:
                    limit.margin_slack = min(slack, 0.9 * limit.minimum_distance_from_collisions)
                relaxed = build()
            found = self._solve_qp(relaxed)
            if found is not None or slack >= largest:  # at most 90 % of every margin
                return found
            slack *= 2.0

    def _solve_relaxed(self, qp, dt: float) -> np.ndarray | None:
        """Solve with the acceleration box widened step by step around its centre."""
        hard_lb, hard_ub = self.builder.hard_bounds(self.configuration, dt)
        lo, hi = self.acceleration_limit.box_bounds(self.configuration, dt)
        centre, half = 0.5 * (lo + hi), 0.5 * np.abs(hi - lo)
        for widen in (2.0, 4.0, 8.0, 16.0, None):
            if widen is None:
                qp.lb, qp.ub = hard_lb, hard_ub
            else:
                qp.lb = np.minimum(np.maximum(hard_lb, centre - widen * half), hard_ub)
                qp.ub = np.maximum(np.minimum(hard_ub, centre + widen * half), qp.lb)
            x = self._solve_qp(qp)
            if x is not None:
                return x
        return None

    def _solve(
        self, jac: np.ndarray, p_tcp: np.ndarray, quat_tcp: np.ndarray, dt: float
    ) -> SolveOutput:
        target = self.target
        # mink's FrameTask.set_target copies an SE3 each step: write the target in place.
        T = self._T_world_target
        T.wxyz_xyz[:4] = target.quat
        T.wxyz_xyz[4:] = target.p
        self.frame_task.transform_target_to_world = T
        if self.params.leaving_damping is not None and self._leaves_from_rest():
            counts = self._fallback_counts()
            out = self._solve_step(dt, self.params.leaving_damping)
            if out.ok and self._cond_after(out.dq[self._arm]) <= self._cond_now:
                out.deepens_a_leave = False  # it lowers cond
                return out
            self._leave_from_rest = False  # it would go deeper: the plain step instead
            self._restore_fallback_counts(counts)  # the discarded attempt's never ran
        may_hold = (  # a leave that goes deeper may be solved again or held
            self._leaving_singularity
            and self.singularity.hold_deepening_leaves
            and self.posture_task is not None
        )
        counts = self._fallback_counts() if may_hold else []
        out = self._solve_step(dt, self.params.damping)
        if may_hold and out.ok:
            out.deepens_a_leave = self._deepens_a_leave(out.dq)  # checked once, here
        if out.deepens_a_leave:
            # The command leads out and the step goes deeper: the posture task's pull home
            # (strong where the frame task's is weak) did it. Without that pull the step
            # follows the command; kept only if it lowers cond (else the step holds).
            self._restore_fallback_counts(counts)  # that step is not taken
            gain, self.posture_task.gain = self.posture_task.gain, 0.0
            try:
                still = self._solve_step(dt, self.params.damping)
            finally:
                self.posture_task.gain = gain
            if still.ok and not self._deepens_a_leave(still.dq):
                still.deepens_a_leave = False
                return still
            self._restore_fallback_counts(counts)  # nor this one: the step holds
        return out

    def _fallback_counts(self) -> list[int]:
        """The fallback counters (``FALLBACK_COUNTERS``) as they stand."""
        return [getattr(self, name) for name in FALLBACK_COUNTERS]

    def _restore_fallback_counts(self, counts: list[int]) -> None:
        """Set the fallback counters back (an attempt thrown away took no fallback)."""
        for name, count in zip(FALLBACK_COUNTERS, counts, strict=True):
            setattr(self, name, count)

    def _solve_step(self, dt: float, damping: float) -> SolveOutput:
        """The step's QP with global damping ``damping``, and its fallbacks."""
        self.builder.damping = damping
        qp = self.builder.build(self.configuration, dt)
        x = self._solve_qp(qp)
        if x is None and qp.G is not None:
            # Moving apart inside a margin may not fit the acceleration box: no approach.
            x = self._solve_without_recovery(dt)
            self.recovery_drops += x is not None
        if x is None and qp.G is not None and self.acceleration_limit is not None:
            # Collision rows and the acceleration box can conflict (a joint moving fast
            # toward a contact cannot both keep its margin and stay within a_max): the
            # braking plan has failed, so from here the step brakes and no longer tracks
            # the command (tracking a push into a pinch between the UR5e's floor and its
            # own upper arm used up both margins and ended 0.15 mm in contact in a soak).
            # The minimum distances are margins, not contacts: first the displacement
            # nearest to braking every joint at a_max that keeps the rows with part of
            # each margin (up to 90 %); then the one that breaks the rows least within
            # the acceleration box (the rows soft). An arm cannot exceed a_max, so a
            # command beyond it would not stop it either. Only if that fails, widen the
            # box (tracking again).
            braking = functools.partial(self._nearest_qp, self._brake_displacement(dt), dt)
            x = self._solve_with_margin_slack(braking)
            if x is not None:
                self.margin_relaxations += 1
            else:
                x = self._solve_soft_rows(braking)
                self.soft_row_solves += x is not None
            if x is None:
                x = self._solve_relaxed(qp, dt)
                self.acceleration_relaxations += x is not None
        if x is None:
            return SolveOutput(self._dq, False)
        dq = self._dq.copy()
        # Final guard: the bounds themselves (exact solvers already satisfy them; OSQP
        # may leave tolerance-sized violations). lb <= ub always (see ArmQPBuilder).
        dq[self._arm] = np.minimum(np.maximum(x, qp.lb), qp.ub)  # np.clip is slow on 7 values
        return SolveOutput(dq, True)
