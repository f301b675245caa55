"""Gamepads (Xbox, PlayStation, ...) through pygame 2 and SDL's game-controller mapping.

SDL's mapping gives every known pad one layout (Xbox names), so one map serves all:

| input | command |
| --- | --- |
| left stick up / down | +x / -x |
| left stick left / right | +y / -y |
| right trigger / left trigger | +z / -z (up / down) |
| right bumper / left bumper | rotate about +x / -x (roll) |
| right stick up / down | rotate about +y / -y (pitch) |
| right stick left / right | rotate about +z / -z (yaw) |
| A / B | gripper toggle / home |
| X / Y | command frame world <-> tool / switch QP <-> DLS |
| Start / Back | pause / quit |
| D-pad up / down | speed scale up / down |

The frame is the session's command frame (world or tool), as for the keyboard. Runs
headless: ``SDL_VIDEODRIVER=dummy`` is the default, and joystick events are read
without a focused window. A pad SDL has no mapping for is refused with how to add one
(``SDL_GAMECONTROLLERCONFIG``).
"""

from __future__ import annotations

import os
from dataclasses import dataclass, field

import numpy as np

from ..keymap import Action
from .base import FULL_SPEED, CommandSource, DeviceCommand
from .errors import DeviceError, DeviceNotFoundError
from .shaping import AxisShaping

os.environ.setdefault("PYGAME_HIDE_SUPPORT_PROMPT", "1")
import pygame
from pygame._sdl2 import controller as sdl_controller

AXES = ("leftx", "lefty", "rightx", "righty", "lefttrigger", "righttrigger")
"""SDL game-controller axes, in SDL's order (the raw log columns)."""

BUTTONS = (
    "a",
    "b",
    "x",
    "y",
    "back",
    "guide",
    "start",
    "leftstick",
    "rightstick",
    "leftshoulder",
    "rightshoulder",
    "dpup",
    "dpdown",
    "dpleft",
    "dpright",
)
"""SDL game-controller buttons, in SDL's order (SDL_GameControllerButton)."""


@dataclass(frozen=True)
class GamepadMap:
    """Sticks, triggers and buttons to the six twist axes and the actions.

    ``twist`` rows are ``(axis name, sign)`` lists summed per twist entry; stick axes are
    in [-1, 1] (SDL: +y is down), triggers in [0, 1]. Bumper pairs give full-speed roll.
    """

    twist: tuple[tuple[tuple[str, float], ...], ...] = (
        (("lefty", -1.0),),
        (("leftx", -1.0),),
        (("righttrigger", 1.0), ("lefttrigger", -1.0)),
        (),
        (("righty", -1.0),),
        (("rightx", -1.0),),
    )
    roll_buttons: tuple[str, str] = ("rightshoulder", "leftshoulder")
    """Buttons for +wx and -wx."""
    actions: dict[str, Action] = field(
        default_factory=lambda: {
            "a": Action.GRIPPER,
            "b": Action.HOME,
            "x": Action.SWITCH_FRAME,
            "y": Action.SWITCH_CONTROLLER,
            "start": Action.PAUSE,
            "back": Action.QUIT,
            "dpup": Action.FASTER,
            "dpdown": Action.SLOWER,
        }
    )
    shaping: AxisShaping = field(
        default_factory=lambda: AxisShaping(deadzone=(0.1, 0.1, 0.1, 0.1, 0.05, 0.05))
    )
    """Per axis, in ``AXES`` order: deadzone 0.1 on the sticks, 0.05 on the triggers."""


