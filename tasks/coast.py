"""On release, the arm stops where its braking coast ends, not back at the target.

An arm braking within its acceleration limits cannot stop at once when the command
drops to zero: it passes the target the command left, the leash drags the target along
1 cm (0.05 rad) behind it, and once the arm has stopped the frame task pulls it back
(measured on the Panda after a 0.3 m/s push: 15 mm past the release point, then 10 mm
back at up to 0.18 m/s). :class:`CoastStop` watches the released direction (and the
released rotation's axis): when the TCP stops moving forward along it, the backlog behind
the TCP that way is dropped, once, so the arm rests where it stopped.

The coast itself is unchanged (the target lagging behind helps the arm brake along the
released direction: a target that followed the TCP all the way let an iiwa 14 coast 21 mm
farther). Only the released direction's component is dropped, and only at a stop within
the coast's expected duration: a posture motion later, or in another direction, never
moves the target.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

from .rotations import quat_error
from .twist_target import TwistTarget


@dataclass(slots=True)
class _Coast:
    """One coast: the direction released and the time it may still last."""

    direction: np.ndarray
    """Unit vector, world axes: the released linear velocity's or rotation's axis."""
    remaining: float
    """Time left [s] for the stop to come in (after it, the coast ends with no catch-up)."""


def _unit(v: list[float]) -> np.ndarray:
    x, y, z = v
    return np.array(v) / math.sqrt(x * x + y * y + z * z)


class CoastStop:
    """The release state of a twist command: what was commanded, what coasts now."""

    def __init__(self) -> None:
        self.reset()

    def reset(self) -> None:
        """Forget the command and any coast (after a reset or a hold)."""
        self._commanded: list[list[float] | None] = [None, None]
        """The last nonzero linear and angular command (world axes), while it lasts."""
        self._coasts: list[_Coast | None] = [None, None]
        """The linear and the angular coast under way, if any."""
        self._p_prev: np.ndarray | None = None
        self._quat_prev: np.ndarray | None = None

    @property
    def coasting(self) -> bool:
        """Whether a linear or angular coast is under way."""
        return self._coasts[0] is not None or self._coasts[1] is not None

    def command(self, twist_world: np.ndarray, coast_time: Callable[[], float]) -> None:
        """Take this step's command ``[v; w]`` (m/s, rad/s, world axes). A linear or
        angular part that drops to zero starts a coast of at most ``coast_time()`` [s]
        (asked only then; 0: none); a nonzero part ends that part's coast.
        """
        values = twist_world.tolist()  # six floats: plain Python is fastest
        for k, part in enumerate((values[:3], values[3:])):
            if part[0] or part[1] or part[2]:
                self._commanded[k] = part
                self._coasts[k] = None
            elif self._commanded[k] is not None:
                duration = coast_time()
                if duration > 0.0:
                    self._coasts[k] = _Coast(_unit(self._commanded[k]), duration)
                self._commanded[k] = None

    def watch(
        self, target: TwistTarget, p_tcp: np.ndarray, quat_tcp: np.ndarray, dt: float
    ) -> None:
        """End each coast whose direction the TCP (position [m], wxyz) did not move
        forward in over the last step (of ``dt`` [s]), and there move ``target`` up to
        the TCP along that direction if the TCP had passed it; a coast whose time is up
        ends with no change.
        """
        p_prev, quat_prev = self._p_prev, self._quat_prev
        self._p_prev, self._quat_prev = p_tcp, quat_tcp
        linear, angular = self._coasts
        if linear is None and angular is None:
            return
        if p_prev is None:  # no motion known: nothing to follow
            self._coasts = [None, None]
            return
        moved = (  # how far the TCP went forward along each coast's direction
            None if linear is None else float((p_tcp - p_prev) @ linear.direction),
            None if angular is None else float(quat_error(quat_tcp, quat_prev) @ angular.direction),
        )
        catch_up: list[np.ndarray | None] = [None, None]
        for k, (coast, forward) in enumerate(zip(self._coasts, moved, strict=True)):
            if coast is None:
                continue
            coast.remaining -= dt
            if coast.remaining < 0.0 or forward <= 0.0:
                self._coasts[k] = None
                if coast.remaining >= 0.0:  # stopped in time: rest there
                    catch_up[k] = coast.direction
        if catch_up[0] is not None or catch_up[1] is not None:
            target.catch_up(p_tcp, quat_tcp, *catch_up)
