"""A TCP target pose driven by a commanded twist, on a leash."""

from __future__ import annotations

from dataclasses import dataclass

import mujoco
import numpy as np
from mink import SE3
from numba import types

from .exceptions import InvalidParameterError
from .jit import (
    VECTOR,
    VECTOR_IN,
    compiled,
    mju_dist3,
    mju_mulQuat,
    mju_norm3,
    mju_normalize4,
    mju_rotVecQuat,
    mju_subQuat,
)
from .rotations import quat_angle, quat_error, quat_from_rotvec, quat_mul, rotvec_quat_into


@dataclass(frozen=True)
class Leash:
    """How far the target may lead the TCP before it is pulled back.

    The leash bounds the *backlog* carried from earlier steps; the current step's
    increment ``twist * dt`` is always added on top, so the leash never caps the
    commanded speed in free space.
    """

    max_distance: float = 0.01
    """Largest TCP-to-target distance carried over [m]."""
    max_angle: float = 0.05
    """Largest TCP-to-target rotation angle carried over [rad]."""

    def __post_init__(self) -> None:
        if not (self.max_distance > 0.0 and self.max_angle > 0.0):
            raise InvalidParameterError("leash max_distance and max_angle must be > 0")


P, QUAT, P_TCP, QUAT_TCP, W_LOCAL, W_WORLD, Q_STEP, Q_NEW, SCRATCH = 0, 3, 7, 10, 14, 17, 20, 24, 28
"""Offsets in :func:`_advance`'s scratch: the target (3 + 4), the TCP (3 + 4), the
rotation vector between them (local, then world axes), a step's quaternion, a product;
and its length."""

f8 = types.float64


@compiled(
    types.void(
        VECTOR_IN, VECTOR_IN, VECTOR_IN, f8, VECTOR_IN, VECTOR_IN, f8, f8, VECTOR, VECTOR, VECTOR
    )
)
def _advance(p, quat, twist, dt, p_tcp, quat_tcp, max_distance, max_angle, p_out, quat_out, s):
    """:meth:`TwistTarget.advance_to` from ``(p, quat)`` into ``(p_out, quat_out)``: the
    leash (:meth:`TwistTarget.pull_in_to`), then the twist (6,) over ``dt`` [s], in the
    same operations on the same numbers (``s``: :data:`SCRATCH` floats).
    """
    for k in range(3):
        s[P + k], s[P_TCP + k] = p[k], p_tcp[k]
    for k in range(4):
        s[QUAT + k], s[QUAT_TCP + k] = quat[k], quat_tcp[k]
    a = s.ctypes.data
    at = lambda offset: a + 8 * offset  # noqa: E731 (an address in the scratch)
    distance = mju_dist3(at(P), at(P_TCP))
    if distance > max_distance:
        f = max_distance / distance
        for k in range(3):
            s[P + k] = s[P_TCP + k] + (s[P + k] - s[P_TCP + k]) * f
    mju_subQuat(at(W_LOCAL), at(QUAT), at(QUAT_TCP))
    angle = mju_norm3(at(W_LOCAL))
    if angle > max_angle:
        mju_rotVecQuat(at(W_WORLD), at(W_LOCAL), at(QUAT_TCP))
        f = max_angle / angle
        rotvec_quat_into(s[W_WORLD] * f, s[W_WORLD + 1] * f, s[W_WORLD + 2] * f, s, Q_STEP)
        mju_mulQuat(at(QUAT), at(Q_STEP), at(QUAT_TCP))
        mju_normalize4(at(QUAT))
    for k in range(3):
        p_out[k] = s[P + k] + twist[k] * dt
    if twist[3] != 0.0 or twist[4] != 0.0 or twist[5] != 0.0:
        rotvec_quat_into(twist[3] * dt, twist[4] * dt, twist[5] * dt, s, Q_STEP)
        mju_mulQuat(at(Q_NEW), at(Q_STEP), at(QUAT))
        mju_normalize4(at(Q_NEW))
        for k in range(4):
            quat_out[k] = s[Q_NEW + k]
    else:
        for k in range(4):
            quat_out[k] = s[QUAT + k]


