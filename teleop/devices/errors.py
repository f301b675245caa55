"""Device errors: each message names the device and what to check."""

from __future__ import annotations

from controller.exceptions import TeleopIKError

UDEV_RULE = (
    'KERNEL=="hidraw*", ATTRS{idVendor}=="256f", MODE="0666"\n'
    'KERNEL=="hidraw*", ATTRS{idVendor}=="046d", MODE="0666"'
)
"""udev rule giving users read access to 3Dconnexion hidraw nodes
(/etc/udev/rules.d/99-spacemouse.rules, then ``sudo udevadm control --reload && sudo
udevadm trigger`` and replug)."""


class DeviceError(TeleopIKError):
    """An input device cannot be used."""


class DeviceNotFoundError(DeviceError):
    """No device of the requested kind is connected."""


class DevicePermissionError(DeviceError):
    """The device exists but this user may not open it."""
