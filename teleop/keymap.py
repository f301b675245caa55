"""Key bindings: held keys to a twist, pressed keys to actions."""

from __future__ import annotations

from collections.abc import Iterable
from dataclasses import dataclass
from enum import Enum

import numpy as np

# key token -> (twist index, sign); twist = [vx, vy, vz, wx, wy, wz].
MOTION_KEYS: dict[str, tuple[int, float]] = {
    "w": (0, +1.0),
    "s": (0, -1.0),
    "a": (1, +1.0),
    "d": (1, -1.0),
    "q": (2, +1.0),
    "e": (2, -1.0),
    "up": (3, +1.0),
    "down": (3, -1.0),
    "left": (4, +1.0),
    "right": (4, -1.0),
    "z": (5, +1.0),
    "x": (5, -1.0),
}


class Action(str, Enum):
    """One-shot actions bound to key presses."""

    GRIPPER = "gripper"
    HOME = "home"
    SWITCH_CONTROLLER = "switch_controller"
    SWITCH_FRAME = "switch_frame"
    PAUSE = "pause"
    FASTER = "faster"
    SLOWER = "slower"
    RECOVER = "recover"
    EPISODE_SUCCESS = "episode_success"
    EPISODE_FAILURE = "episode_failure"
    EPISODE_DISCARD = "episode_discard"
    QUIT = "quit"


ACTION_KEYS: dict[str, Action] = {
    "g": Action.GRIPPER,
    "h": Action.HOME,
    "c": Action.SWITCH_CONTROLLER,
    "f": Action.SWITCH_FRAME,
    "space": Action.PAUSE,
    "p": Action.PAUSE,
    "=": Action.FASTER,
    "+": Action.FASTER,
    "-": Action.SLOWER,
    "r": Action.RECOVER,
    "enter": Action.EPISODE_SUCCESS,
    "backspace": Action.EPISODE_FAILURE,
    "delete": Action.EPISODE_DISCARD,
    "esc": Action.QUIT,
}

BINDINGS = (
    ("W / S", "+x / -x"),
    ("A / D", "+y / -y"),
    ("Q / E", "+z / -z (up / down)"),
    ("Up / Down", "rotate about +x / -x"),
    ("Left / Right", "rotate about +y / -y"),
    ("Z / X", "rotate about +z / -z"),
    ("+ / -", "speed scale up / down"),
    ("G", "gripper open / close"),
    ("H", "return home smoothly"),
    ("C", "switch QP <-> DLS"),
    ("F", "command frame world <-> tool"),
    ("Space / P", "pause"),
    ("R", "recover a real arm from a fault"),
    ("Enter", "end the episode: success (--scene)"),
    ("Backspace", "end the episode: failure"),
    ("Delete", "discard the episode"),
    ("Esc", "quit (writes plot and log)"),
)


def bindings_text() -> str:
    """The bindings as aligned lines, for the console and the viewer."""
    return "\n".join(f"{k:<13} {v}" for k, v in BINDINGS)


@dataclass(frozen=True)
class Speeds:
    """The speed-scale range (full deflection at scale 1 is ``devices.FULL_SPEED``)."""

    scale_step: float = 1.25
    scale_min: float = 0.1
    scale_max: float = 8.0


def twist_from_keys(held: Iterable[str], linear: float, angular: float) -> np.ndarray:
    """Twist [v; w] (m/s, rad/s) in the command frame from the held key tokens.

    Opposite keys cancel; unknown keys are ignored.
    """
    twist = np.zeros(6)
    for token in held:
        binding = MOTION_KEYS.get(token)
        if binding is not None:
            index, sign = binding
            twist[index] += sign * (linear if index < 3 else angular)
    return twist


def actions_from_keys(pressed: Iterable[str]) -> list[Action]:
    """Actions for the pressed key tokens, in order; unknown keys are ignored."""
    return [ACTION_KEYS[t] for t in pressed if t in ACTION_KEYS]
