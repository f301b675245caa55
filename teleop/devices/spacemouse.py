"""3Dconnexion SpaceMouse over HID (``hidapi``): a reader thread and a report parser.

Reports (little-endian int16, about +-350 at full deflection, report id in byte 0):

- id 1: translation x, y, z in bytes 1-6; on newer models (wireless, universal
  receiver) all six axes x, y, z, rx, ry, rz in bytes 1-12;
- id 2: rotation rx, ry, rz in bytes 1-6 (older models);
- id 3: buttons, a bit mask from byte 1 (bit 0 left, bit 1 right).

The device frame (HID): x to the operator's right, y toward the operator, z down
(pressing the cap), right-handed; rotations about the same axes. The default
:data:`DEFAULT_AXIS_MAP` assumes the operator stands behind the robot, facing the
robot's +x: pushing the cap away moves the TCP +x (like W), left +y (like A), lifting
it +z (like Q); tilting and twisting rotate about the same axes (tilt forward: +y, as
Left would; twist counter-clockwise seen from above: +z, like Z). In the tool frame the
same gestures move along the TCP's axes.

Hardware is behind a handle: anything with ``read(max_length, timeout_ms) -> list[int]``
(``hid.device`` has it), opened by a callable, so tests feed recorded or synthesised
reports to the real parser and reader thread.
"""

from __future__ import annotations

import os
import threading
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Protocol

import numpy as np

from ..keymap import Action
from .base import FULL_SPEED, CommandSource, DeviceCommand
from .errors import UDEV_RULE, DeviceError, DeviceNotFoundError, DevicePermissionError
from .shaping import AxisMap, AxisShaping

try:
    import hid
except ImportError:  # hidapi is an optional dependency: a clear error at start()
    hid = None

FULL_SCALE = 350.0
"""Raw count at full deflection."""

VENDORS = (0x256F, 0x046D)
"""3Dconnexion, and Logitech (older 3Dconnexion devices)."""

MODELS: dict[tuple[int, int], str] = {
    (0x046D, 0xC626): "SpaceNavigator",
    (0x046D, 0xC627): "SpaceExplorer",
    (0x046D, 0xC628): "SpaceNavigator for Notebooks",
    (0x046D, 0xC629): "SpacePilot Pro",
    (0x046D, 0xC62B): "SpaceMouse Pro",
    (0x256F, 0xC62E): "SpaceMouse Wireless (cabled)",
    (0x256F, 0xC62F): "SpaceMouse Wireless (receiver)",
    (0x256F, 0xC631): "SpaceMouse Pro Wireless (cabled)",
    (0x256F, 0xC632): "SpaceMouse Pro Wireless (receiver)",
    (0x256F, 0xC633): "SpaceMouse Enterprise",
    (0x256F, 0xC635): "SpaceMouse Compact",
    (0x256F, 0xC652): "3Dconnexion Universal Receiver",
}
"""(vendor id, product id) -> model name; every model is parsed the same way."""

DEFAULT_AXIS_MAP = AxisMap(source=(1, 0, 2, 4, 3, 5), sign=(-1.0,) * 6)
"""twist = [-y, -x, -z, -ry, -rx, -rz] of the HID axes (a proper rotation: det +1)."""

DEFAULT_BUTTONS: dict[int, Action] = {0: Action.GRIPPER, 1: Action.HOME}
"""Button bit -> action: left = gripper toggle, right = home."""

RAW_NAMES = ("x", "y", "z", "rx", "ry", "rz", "buttons")
_SPEEDS = np.repeat(FULL_SPEED, 3)


class HidHandle(Protocol):
    """What the reader needs of ``hid.device``."""

    def read(self, max_length: int, timeout_ms: int = 0) -> list[int]:
        """One report (report id first), or [] on timeout."""

    def close(self) -> None:
        """Release the device."""


@dataclass
class ReportParser:
    """Parse raw reports into six axis counts and a button mask; count malformed ones."""

    axes: np.ndarray = field(default_factory=lambda: np.zeros(6))
    """Latest counts x, y, z, rx, ry, rz (HID frame)."""
    buttons: int = 0
    malformed: int = 0
    reports: int = 0

    def feed(self, report: list[int] | bytes) -> list[int]:
        """Apply one report; return the button bits pressed by it (rising edges)."""
        data = bytes(report)
        if not data:
            return []
        rid = data[0]
        if rid == 1 and len(data) >= 13:
            self.axes[:] = np.frombuffer(data[1:13], dtype="<i2")
        elif rid == 1 and len(data) >= 7:
            self.axes[:3] = np.frombuffer(data[1:7], dtype="<i2")
        elif rid == 2 and len(data) >= 7:
            self.axes[3:] = np.frombuffer(data[1:7], dtype="<i2")
        elif rid == 3 and len(data) >= 2:
            mask = int.from_bytes(data[1 : min(len(data), 5)], "little")
            pressed = mask & ~self.buttons
            self.buttons = mask
            self.reports += 1
            return [bit for bit in range(32) if pressed >> bit & 1]
        else:
            self.malformed += 1
            return []
        self.reports += 1
        return []

    def reset(self) -> None:
        """Back to rest (after the device was lost)."""
        self.axes[:] = 0.0
        self.buttons = 0


