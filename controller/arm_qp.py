"""The mink QP restricted to the arm's degrees of freedom, assembled without waste.

Objective: each mink task's own weighted residual ``(W_i J_i, W_i e_i, mu_i)``
(``Task.compute_qp_residual``), exactly as ``mink.build_ik`` stacks them, so

    H = sum_i (W_i J_i)^T (W_i J_i) + (damping + sum_i mu_i) I,   c = -sum_i (W_i e_i)^T (W_i J_i)

on the arm columns. Non-arm dofs (the fingers) are frozen, which mink documents as
equivalent to deleting them (``DofFreezingTask`` passed as a constraint).

Limits: box-shaped mink limits (``ConfigurationLimit`` on hinge/slide joints,
``VelocityLimit``, and ours that define ``box_bounds``) become variable bounds with the
limits' own parameters and formulas (no constant ``[I; -I]`` rows rebuilt per step);
any other limit (``CollisionAvoidanceLimit``) contributes its ``G dq <= h`` rows.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import mink
import numpy as np
from numba import types

from tasks.collision import CollisionLimit, collision_rows
from tasks.jit import (
    INDICES,
    MATRIX_IN,
    VECTOR,
    VECTOR_IN,
    add_to_diagonal,
    compiled,
    maximum,
    minimum,
)

from .robot import Robot


@dataclass
class ArmQP:
    """``min 1/2 x'Hx + c'x  s.t.  lb <= x <= ub,  G x <= h`` over arm displacements [rad]."""

    H: np.ndarray
    c: np.ndarray
    lb: np.ndarray
    ub: np.ndarray
    G: np.ndarray | None = None
    h: np.ndarray | None = None


IMPLIED_TOLERANCE = 1e-9
"""A row is dropped as implied only if no point of the box comes within this of its
bound [m or rad, the row's units]: rounding in the test cannot make a binding row look
implied."""


def without_implied_rows(qp: ArmQP) -> ArmQP:
    """The same QP without the rows ``G_i x <= h_i`` that its bounds already imply.

    Over the box ``lb <= x <= ub`` the largest ``G_i x`` is ``G_i c + |G_i| r`` (centre
    ``c``, half-widths ``r``); where even that is below ``h_i`` the row can never bind,
    and dropping it changes neither the feasible set nor the minimiser (a standard
    presolve step). Collision rows in the detection range are mostly of this kind: on
    the bench stream every one was (the acceleration box is the tighter limit far from a
    contact). ``qp`` itself is not changed; a QP with no rows left has ``G = h = None``.
    """
    if qp.G is None:
        return qp
    keep = np.empty(len(qp.h), dtype=np.bool_)
    kept = _binding_rows(qp.G, qp.h, qp.lb, qp.ub, IMPLIED_TOLERANCE, keep)
    if kept == len(keep):
        return qp
    if kept == 0:
        return ArmQP(qp.H, qp.c, qp.lb, qp.ub)
    return ArmQP(qp.H, qp.c, qp.lb, qp.ub, qp.G[keep], qp.h[keep])


@compiled(types.intp(MATRIX_IN, VECTOR_IN, VECTOR_IN, VECTOR_IN, types.float64, types.boolean[::1]))
def _binding_rows(G, h, lb, ub, tolerance, keep):
    """:func:`without_implied_rows`' test into ``keep`` (True: row ``i`` can come within
    ``tolerance`` of ``h_i`` on the box), returning how many rows it keeps. Each row's
    largest value is summed joint by joint (numpy's two matrix products on a few rows
    and seven joints cost about 70 k instructions a collision step).
    """
    kept = 0
    for i in range(G.shape[0]):
        top = 0.0
        for j in range(G.shape[1]):
            centre = 0.5 * (lb[j] + ub[j])
            half = 0.5 * (ub[j] - lb[j])
            top += G[i, j] * centre + abs(G[i, j]) * half
        keep[i] = top > h[i] - tolerance
        kept += keep[i]
    return kept


@compiled(types.void(VECTOR_IN, INDICES, VECTOR, VECTOR, VECTOR, VECTOR, VECTOR, VECTOR))
def _hard_box(qpos, qpos_idx, g, g_lower, g_upper, v_dt, lb, ub):
    """:meth:`ArmQPBuilder.hard_bounds` into ``lb``, ``ub`` [rad], joint by joint in
    numpy's order: ``max(-v dt, g lower - g q)``, ``min(v dt, g upper - g q)``.
    """
    for i in range(len(qpos_idx)):
        gq = g[i] * qpos[qpos_idx[i]]
        lb[i] = maximum(-v_dt[i], g_lower[i] - gq)
        ub[i] = minimum(v_dt[i], g_upper[i] - gq)


@compiled(types.void(VECTOR, VECTOR, VECTOR_IN, VECTOR_IN))
def _intersect(lb, ub, lo, hi):
    """``[lb, ub]`` intersected with ``[lo, hi]`` in place; where that is empty, the
    point of ``[lb, ub]`` nearest to it (``lb <= ub`` stays true).
    """
    for i in range(len(lb)):
        new_lb = minimum(maximum(lb[i], lo[i]), ub[i])
        ub[i] = maximum(minimum(ub[i], hi[i]), new_lb)
        lb[i] = new_lb


class ArmQPBuilder:
    """Assemble :class:`ArmQP` each step from mink tasks and limits."""

    def __init__(
        self, robot: Robot, tasks: Sequence[mink.Task], limits: Sequence[mink.Limit], damping: float
    ):
        self.robot = robot
        self.tasks = list(tasks)
        self.damping = damping
        self.arm = robot.dof_sel
        n = robot.n_arm
        self._velocity_bounds = np.full(n, np.inf)
        self._dt: float | None = None  # the step the cached velocity bounds are for
        # Position limits folded into per-joint arrays: ub = g * upper - g * q, etc.
        self._g = np.zeros(n)
        self._qpos_idx = np.array(robot.qpos_idx, dtype=np.int64)  # compiled: writable
        self._g_upper = np.full(n, np.inf)
        self._g_lower = np.full(n, -np.inf)
        self._W: np.ndarray | None = None
        self.box_limits: list = []  # limits with their own box_bounds(configuration, dt)
        self.row_limits: list[mink.Limit] = []
        dof_to_arm = {int(d): i for i, d in enumerate(robot.dof_idx)}
        for limit in limits:
            if isinstance(limit, mink.ConfigurationLimit) and len(limit._ball_qposadr) == 0:
                for d in limit.indices:
                    if int(d) not in dof_to_arm:
                        continue
                    i = dof_to_arm[int(d)]
                    if self._g[i] != 0.0:
                        raise ValueError("two ConfigurationLimits on one joint are not supported")
                    qadr = robot.qpos_idx[i]
                    self._g[i] = limit.gain
                    self._g_upper[i] = limit.gain * limit.upper[qadr]
                    self._g_lower[i] = limit.gain * limit.lower[qadr]
            elif isinstance(limit, mink.VelocityLimit):
                for d, v in zip(limit.indices, limit.limit, strict=True):
                    if int(d) in dof_to_arm:
                        i = dof_to_arm[int(d)]
                        self._velocity_bounds[i] = min(self._velocity_bounds[i], v)
            elif hasattr(limit, "box_bounds"):
                self.box_limits.append(limit)
            else:
                self.row_limits.append(limit)
        self.collision_limits = [lim for lim in self.row_limits if isinstance(lim, CollisionLimit)]
        self.other_row_limits = [lim for lim in self.row_limits if lim not in self.collision_limits]

    def hard_bounds(
        self, configuration: mink.Configuration, dt: float
    ) -> tuple[np.ndarray, np.ndarray]:
        """Bounds from the position and velocity limits alone [rad] (always lb <= 0 <= ub
        inside the position limits).
        """
        if dt != self._dt:
            self._dt = dt
            self._v_dt = self._velocity_bounds * dt
        lb, ub = np.empty(len(self._g)), np.empty(len(self._g))
        qpos = configuration.data.qpos
        _hard_box(qpos, self._qpos_idx, self._g, self._g_lower, self._g_upper, self._v_dt, lb, ub)
        return lb, ub

    def bounds(self, configuration: mink.Configuration, dt: float) -> tuple[np.ndarray, np.ndarray]:
        """Variable bounds on arm displacements from the box-shaped limits [rad].

        Position and velocity limits take precedence: any other box (the acceleration
        limit) is intersected with them and, where that would be empty, moved to their
        nearest point, so the bounds are never infeasible.
        """
        lb, ub = self.hard_bounds(configuration, dt)
        for limit in self.box_limits:
            _intersect(lb, ub, *limit.box_bounds(configuration, dt))
        return lb, ub

    def build(self, configuration: mink.Configuration, dt: float) -> ArmQP:
        """The QP at the current configuration."""
        arm = self.arm
        if self._W is None:  # the stacked residual's shape is fixed: fill one buffer
            rows = [task.compute_qp_residual(configuration)[1].shape[0] for task in self.tasks]
            self._W = np.empty((sum(rows), self.robot.n_arm))
            self._e = np.empty(sum(rows))
            self._rows = [int(x) for x in np.cumsum([0, *rows])]
            self._blocks: list[np.ndarray | None] = [None] * len(self.tasks)
        W, e, r, blocks = self._W, self._e, self._rows, self._blocks
        mu = self.damping
        for i, task in enumerate(self.tasks):
            wj, we, mu_i = task.compute_qp_residual(configuration)
            if wj is not blocks[i]:  # a constant block (the posture task's) is copied once
                W[r[i] : r[i + 1]] = wj[:, arm]
                # Only a read-only array owning its data cannot change behind our back.
                blocks[i] = None if wj.flags.writeable or wj.base is not None else wj
            e[r[i] : r[i + 1]] = we
            mu += mu_i
        H = W.T @ W
        add_to_diagonal(H, mu)
        c = -(e @ W)
        lb, ub = self.bounds(configuration, dt)
        G, h = self.rows(configuration, dt)
        return ArmQP(H, c, lb, ub, G, h)

    def rows(
        self, configuration: mink.Configuration, dt: float
    ) -> tuple[np.ndarray | None, np.ndarray | None]:
        """The row limits' ``G dq <= h`` on the arm columns (None, None: no row in range)."""
        parts = []
        if self.collision_limits:  # their rows in one batch, only pairs in range
            G, h = collision_rows(self.collision_limits, configuration, dt)
            if G is not None:
                parts.append((G, h))
        for limit in self.other_row_limits:
            r = limit.compute_qp_inequalities(configuration, dt)
            if not r.inactive:
                active = np.isfinite(r.h)  # mink's rows out of detection range bound nothing
                if active.any():
                    parts.append((r.G[active], r.h[active]))
        if not parts:
            return None, None
        if len(parts) == 1:
            return parts[0][0][:, self.arm], parts[0][1]
        G = np.vstack([G[:, self.arm] for G, _ in parts])
        return G, np.concatenate([h for _, h in parts])
