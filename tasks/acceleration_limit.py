"""Joint acceleration limits as a mink limit (mink has none).

The box is one compiled loop over the joints (:func:`_velocity_box`), the formulas of
:func:`braking_speed` and :func:`profile_velocity_bounds` element by element in the same
order, so to the last bit the same numbers: through numpy's elementwise calls it cost
48 k instructions a step on the Panda and 437 k on the FR3 (with the velocity profile
and the jerk bound), mostly the calls' own cost on seven floats.
"""

from __future__ import annotations

import math

import mink
import numpy as np
from numba import types

from .arm import Arm
from .jit import INDICES, MATRIX, VECTOR, VECTOR_IN, compiled, maximum, minimum

f8 = types.float64


def profile_velocity_bounds(
    q: np.ndarray,
    v_max: np.ndarray,
    dq_offset: np.ndarray,
    ddq_dec: np.ndarray,
    q_low: np.ndarray,
    q_up: np.ndarray,
) -> tuple[np.ndarray, np.ndarray]:
    """Franka's position-dependent joint velocity limits (lower, upper) [rad/s] at ``q``.

    ``upper = min(v_max, max(0, -dq_offset + sqrt(max(0, 2 ddq_dec (q_up - q)))))`` and
    ``lower = max(-v_max, min(0, dq_offset - sqrt(max(0, 2 ddq_dec (q - q_low)))))``.
    """
    upper = np.minimum(
        v_max, np.maximum(0.0, -dq_offset + np.sqrt(np.maximum(0.0, 2 * ddq_dec * (q_up - q))))
    )
    lower = np.maximum(
        -v_max, np.minimum(0.0, dq_offset - np.sqrt(np.maximum(0.0, 2 * ddq_dec * (q - q_low))))
    )
    return lower, upper


def braking_speed(distance: np.ndarray, a_max: np.ndarray, dt: float) -> np.ndarray:
    """Largest speed [rad/s] from which a joint can stop within ``distance`` [rad].

    Discrete time: the speed drops by at most ``a_max * dt`` per step, so from
    ``m * a_max * dt`` a joint covers ``a_max dt^2 m (m + 1) / 2`` before it stops.
    """
    step = a_max * dt
    m = 0.5 * (np.sqrt(1.0 + 8.0 * np.maximum(distance, 0.0) / (step * dt)) - 1.0)
    return np.floor(m) * step


STOP, PROFILE, JERK = 1, 2, 4
"""Flags of :func:`_velocity_box`: the optional bounds it applies (the stopping speed,
the velocity profile, the jerk bound); the braking distance is always applied."""

DV, V_STOP, V_MAX, DQ_OFFSET, DDQ_DEC, Q_LOW, Q_UP, DJ, N_ROWS = range(9)
"""Rows of :func:`_velocity_box`'s per-joint constants (``a_max dt``, the stopping
speed, ``v_max``, the velocity profile's four arrays, ``j_max dt``)."""


@compiled("f8(f8, f8, f8)")
def _braking_speed(distance, step, dt):
    """:func:`braking_speed` of one joint (``step = a_max dt``)."""
    m = 0.5 * (math.sqrt(1.0 + 8.0 * maximum(distance, 0.0) / (step * dt)) - 1.0)
    return math.floor(m) * step


@compiled("f8(f8, f8, f8, f8, f8)")
def _profile_upper(q, v_max, dq_offset, ddq_dec, q_up):
    """:func:`profile_velocity_bounds`' upper bound of one joint [rad/s]."""
    room = maximum(0.0, 2.0 * ddq_dec * (q_up - q))
    return minimum(v_max, maximum(0.0, -dq_offset + math.sqrt(room)))


@compiled("f8(f8, f8, f8, f8, f8)")
def _profile_lower(q, v_max, dq_offset, ddq_dec, q_low):
    """:func:`profile_velocity_bounds`' lower bound of one joint [rad/s]."""
    room = maximum(0.0, 2.0 * ddq_dec * (q - q_low))
    return maximum(-v_max, minimum(0.0, dq_offset - math.sqrt(room)))


