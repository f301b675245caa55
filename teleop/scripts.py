"""Scripted command streams (headless sessions) and replay of session logs.

A script is a list of :class:`ScriptTick`, one per control tick. A tick either
holds keys (mapped to a twist like the keyboard is) or gives the world twist
directly, and may fire actions.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

from controller.exceptions import SessionLogError

from .keymap import Action
from .session_log import LoadedLog


@dataclass(frozen=True)
class ScriptTick:
    """Input for one tick."""

    held: tuple[str, ...] = ()
    twist: np.ndarray | None = None
    """World twist [m/s, rad/s]; if given it replaces the held keys' twist."""
    actions: tuple[Action, ...] = ()
    fresh: bool = True
    """False: no fresh command this tick (a stalled input, replayed as such)."""
    raw: np.ndarray | None = None
    """The recorded device's raw axes (replays), logged again as they were."""
    device_status: str = "ok"


def hold(keys: tuple[str, ...], seconds: float, rate: float) -> list[ScriptTick]:
    """Hold keys for a duration [s]."""
    return [ScriptTick(held=keys) for _ in range(round(seconds * rate))]


def press(action: Action) -> list[ScriptTick]:
    """Fire one action on a tick with no keys held."""
    return [ScriptTick(actions=(action,))]


def circle(
    rate: float, radius: float = 0.08, period: float = 5.0, loops: int = 2
) -> list[ScriptTick]:
    """A smooth circle in the y-z plane in front of the robot, after 1 s still.

    Speed ``2 pi radius / period`` (0.10 m/s by default); starts and ends at the start pose.
    """
    omega = 2 * np.pi / period
    ticks = hold((), 1.0, rate)
    n = round(loops * period * rate)
    for k in range(n):
        t = k / rate
        v = radius * omega * np.array([0.0, -np.sin(omega * t), np.cos(omega * t)])
        ticks.append(ScriptTick(twist=np.r_[v, 0.0, 0.0, 0.0]))
    return ticks


def stretch(rate: float) -> list[ScriptTick]:
    """The Day 3 lab's spike recipe: hold W to full extension, then an orientation key."""
    return (
        hold(("w",), 5.5, rate)
        + hold(("up",), 2.0, rate)
        + hold(("left",), 1.5, rate)
        + hold((), 0.5, rate)
        + hold(("s",), 2.5, rate)
    )


def day3(rate: float) -> list[ScriptTick]:
    """About 30 s: a circle, the stretch, then return home (the lab's session)."""
    return circle(rate) + stretch(rate) + press(Action.HOME) + hold((), 7.0, rate)


def switch(rate: float) -> list[ScriptTick]:
    """The stretch under the starting controller, home, switch (C), the stretch again."""
    return (
        stretch(rate)
        + press(Action.HOME)
        + hold((), 5.0, rate)
        + press(Action.SWITCH_CONTROLLER)
        + stretch(rate)
    )


def stall(seconds: float, rate: float) -> list[ScriptTick]:
    """No fresh command for a while (a frozen input): the 0.1 s timeout must brake."""
    return [ScriptTick(fresh=False) for _ in range(round(seconds * rate))]


def robot_check(rate: float) -> list[ScriptTick]:
    """The real-arm check: a circle, the stretch into the singularity, home, a long yaw
    into joint 7's limit, then a push cut off by a stalled input (about 40 s).
    """
    return (
        circle(rate)
        + stretch(rate)
        + press(Action.HOME)
        + hold((), 6.0, rate)
        + hold(("z",), 8.0, rate)
        + hold(("x",), 2.0, rate)
        + hold(("a",), 1.0, rate)
        + stall(1.0, rate)
        + hold((), 1.0, rate)
    )


SCRIPTS: dict[str, Callable[[float], list[ScriptTick]]] = {
    "circle": circle,
    "stretch": stretch,
    "day3": day3,
    "switch": switch,
    "robot_check": robot_check,
}


def from_log(log: LoadedLog) -> list[ScriptTick]:
    """Replay a session log: the logged world twists and actions, tick by tick."""
    a = log.arrays
    ticks = []
    valid = {a.value for a in Action}
    n = len(a["t"])
    raws = a["raw"] if "raw" in a else [None] * n
    statuses = a["device_status"] if "device_status" in a else ["ok"] * n
    rows = zip(a["held"], a["twist_cmd"], a["actions"], a["fresh"], raws, statuses, strict=True)
    for row, (held, twist, actions, fresh, raw, status) in enumerate(rows):
        names = [x for x in str(actions).split("+") if x]
        unknown = [x for x in names if x not in valid]
        if unknown:
            raise SessionLogError(f"session log tick {row}: unknown action {unknown[0]!r}")
        keys = tuple(k for k in str(held).split("+") if k)
        ticks.append(
            ScriptTick(
                held=keys,
                twist=np.array(twist, dtype=float),
                actions=tuple(Action(x) for x in names),
                fresh=bool(fresh),
                raw=None if raw is None else np.array(raw, dtype=float),
                device_status=str(status),
            )
        )
    return ticks
