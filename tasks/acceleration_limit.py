"""Joint acceleration limits as a mink limit (mink has none)."""

from __future__ import annotations

import mink
import numpy as np

from .arm import Arm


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
        self, robot: Arm, braking_margin: float = 0.9, max_stopping_distance: float | None = None
    ):
        self.indices = robot.dof_idx.copy()
        self.indices.setflags(write=False)
        self.qpos_idx = robot.qpos_idx
        self.a_max = robot.a_max.copy()
        self.v_max = robot.v_max.copy()
        self.q_min, self.q_max = robot.q_min, robot.q_max
        self.braking_margin = braking_margin
        self.max_stopping_distance = max_stopping_distance
        """If set [rad]: no joint moves faster than it can stop within this distance (arms
        with low acceleration limits: near a singularity joint speeds grow, and braking
        from them would carry the arm deep into it)."""
        self.nv = robot.model.nv
        self._dt = None
        self.qdot_prev = np.zeros(len(self.indices))
        """Arm joint velocity of the previous step [rad/s]."""

    def set_previous_velocity(self, qdot_arm: np.ndarray) -> None:
        """Record the arm velocity just applied [rad/s]."""
        self.qdot_prev = np.array(qdot_arm, dtype=float)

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
        q = configuration.q[self.qpos_idx]
        gaps = self.braking_margin * (self._gap_max - np.concatenate([q, -q]))  # to upper, to lower
        dv = self.a_max * dt
        v_hi = self.qdot_prev + dv
        v_lo = self.qdot_prev - dv
        if gaps.min() < self._braking_range:  # some joint could not stop from full speed
            n = len(q)
            v_brake = braking_speed(gaps, self._a2, dt)
            v_hi = np.minimum(v_hi, v_brake[:n])
            v_lo = np.maximum(v_lo, -v_brake[n:])
        if self._v_stop is not None:  # never empty: at worst, brake at the full rate
            v_hi = np.maximum(np.minimum(v_hi, self._v_stop), self.qdot_prev - dv)
            v_lo = np.minimum(np.maximum(v_lo, -self._v_stop), self.qdot_prev + dv)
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