@compiled(
    types.void(
        VECTOR_IN, INDICES, VECTOR_IN, VECTOR_IN, f8, MATRIX, VECTOR, f8, f8, f8, types.int64,
        VECTOR, VECTOR,
    )
)  # fmt: skip
def _velocity_box(
    qpos, qpos_idx, qdot_prev, qddot_prev, dt, rows, gap_max, braking_margin, braking_range,
    profile_margin, flags, lo, hi,
):  # fmt: skip
    """``AccelerationLimit.box_bounds`` into ``lo``, ``hi`` [rad]: ``|dv| <= a_max dt``,
    the braking distance, then the bounds ``flags`` name, in that order (``rows``: the
    per-joint constants, ``gap_max``: ``[q_max, -q_min]``).
    """
    n = len(qpos_idx)
    brake = False  # some joint could not stop from full speed
    for i in range(n):
        q = qpos[qpos_idx[i]]
        if (
            braking_margin * (gap_max[i] - q) < braking_range
            or braking_margin * (gap_max[n + i] - -q) < braking_range
        ):
            brake = True
    for i in range(n):
        q = qpos[qpos_idx[i]]
        v0, dv = qdot_prev[i], rows[DV, i]
        v_hi = v0 + dv
        v_lo = v0 - dv
        if brake:  # toward the upper limit, then the lower (the gap to it as -q's)
            v_hi = minimum(v_hi, _braking_speed(braking_margin * (gap_max[i] - q), dv, dt))
            v_down = _braking_speed(braking_margin * (gap_max[n + i] - -q), dv, dt)
            v_lo = maximum(v_lo, -v_down)
        if flags & STOP:
            v_hi = maximum(minimum(v_hi, rows[V_STOP, i]), v0 - dv)
            v_lo = minimum(maximum(v_lo, -rows[V_STOP, i]), v0 + dv)
        if flags & PROFILE:
            v_max, off, dec = rows[V_MAX, i], rows[DQ_OFFSET, i], rows[DDQ_DEC, i]
            q_low, q_up = rows[Q_LOW, i], rows[Q_UP, i]
            top = _profile_upper(q, v_max, off, dec, q_up)
            bottom = _profile_lower(q, v_max, off, dec, q_low)
            top = _profile_upper(q + top * dt, v_max, off, dec, q_up)
            bottom = _profile_lower(q + bottom * dt, v_max, off, dec, q_low)
            v_hi = maximum(minimum(v_hi, profile_margin * top), v0 - dv)
            v_lo = minimum(maximum(v_lo, profile_margin * bottom), v0 + dv)
        if flags & JERK:
            dj = rows[DJ, i]
            j_lo = v0 + (qddot_prev[i] - dj) * dt
            j_hi = v0 + (qddot_prev[i] + dj) * dt
            v_lo, v_hi = maximum(v_lo, minimum(j_lo, v_hi)), minimum(v_hi, maximum(j_hi, v_lo))
        lo[i] = v_lo * dt
        hi[i] = v_hi * dt


