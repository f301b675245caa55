"""Command sources: input devices, scripts and replays behind one interface.

A new device is one new module with a :class:`CommandSource` subclass and one entry in
:data:`DEVICES`.
"""

from .base import FULL_SPEED, CommandSource, DeviceCommand
from .errors import DeviceError, DeviceNotFoundError, DevicePermissionError
from .gamepad import GamepadSource
from .keyboard import KeyboardSource, command_from_keys
from .script import ScriptSource
from .spacemouse import SpaceMouseSource

DEVICES: dict[str, type[CommandSource]] = {
    "keyboard": KeyboardSource,
    "spacemouse": SpaceMouseSource,
    "gamepad": GamepadSource,
}
"""Interactive devices by their ``--device`` name."""

__all__ = [
    "DEVICES",
    "FULL_SPEED",
    "CommandSource",
    "DeviceCommand",
    "DeviceError",
    "DeviceNotFoundError",
    "DevicePermissionError",
    "GamepadSource",
    "KeyboardSource",
    "ScriptSource",
    "SpaceMouseSource",
    "command_from_keys",
]
