"""A TCP target pose driven by a commanded twist, on a leash."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from mink import SE3, SO3

from controller.exceptions import InvalidParameterError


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
        self._p = np.zeros(3)
        self._R = SO3.identity()

    @property
    def T_world_target(self) -> SE3:
        """Current target pose (a copy)."""
        return SE3.from_rotation_and_translation(self._R, self._p.copy())

    def reset(self, T_world_tcp: SE3) -> None:
        """Set the target to the given (current) TCP pose."""
        self._p = np.array(T_world_tcp.translation(), dtype=float)
        self._R = T_world_tcp.rotation()

    def set(self, T_world_target: SE3) -> None:
        """Set the target pose directly (e.g. to hand a target from one controller to another)."""
        self.reset(T_world_target)

    def pull_in(self, T_world_tcp: SE3) -> bool:
        """Apply the leash toward ``T_world_tcp``; return True if the target was pulled."""
        pulled = False
        p_tcp = T_world_tcp.translation()
        d = self._p - p_tcp
        dist = float(np.linalg.norm(d))
        if dist > self.leash.max_distance:
            self._p = p_tcp + d * (self.leash.max_distance / dist)
            pulled = True
        R_tcp = T_world_tcp.rotation()
        w_err = (self._R @ R_tcp.inverse()).log()
        angle = float(np.linalg.norm(w_err))
        if angle > self.leash.max_angle:
            self._R = SO3.exp(w_err * (self.leash.max_angle / angle)) @ R_tcp
            pulled = True
        return pulled

    def advance(self, twist_world: np.ndarray, dt: float, T_world_tcp: SE3) -> SE3:
        """Leash the backlog to ``T_world_tcp``, then integrate the twist over ``dt`` [s]."""
        self.pull_in(T_world_tcp)
        self._p = self._p + twist_world[:3] * dt
        self._R = SO3.exp(twist_world[3:] * dt) @ self._R
        return self.T_world_target