class AccelerationLimit(mink.Limit):
    r"""``|qdot_k - qdot_{k-1}| <= a_max dt`` on the arm joints, plus braking distance.

    In mink's displacement form, with :math:`\Delta q = \dot q_k\, dt`:

    .. math::

        (\dot q_{k-1} - a_{max} dt)\, dt \le \Delta q \le (\dot q_{k-1} + a_{max} dt)\, dt

    and, so that the position limits never demand more than ``a_max`` to stop, the
    speed toward each position limit is capped at :func:`braking_speed` of the
    remaining distance (scaled by ``braking_margin``). The controller must call
    :meth:`set_previous_velocity` after every step (``Controller.step`` does).

    Attributes:
        indices: dof indices of the limited joints.
        a_max: acceleration limits [rad/s^2].

    """

    def __init__(
        self,
        robot: Arm,
        braking_margin: float = 0.9,
        max_stopping_distance: float | None = None,
        velocity_profile: tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray] | None = None,
        j_max: np.ndarray | None = None,
        profile_margin: float = 0.9,
    ):
        self.indices = robot.dof_idx.copy()
        self.indices.setflags(write=False)
        self.qpos_idx = robot.qpos_idx
        self._qsel = robot.qpos_sel
        self.a_max = robot.a_max.copy()
        self.v_max = robot.v_max.copy()
        self.q_min, self.q_max = robot.q_min, robot.q_max
        self.braking_margin = braking_margin
        self.max_stopping_distance = max_stopping_distance
        """If set [rad]: no joint moves faster than it can stop within this distance (arms
        with low acceleration limits: near a singularity joint speeds grow, and braking
        from them would carry the arm deep into it)."""
        self.velocity_profile = velocity_profile
        """(dq_offset [rad/s], ddq_dec [rad/s^2], q_low, q_up [rad]) of Franka's
        position-dependent velocity limits, or None. The bound used is
        ``profile_margin`` times the profile at the current position."""
        self.profile_margin = profile_margin
        self.j_max = None if j_max is None else np.asarray(j_max, float)
        """Jerk limits [rad/s^3] between successive commands, or None."""
        self.nv = robot.model.nv
        self._dt = None
        self._gap_max = np.concatenate([self.q_max, -self.q_min])
        """Each joint's range to its upper limit, then to its lower, from q = 0 [rad]."""
        self._qpos_idx = np.array(self.qpos_idx, dtype=np.int64)  # compiled: writable
        self._qpos_last = int(self._qpos_idx.max())
        self.qdot_prev = np.zeros(len(self.indices))
        """Arm joint velocity of the previous step [rad/s]."""
        self.qddot_prev = np.zeros(len(self.indices))
        """Arm joint acceleration of the previous step [rad/s^2] (for the jerk bound)."""

    def set_previous_velocity(self, qdot_arm: np.ndarray, dt: float | None = None) -> None:
        """Record the arm velocity just applied [rad/s] (and, given ``dt`` [s], the
        acceleration it took; without ``dt`` the arm is taken to be unaccelerated).
        """
        qdot_arm = np.array(qdot_arm, dtype=float)
        if self.j_max is not None:  # only the jerk bound reads it
            self.qddot_prev = (
                np.zeros(len(qdot_arm)) if dt is None else (qdot_arm - self.qdot_prev) / dt
            )
        self.qdot_prev = qdot_arm

    def box_bounds(
        self, configuration: mink.Configuration, dt: float
    ) -> tuple[np.ndarray, np.ndarray]:
        """Bounds on the arm displacement [rad] (lower, upper)."""
        if dt != self._dt:
            self._set_step(dt)
        qpos = np.asarray(configuration.data.qpos, dtype=float)
        if len(qpos) <= self._qpos_last:  # the loop reads qpos unchecked
            raise ValueError(
                f"qpos has {len(qpos)} entries, the arm's joints read up to index "
                f"{self._qpos_last}: pass the model's whole qpos"
            )
        lo, hi = np.empty(len(self.indices)), np.empty(len(self.indices))
        _velocity_box(
            qpos, self._qpos_idx, self.qdot_prev, self.qddot_prev, dt,
            self._rows, self._gap_max, self.braking_margin, self._braking_range,
            self.profile_margin, self._flags, lo, hi,
        )  # fmt: skip
        return lo, hi

    def _set_step(self, dt: float) -> None:
        """The per-joint constants of ``dt`` [s] (:func:`_velocity_box`'s ``rows``)."""
        self._dt = dt
        n, v = len(self.indices), self.v_max
        rows = np.zeros((N_ROWS, n))
        rows[DV] = self.a_max * dt
        flags = 0
        if self.max_stopping_distance is not None:  # never empty: at worst, full braking
            flags |= STOP
            rows[V_STOP] = braking_speed(np.full(n, self.max_stopping_distance), self.a_max, dt)
        if self.velocity_profile is not None:
            # Evaluated where the joint would be at the end of the step at that speed:
            # the profile falls toward a limit, so this holds over the whole step.
            flags |= PROFILE
            rows[V_MAX] = v
            rows[DQ_OFFSET : Q_UP + 1] = self.velocity_profile
        if self.j_max is not None:
            # |qddot_k - qddot_{k-1}| <= j_max dt, within the box above (never empty: the
            # previous acceleration was within a_max, so its jerk window meets the box).
            flags |= JERK
            rows[DJ] = self.j_max * dt
        self._rows, self._flags = rows, flags
        # Beyond this gap [rad] every joint can stop from its top speed v_max.
        self._braking_range = (
            float(np.max(v**2 / (2 * self.a_max) + 2 * v * dt)) / self.braking_margin
        )

    def compute_qp_inequalities(
        self, configuration: mink.Configuration, dt: float
    ) -> mink.Constraint:
        """The same bounds as ``G dq <= h`` rows (for ``mink.build_ik``)."""
        lo, hi = self.box_bounds(configuration, dt)
        n = len(self.indices)
        G = np.zeros((2 * n, self.nv))
        G[np.arange(n), self.indices] = 1.0
        G[n + np.arange(n), self.indices] = -1.0
        return mink.Constraint(G=G, h=np.concatenate([hi, -lo]))


@compiled(types.boolean(VECTOR_IN, VECTOR_IN, types.float64, VECTOR))
def braking_displacement(v, two_a_max, dt, out):
    """How far each joint goes before it can be at rest [rad], into ``out``: its braking
    distance at ``a_max`` from ``v`` [rad/s] (``two_a_max`` = 2 a_max) plus one step of
    ``dt`` [s] of latency, ``v |v| / (2 a_max) + v dt`` in numpy's operations and order
    (the same floats; the numpy expression cost 20 k instructions a step, its ``any()``
    10 k). True if any joint moves.
    """
    moving = False
    for i in range(v.shape[0]):
        out[i] = v[i] * abs(v[i]) / two_a_max[i] + v[i] * dt
        moving = moving or out[i] != 0.0
    return moving


def brake(qdot_arm: np.ndarray, a_max: np.ndarray, dt: float) -> np.ndarray:
    """Velocity after one step of full braking [rad/s]: |v| reduced by a_max dt, to 0."""
    return np.sign(qdot_arm) * np.maximum(np.abs(qdot_arm) - a_max * dt, 0.0)


__all__ = ["AccelerationLimit", "brake", "braking_speed"]