class SpaceMouseSource(CommandSource):
    """A SpaceMouse as a command source: a reader thread fills a parser; poll shapes it.

    ``fresh`` is True if reports arrived since the last poll, or if the shaped command is
    zero and the device is connected (a SpaceMouse at rest sends nothing). A non-zero
    deflection with no reports is stale: the controller's timeout brakes the arm. When
    reads fail the status is "device lost", the command zero and not fresh, and the reader
    reopens the device every ``reconnect_interval`` seconds until it is back.
    """

    name = "spacemouse"
    raw_names = RAW_NAMES

    def __init__(
        self,
        open_handle: Callable[[], HidHandle] | None = None,
        shaping: AxisShaping | None = None,
        axis_map: AxisMap = DEFAULT_AXIS_MAP,
        buttons: dict[int, Action] | None = None,
        reconnect_interval: float = 0.5,
        read_timeout_ms: int = 20,
    ):
        self._open = open_handle or open_hidapi
        self.shaping = shaping or AxisShaping(deadzone=(0.08,) * 6, exponent=1.5)
        self.axis_map = axis_map
        self.buttons = dict(DEFAULT_BUTTONS if buttons is None else buttons)
        self.reconnect_interval = reconnect_interval
        self.read_timeout_ms = read_timeout_ms
        self.parser = ReportParser()
        self._lock = threading.Lock()
        self._pressed: list[int] = []
        self._handle: HidHandle | None = None
        self._connected = False
        self._new_reports = 0
        self._stop = threading.Event()
        self._thread: threading.Thread | None = None
        self.losses = 0
        """How many times the device was lost."""

    def start(self) -> None:
        """Open the device (raises a DeviceError) and start the reader thread."""
        self._handle = self._open()
        self._connected = True
        self._stop.clear()
        self._thread = threading.Thread(target=self._run, name="spacemouse-reader", daemon=True)
        self._thread.start()

    def _run(self) -> None:
        while not self._stop.is_set():
            if self._handle is None:
                try:
                    handle = self._open()
                except DeviceError:
                    self._stop.wait(self.reconnect_interval)
                    continue
                with self._lock:
                    self._handle, self._connected = handle, True
            try:
                report = self._handle.read(64, self.read_timeout_ms)
            except (OSError, ValueError):
                self._lose()
                continue
            if not report:
                continue
            with self._lock:
                before = self.parser.reports
                self._pressed += self.parser.feed(report)
                self._new_reports += self.parser.reports - before

    def _lose(self) -> None:
        with self._lock:
            handle, self._handle, self._connected = self._handle, None, False
            self.parser.reset()
            self.losses += 1
        try:
            handle.close()
        except Exception:  # the device is gone; closing it may fail too
            pass

    @property
    def connected(self) -> bool:
        """True while the device delivers reports (or has not failed)."""
        return self._connected

    @property
    def malformed(self) -> int:
        """Reports dropped because of a wrong length or an unknown id."""
        return self.parser.malformed

    def poll(self, now: float) -> DeviceCommand:
        """The shaped twist, button actions and raw counts since the last poll."""
        with self._lock:
            counts = self.parser.axes.copy()
            mask = self.parser.buttons
            pressed, self._pressed = self._pressed, []
            new, self._new_reports = self._new_reports, 0
            connected = self._connected
        raw = np.r_[counts, mask]
        if not connected:
            return DeviceCommand(fresh=False, raw=raw, status="device lost")
        fractions = self.axis_map.apply(self.shaping.apply(counts / FULL_SCALE))
        actions = tuple(self.buttons[b] for b in pressed if b in self.buttons)
        at_rest = not fractions.any()
        return DeviceCommand(
            twist=fractions * _SPEEDS,
            fresh=new > 0 or at_rest,
            actions=actions,
            raw=raw,
        )

    def stop(self) -> None:
        """Stop the reader and close the device."""
        self._stop.set()
        if self._thread is not None:
            self._thread.join(timeout=1.0)
            self._thread = None
        if self._handle is not None:
            try:
                self._handle.close()
            finally:
                self._handle = None


def find_devices(devices: list[dict]) -> list[dict]:
    """The 3Dconnexion entries of an ``hid.enumerate()`` listing, known models first."""
    ours = [d for d in devices if d.get("vendor_id") in VENDORS]
    return sorted(ours, key=lambda d: (d["vendor_id"], d["product_id"]) not in MODELS)


def open_hidapi() -> HidHandle:
    """Open the first connected SpaceMouse with hidapi; a DeviceError says what to check."""
    if hid is None or not hasattr(hid, "device"):
        raise DeviceError(
            "spacemouse: the hidapi package is missing (or the unrelated 'hid' package "
            "shadows it): pip uninstall hid; pip install hidapi"
        )
    found = find_devices(hid.enumerate())
    if not found:
        raise DeviceNotFoundError(
            "spacemouse: no 3Dconnexion device found (vendor 256f or 046d): check the USB "
            "cable or receiver (lsusb), and that spacenavd is not holding it "
            "(sudo systemctl stop spacenavd)"
        )
    info = found[0]
    path = info.get("path", b"")
    device = hid.device()
    try:
        device.open_path(path)
    except OSError as exc:
        node = path.decode(errors="replace") if isinstance(path, bytes) else str(path)
        if os.path.exists(node) and not os.access(node, os.R_OK | os.W_OK):
            raise DevicePermissionError(
                f"spacemouse: permission denied on {node}: add the udev rule "
                f"{UDEV_RULE.splitlines()[0]!r} (see the README), reload udev and replug"
            ) from None
        raise DeviceError(
            f"spacemouse: cannot open {node} ({exc}): is spacenavd or another program "
            "holding it? (sudo systemctl stop spacenavd)"
        ) from None
    device.set_nonblocking(False)
    return device
