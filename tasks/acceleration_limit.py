"""Joint acceleration limits as a mink limit (mink has none)."""

from __future__ import annotations

import mink
import numpy as np

from .arm import Arm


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
            self._dt = dt
            self._a2 = np.tile(self.a_max, 2)
            self._gap_max = np.concatenate([self.q_max, -self.q_min])
            # Beyond this gap [rad] every joint can stop from its top speed v_max.
            v = self.v_max
            self._braking_range = (
                float(np.max(v**2 / (2 * self.a_max) + 2 * v * dt)) / self.braking_margin
            )
            self._v_stop = (
                None
                if self.max_stopping_distance is None
                else braking_speed(np.full(len(v), self.max_stopping_distance), self.a_max, dt)
            )
            self._dv = self.a_max * dt
        q = configuration.data.qpos[self._qsel]
        gaps = self.braking_margin * (self._gap_max - np.concatenate([q, -q]))  # to upper, to lower
        dv = self._dv
        v_hi = self.qdot_prev + dv
        v_lo = self.qdot_prev - dv
        # Some joint could not stop from full speed (14 floats: plain Python is fastest).
        if min(gaps.tolist()) < self._braking_range:
            n = len(q)
            v_brake = braking_speed(gaps, self._a2, dt)
            v_hi = np.minimum(v_hi, v_brake[:n])
            v_lo = np.maximum(v_lo, -v_brake[n:])
        if self._v_stop is not None:  # never empty: at worst, brake at the full rate
            v_hi = np.maximum(np.minimum(v_hi, self._v_stop), self.qdot_prev - dv)
            v_lo = np.minimum(np.maximum(v_lo, -self._v_stop), self.qdot_prev + dv)
        if self.velocity_profile is not None:
            # Evaluated where the joint would be at the end of the step at that speed:
            # the profile falls toward a limit, so this holds over the whole step.
            lo, hi = profile_velocity_bounds(q, self.v_max, *self.velocity_profile)
            hi = profile_velocity_bounds(q + hi * dt, self.v_max, *self.velocity_profile)[1]
            lo = profile_velocity_bounds(q + lo * dt, self.v_max, *self.velocity_profile)[0]
            v_hi = np.maximum(np.minimum(v_hi, self.profile_margin * hi), self.qdot_prev - dv)
            v_lo = np.minimum(np.maximum(v_lo, self.profile_margin * lo), self.qdot_prev + dv)
        if self.j_max is not None:
            # |qddot_k - qddot_{k-1}| <= j_max dt, within the box above (never empty: the
            # previous acceleration was within a_max, so its jerk window meets the box).
            dj = self.j_max * dt
            j_lo = self.qdot_prev + (self.qddot_prev - dj) * dt
            j_hi = self.qdot_prev + (self.qddot_prev + dj) * dt
            v_lo, v_hi = (
                np.maximum(v_lo, np.minimum(j_lo, v_hi)),
                np.minimum(v_hi, np.maximum(j_hi, v_lo)),
            )
        return v_lo * dt, v_hi * dt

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


def brake(qdot_arm: np.ndarray, a_max: np.ndarray, dt: float) -> np.ndarray:
    """Velocity after one step of full braking [rad/s]: |v| reduced by a_max dt, to 0."""
    return np.sign(qdot_arm) * np.maximum(np.abs(qdot_arm) - a_max * dt, 0.0)


__all__ = ["AccelerationLimit", "brake", "braking_speed"]
