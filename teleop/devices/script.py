"""Scripts and replays as a command source: one ScriptTick per control tick."""

from __future__ import annotations

import numpy as np

from ..scripts import ScriptTick
from .base import CommandSource, DeviceCommand
from .keyboard import RAW_NAMES, command_from_keys


class ScriptSource(CommandSource):
    """Plays a list of ticks; ``finished`` after the last one.

    A tick with held keys maps them like the keyboard does; a tick with a twist gives
    the final world twist (``in_world``), which is how a logged session of any device
    replays exactly. ``raw_names`` and the ticks' ``raw`` carry the recorded device's
    axes through, so a replay's log matches the original's.
    """

    name = "script"

    def __init__(
        self,
        ticks: list[ScriptTick],
        device: str = "script",
        raw_names: tuple[str, ...] = RAW_NAMES,
    ):
        self.ticks = ticks
        self.device = device
        """The device the ticks came from (a replayed log's device)."""
        self.raw_names = tuple(raw_names)
        self._next = 0

    @property
    def finished(self) -> bool:
        """True once every tick has been played."""
        return self._next >= len(self.ticks)

    def __len__(self) -> int:
        return len(self.ticks)

    def poll(self, now: float) -> DeviceCommand:
        """The next tick's command (a stalled, empty command once finished)."""
        if self.finished:
            return DeviceCommand(fresh=False)
        tick = self.ticks[self._next]
        self._next += 1
        raw = np.zeros(len(self.raw_names)) if tick.raw is None else tick.raw
        if tick.twist is None:
            keyed = command_from_keys(tick.held, fresh=tick.fresh)
            return DeviceCommand(
                twist=keyed.twist,
                fresh=tick.fresh,
                actions=tick.actions,
                raw=keyed.raw if tick.raw is None else tick.raw,
                keys=keyed.keys,
                status=tick.device_status,
            )
        return DeviceCommand(
            twist=np.asarray(tick.twist, float),
            fresh=tick.fresh,
            actions=tick.actions,
            raw=raw,
            keys=tuple(tick.held),
            in_world=True,
            status=tick.device_status,
        )