class TwistTarget:
    """Integrate a world-frame twist into an accumulated ``T_world_target``.

    The twist is ``[vx, vy, vz, wx, wy, wz]``: the linear velocity of the TCP point
    [m/s] and the angular velocity about world axes through the TCP [rad/s]. Position
    and orientation integrate separately (``p += v dt``; ``R = exp(w dt) R``), so
    rotating holds the position and translating holds the orientation exactly. The
    target is never re-anchored to the measured pose except by the leash or ``reset``.
    """

    def __init__(self, leash: Leash | None = None):
        self.leash = leash or Leash()
        self.p = np.zeros(3)
        """Target position in world [m] (read-only by convention)."""
        self.quat = np.array([1.0, 0.0, 0.0, 0.0])
        """Target orientation, quaternion wxyz (read-only by convention)."""
        self._scratch = np.empty(SCRATCH)

    @property
    def T_world_target(self) -> SE3:
        """Current target pose (a copy)."""
        return SE3(wxyz_xyz=np.concatenate([self.quat, self.p]))

    def reset(self, T_world_tcp: SE3) -> None:
        """Set the target to the given (current) TCP pose."""
        wxyz_xyz = np.asarray(T_world_tcp.wxyz_xyz, dtype=float)
        self.reset_to(wxyz_xyz[4:], wxyz_xyz[:4])

    def reset_to(self, p_world: np.ndarray, quat_world: np.ndarray) -> None:
        """Set the target from a position [m] and a wxyz quaternion."""
        self.p = np.array(p_world, dtype=float)
        self.quat = np.array(quat_world, dtype=float)

    def pull_in_to(self, p_tcp: np.ndarray, quat_tcp: np.ndarray) -> bool:
        """Apply the leash toward the TCP pose; return True if the target was pulled."""
        pulled = False
        dist = mujoco.mju_dist3(self.p, p_tcp)
        if dist > self.leash.max_distance:
            self.p = p_tcp + (self.p - p_tcp) * (self.leash.max_distance / dist)
            pulled = True
        angle = quat_angle(self.quat, quat_tcp)
        if angle > self.leash.max_angle:
            w_err = quat_error(self.quat, quat_tcp)
            self.quat = quat_mul(quat_from_rotvec(w_err * (self.leash.max_angle / angle)), quat_tcp)
            pulled = True
        return pulled

    def drop_rotation_about(self, axes: np.ndarray, quat_tcp: np.ndarray) -> None:
        """Remove the orientation backlog along orthonormal world ``axes`` (rows, (k, 3)):
        rotations the arm cannot make are re-anchored to the TCP, never carried.
        """
        w_err = quat_error(self.quat, quat_tcp)
        w_err = w_err - axes.T @ (axes @ w_err)
        self.quat = quat_mul(quat_from_rotvec(w_err), quat_tcp)

    def shrink_toward(self, p_tcp: np.ndarray, quat_tcp: np.ndarray, factor: float) -> None:
        """Scale the backlog (target minus TCP) by ``factor`` in [0, 1]; 0 resets."""
        self.p = p_tcp + factor * (self.p - p_tcp)
        w_err = quat_error(self.quat, quat_tcp)
        self.quat = quat_mul(quat_from_rotvec(factor * w_err), quat_tcp)

    def catch_up(
        self,
        p_tcp: np.ndarray,
        quat_tcp: np.ndarray,
        direction: np.ndarray | None = None,
        axis: np.ndarray | None = None,
    ) -> None:
        """Drop the backlog behind the TCP along a unit world ``direction`` and about a
        unit world ``axis``: where the TCP has passed the target that way, the target
        moves up to it (that component only; the rest of the backlog stays).
        """
        if direction is not None:
            behind = float((self.p - p_tcp) @ direction)  # < 0: the TCP is ahead
            if behind < 0.0:
                self.p = self.p - behind * direction
        if axis is not None:
            w_err = quat_error(self.quat, quat_tcp)
            behind = float(w_err @ axis)
            if behind < 0.0:
                self.quat = quat_mul(quat_from_rotvec(w_err - behind * axis), quat_tcp)

    def pull_in(self, T_world_tcp: SE3) -> bool:
        """Apply the leash toward ``T_world_tcp``; return True if the target was pulled."""
        wxyz_xyz = np.asarray(T_world_tcp.wxyz_xyz)
        return self.pull_in_to(wxyz_xyz[4:], wxyz_xyz[:4])

    def advance_to(
        self, twist_world: np.ndarray, dt: float, p_tcp: np.ndarray, quat_tcp: np.ndarray
    ) -> None:
        """Leash the backlog to the TCP pose, then integrate the twist over ``dt`` [s]
        (one compiled call, :func:`_advance`).
        """
        if len(twist_world) != 6 or len(p_tcp) != 3 or len(quat_tcp) != 4:
            raise ValueError("advance_to takes a twist (6,), a position (3,), a quaternion (4,)")
        p, quat = np.empty(3), np.empty(4)
        leash = self.leash
        _advance(
            self.p, self.quat, twist_world, dt, p_tcp, quat_tcp, leash.max_distance,
            leash.max_angle, p, quat, self._scratch,
        )  # fmt: skip
        self.p, self.quat = p, quat

    def advance(self, twist_world: np.ndarray, dt: float, T_world_tcp: SE3) -> SE3:
        """Leash the backlog to ``T_world_tcp``, then integrate the twist over ``dt`` [s]."""
        wxyz_xyz = np.asarray(T_world_tcp.wxyz_xyz)
        self.advance_to(np.asarray(twist_world, float), dt, wxyz_xyz[4:], wxyz_xyz[:4])
        return self.T_world_target
