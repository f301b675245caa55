"""The command-source seam: every input device, script and replay yields a DeviceCommand.

A source is polled once per control tick from the control loop (never from a device
thread) and returns what the operator commands now. The session never asks which
device it has.
"""

from __future__ import annotations

import abc
from dataclasses import dataclass, field

import numpy as np

from ..keymap import Action

FULL_SPEED = (0.15, 0.5)
"""Twist magnitude at full deflection and speed scale 1: linear [m/s], angular [rad/s]."""


@dataclass(frozen=True)
class DeviceCommand:
    """What a command source delivers at one tick.

    ``twist`` is ``[vx, vy, vz, wx, wy, wz]`` [m/s, rad/s] in the session's command
    frame (world or tool) at speed scale 1: full deflection of one axis is 0.15 m/s or
    0.5 rad/s. The session applies the speed scale and the frame. Scripts and replays
    that already know the final world twist set ``in_world``.
    """

    twist: np.ndarray = field(default_factory=lambda: np.zeros(6))
    fresh: bool = True
    """True if the device delivered anything since the last poll (or is at rest and
    alive). False: the controller repeats the last command, then its 0.1 s timeout
    brakes the arm."""
    actions: tuple[Action, ...] = ()
    raw: np.ndarray = field(default_factory=lambda: np.zeros(0))
    """The device's own axes and buttons, as it reported them (for the log)."""
    keys: tuple[str, ...] = ()
    """Held key tokens (keyboards and the browser; empty for other devices)."""
    in_world: bool = False
    """``twist`` is the final world twist: no speed scale, no frame change."""
    status: str = "ok"
    """"ok" or "device lost" (shown on the HUD and logged)."""


class CommandSource(abc.ABC):
    """An input device, a script or a replay, polled once per control tick."""

    name: str = "source"
    raw_names: tuple[str, ...] = ()
    """Names of the entries of ``DeviceCommand.raw``."""

    def start(self) -> None:
        """Open the device (raise a ``DeviceError`` with a one-line fix if it cannot)."""

    @abc.abstractmethod
    def poll(self, now: float) -> DeviceCommand:
        """The command at control time ``now`` [s]."""

    def stop(self) -> None:
        """Release the device (idempotent)."""

    @property
    def finished(self) -> bool:
        """True when a finite source (a script) has no more ticks."""
        return False

    def __enter__(self) -> CommandSource:
        self.start()
        return self

    def __exit__(self, *exc: object) -> None:
        self.stop()
