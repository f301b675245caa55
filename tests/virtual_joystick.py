"""An SDL virtual game controller, made through ctypes on the SDL library pygame bundles.

pygame then enumerates it like a real pad, so tests drive the real pygame path with
only the device replaced. Axis and button numbers follow SDL's game-controller order
(leftx, lefty, rightx, righty, lefttrigger, righttrigger; a, b, x, y, back, guide,
start, leftstick, rightstick, leftshoulder, rightshoulder, dpup, dpdown, dpleft,
dpright).
"""

from __future__ import annotations

import ctypes
import glob
import os

os.environ.setdefault("PYGAME_HIDE_SUPPORT_PROMPT", "1")
os.environ.setdefault("SDL_VIDEODRIVER", "dummy")
import pygame

SDL_JOYSTICK_TYPE_GAMECONTROLLER = 1


def _sdl() -> ctypes.CDLL:
    folder = os.path.dirname(pygame.__file__)
    candidates = sorted(glob.glob(os.path.join(folder + ".libs", "libSDL2-2*"))) or sorted(
        glob.glob(os.path.join(folder, "libSDL2*"))
    )
    lib = ctypes.CDLL(candidates[0]) if candidates else ctypes.CDLL("libSDL2-2.0.so.0")
    lib.SDL_JoystickAttachVirtual.argtypes = [ctypes.c_int] * 4
    lib.SDL_JoystickAttachVirtual.restype = ctypes.c_int
    lib.SDL_JoystickDetachVirtual.argtypes = [ctypes.c_int]
    lib.SDL_JoystickOpen.argtypes = [ctypes.c_int]
    lib.SDL_JoystickOpen.restype = ctypes.c_void_p
    lib.SDL_JoystickClose.argtypes = [ctypes.c_void_p]
    lib.SDL_JoystickSetVirtualAxis.argtypes = [ctypes.c_void_p, ctypes.c_int, ctypes.c_int16]
    lib.SDL_JoystickSetVirtualButton.argtypes = [ctypes.c_void_p, ctypes.c_int, ctypes.c_uint8]
    lib.SDL_GetError.restype = ctypes.c_char_p
    return lib


class VirtualPad:
    """A virtual Xbox-layout pad: 6 axes, 15 buttons."""

    AXES = ("leftx", "lefty", "rightx", "righty", "lefttrigger", "righttrigger")
    BUTTONS = (
        "a", "b", "x", "y", "back", "guide", "start", "leftstick", "rightstick",
        "leftshoulder", "rightshoulder", "dpup", "dpdown", "dpleft", "dpright",
    )  # fmt: skip

    def __init__(self) -> None:
        self.sdl = _sdl()
        pygame.display.init()
        pygame.joystick.init()
        self.index: int | None = None
        self.handle = None

    def attach(self) -> VirtualPad:
        """Plug the pad in."""
        index = self.sdl.SDL_JoystickAttachVirtual(SDL_JOYSTICK_TYPE_GAMECONTROLLER, 6, 15, 0)
        if index < 0:
            raise RuntimeError(self.sdl.SDL_GetError().decode())
        self.index = index
        self.handle = self.sdl.SDL_JoystickOpen(index)
        self.set_axis("lefttrigger", -1.0)  # SDL's trigger rest: -32768 -> 0
        self.set_axis("righttrigger", -1.0)
        return self

    def set_axis(self, name: str, value: float) -> None:
        """Set an axis in [-1, 1] (triggers: -1 released, +1 fully pressed)."""
        raw = round(max(-1.0, min(1.0, value)) * 32767) if value > -1.0 else -32768
        self.sdl.SDL_JoystickSetVirtualAxis(self.handle, self.AXES.index(name), raw)

    def set_trigger(self, name: str, pressed: float) -> None:
        """A trigger pressed by a fraction in [0, 1]."""
        self.set_axis(name, 2.0 * pressed - 1.0)

    def set_button(self, name: str, down: bool) -> None:
        """Press or release a button."""
        self.sdl.SDL_JoystickSetVirtualButton(self.handle, self.BUTTONS.index(name), int(down))

    def detach(self) -> None:
        """Unplug the pad."""
        if self.handle is not None:
            self.sdl.SDL_JoystickClose(self.handle)
            self.handle = None
        if self.index is not None:
            self.sdl.SDL_JoystickDetachVirtual(self.index)
            self.index = None