class GamepadSource(CommandSource):
    """The first SDL game controller, polled each tick from the control thread."""

    name = "gamepad"
    raw_names = (*AXES, "buttons")

    def __init__(self, mapping: GamepadMap | None = None, index: int | None = None):
        self.mapping = mapping or GamepadMap()
        self.index = index
        """Joystick index to use; None: the first game controller."""
        self._pad: sdl_controller.Controller | None = None
        self._instance: int | None = None
        self.pad_name = ""
        self.losses = 0
        self._started = False

    def start(self) -> None:
        """Initialise SDL (headless) and open the pad; DeviceNotFoundError if none."""
        os.environ.setdefault("SDL_VIDEODRIVER", "dummy")
        os.environ.setdefault("SDL_JOYSTICK_ALLOW_BACKGROUND_EVENTS", "1")
        pygame.display.init()
        pygame.joystick.init()
        sdl_controller.init()
        self._started = True
        pygame.event.pump()
        if not self._open():
            names = [
                pygame.joystick.Joystick(i).get_name() for i in range(pygame.joystick.get_count())
            ]
            if names:
                raise DeviceError(
                    f"gamepad: {', '.join(names)} has no SDL game-controller mapping: add one "
                    "with SDL_GAMECONTROLLERCONFIG (https://github.com/mdqinc/SDL_GameControllerDB)"
                )
            raise DeviceNotFoundError(
                "gamepad: no game controller found: plug it in (or pair it over Bluetooth) and "
                "check it shows in /dev/input/js* or with 'evtest'"
            )

    def _open(self) -> bool:
        indices = range(pygame.joystick.get_count()) if self.index is None else [self.index]
        for i in indices:
            if i < pygame.joystick.get_count() and sdl_controller.is_controller(i):
                self._pad = sdl_controller.Controller(i)
                self._instance = self._pad.as_joystick().get_instance_id()
                self.pad_name = self._pad.name
                return True
        return False

    @property
    def connected(self) -> bool:
        """True while the pad is attached."""
        return self._pad is not None

    def _axes(self) -> np.ndarray:
        """Axes in ``AXES`` order (SDL's enum order), sticks in [-1, 1], triggers [0, 1]."""
        values = np.array([self._pad.get_axis(i) for i in range(len(AXES))], float)
        return np.clip(values / 32767.0, -1.0, 1.0)

    def _button_mask(self) -> int:
        return sum(1 << i for i in range(len(BUTTONS)) if self._pad.get_button(i))

    def poll(self, now: float) -> DeviceCommand:
        """Pump SDL events (presses, unplug, replug) and read the pad's state."""
        pressed: list[str] = []
        for event in pygame.event.get(
            (
                pygame.CONTROLLERBUTTONDOWN,
                pygame.CONTROLLERDEVICEREMOVED,
                pygame.CONTROLLERDEVICEADDED,
            )
        ):
            if event.type == pygame.CONTROLLERDEVICEREMOVED and event.instance_id == self._instance:
                self._pad, self._instance = None, None
                self.losses += 1
            elif event.type == pygame.CONTROLLERDEVICEADDED and self._pad is None:
                self._open()
            elif event.type == pygame.CONTROLLERBUTTONDOWN and event.instance_id == self._instance:
                if 0 <= event.button < len(BUTTONS):
                    pressed.append(BUTTONS[event.button])
        if self._pad is None or not self._pad.attached():
            self._pad = None
            return DeviceCommand(
                fresh=False, raw=np.zeros(len(self.raw_names)), status="device lost"
            )
        axes = self._axes()
        mask = self._button_mask()
        m = self.mapping
        shaped = dict(zip(AXES, m.shaping.apply(axes), strict=True))
        fractions = np.array([sum(sign * shaped[a] for a, sign in row) for row in m.twist])
        plus, minus = (mask >> BUTTONS.index(b) & 1 for b in m.roll_buttons)
        fractions[3] += plus - minus
        fractions = np.clip(fractions, -1.0, 1.0)
        actions = tuple(m.actions[b] for b in pressed if b in m.actions)
        return DeviceCommand(
            twist=fractions * np.repeat(FULL_SPEED, 3),
            fresh=True,
            actions=actions,
            raw=np.r_[axes, mask],
        )

    def stop(self) -> None:
        """Close the pad and SDL's controller subsystem."""
        if self._started:
            self._pad = None
            sdl_controller.quit()
            pygame.joystick.quit()
            self._started = False
