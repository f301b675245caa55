"""SpaceMouse: the real report parser and reader thread fed with synthesised HID reports."""

import struct
import threading
import time

import numpy as np
import pytest

from controller import QPController, Status
from teleop.devices import DeviceNotFoundError, SpaceMouseSource
from teleop.devices import spacemouse as sm
from teleop.devices.errors import DeviceError, DevicePermissionError
from teleop.keymap import Action
from teleop.session import Session


def combined(x=0, y=0, z=0, rx=0, ry=0, rz=0) -> list[int]:
    """A newer model's report: id 1 with all six axes."""
    return list(struct.pack("<B6h", 1, x, y, z, rx, ry, rz))


def split(x=0, y=0, z=0, rx=0, ry=0, rz=0) -> list[list[int]]:
    """An older model's two reports: id 1 translation, id 2 rotation."""
    return [list(struct.pack("<B3h", 1, x, y, z)), list(struct.pack("<B3h", 2, rx, ry, rz))]


def buttons(mask: int) -> list[int]:
    return [3, mask & 0xFF, mask >> 8 & 0xFF]


class FakeHid:
    """Stands in for ``hid.device``: plays queued reports, then times out or fails."""

    def __init__(self, reports=(), fail_after=False):
        self.reports = list(reports)
        self.fail_after = fail_after
        self.lock = threading.Lock()
        self.closed = False

    def push(self, *reports):
        with self.lock:
            self.reports += reports

    def read(self, max_length, timeout_ms=0):
        with self.lock:
            if self.reports:
                return self.reports.pop(0)[:max_length]
            if self.fail_after:
                raise OSError("read error (device unplugged)")
        time.sleep(timeout_ms / 1000)
        return []

    def close(self):
        self.closed = True


def wait_until(predicate, timeout=2.0):
    t_end = time.monotonic() + timeout
    while time.monotonic() < t_end:
        if predicate():
            return True
        time.sleep(0.005)
    return False


@pytest.fixture
def mouse():
    handles = [FakeHid()]
    src = SpaceMouseSource(open_handle=lambda: handles[0], reconnect_interval=0.02)
    src.start()
    yield src, handles
    src.stop()


def settle(src, n_reports):
    assert wait_until(lambda: src.parser.reports + src.parser.malformed >= n_reports)


def test_rest_noise_gives_exactly_zero_and_fresh(mouse):
    src, (dev,) = mouse
    rng = np.random.default_rng(0)
    noise = [combined(*rng.integers(-20, 21, size=6).tolist()) for _ in range(50)]
    dev.push(*noise)
    settle(src, 50)
    cmd = src.poll(0.0)
    assert np.count_nonzero(cmd.raw[:6]) > 0  # the device did report noise
    assert np.all(cmd.twist == 0.0) and cmd.fresh and cmd.status == "ok"


# HID axis -> (twist index, sign) under the default map: away = +x, left = +y, up = +z.
AXIS_CASES = [
    ("y", -350, 0, +1),  # push the cap away from the operator: +x
    ("x", -350, 1, +1),  # push left: +y
    ("z", -350, 2, +1),  # lift: +z
    ("ry", -350, 3, +1),
    ("rx", -350, 4, +1),
    ("rz", -350, 5, +1),
    ("x", 350, 1, -1),
]


@pytest.mark.parametrize(("axis", "count", "index", "sign"), AXIS_CASES)
def test_each_axis_full_deflection(mouse, axis, count, index, sign):
    src, (dev,) = mouse
    dev.push(combined(**{axis: count}))
    settle(src, 1)
    twist = src.poll(0.0).twist
    expected = np.zeros(6)
    expected[index] = sign * (0.15 if index < 3 else 0.5)
    np.testing.assert_allclose(twist, expected, atol=1e-12)


def test_combined_axes_follow_the_response_curve(mouse):
    src, (dev,) = mouse
    dev.push(combined(x=175, y=-175, rz=-350))
    settle(src, 1)
    twist = src.poll(0.0).twist
    dz, gamma = src.shaping.deadzone[0], src.shaping.exponent
    half = ((0.5 - dz) / (1 - dz)) ** gamma
    np.testing.assert_allclose(twist, [0.15 * half, -0.15 * half, 0, 0, 0, 0.5], atol=1e-12)


def test_older_split_reports_parse_like_combined_ones():
    a, b = sm.ReportParser(), sm.ReportParser()
    a.feed(combined(10, -20, 30, -40, 50, -60))
    for report in split(10, -20, 30, -40, 50, -60):
        b.feed(report)
    np.testing.assert_array_equal(a.axes, b.axes)
    np.testing.assert_array_equal(a.axes, [10, -20, 30, -40, 50, -60])


def test_buttons_fire_once_per_press(mouse):
    src, (dev,) = mouse
    dev.push(buttons(0b01))
    settle(src, 1)
    assert src.poll(0.0).actions == (Action.GRIPPER,)
    assert src.poll(0.0).actions == ()  # still held: no repeat
    dev.push(buttons(0), buttons(0b10), buttons(0))  # release, right press and release
    settle(src, 4)
    assert src.poll(0.0).actions == (Action.HOME,)


def test_button_map_is_configurable():
    src = SpaceMouseSource(open_handle=FakeHid, buttons={0: Action.PAUSE})
    src.parser.feed(buttons(1))
    assert src.buttons == {0: Action.PAUSE}


def test_garbage_is_dropped_and_counted(mouse):
    src, (dev,) = mouse
    dev.push(combined(x=-350))
    garbage = [[1, 2, 3], [9, 0, 0, 0, 0, 0, 0], [2, 1], [3], [0xFF] * 40]
    dev.push(*garbage)
    settle(src, 1 + len(garbage))
    assert src.malformed == len(garbage)
    np.testing.assert_allclose(src.poll(0.0).twist, [0, 0.15, 0, 0, 0, 0])


def test_unplug_reads_as_lost_and_it_reconnects():
    first, second = FakeHid([combined(y=-350)], fail_after=True), FakeHid([combined(y=-350)])
    plugged = {"handle": first}

    def opener():
        if plugged["handle"] is None:
            raise DeviceNotFoundError("spacemouse: no 3Dconnexion device found")
        handle, plugged["handle"] = plugged["handle"], None
        return handle

    src = SpaceMouseSource(open_handle=opener, reconnect_interval=0.02)
    src.start()
    try:
        assert wait_until(lambda: not src.connected)
        lost = src.poll(0.0)
        assert lost.status == "device lost" and not lost.fresh and not lost.twist.any()
        assert first.closed and src.losses == 1
        plugged["handle"] = second  # plug it back in
        assert wait_until(lambda: src.connected and src.parser.reports > 0)
        back = src.poll(0.0)
        assert back.status == "ok" and back.twist[0] == pytest.approx(0.15)
    finally:
        src.stop()


def test_a_frozen_deflection_is_not_fresh(mouse):
    src, (dev,) = mouse
    dev.push(combined(y=-350))
    settle(src, 1)
    assert src.poll(0.0).fresh
    assert not src.poll(0.0).fresh  # no report since: stale, the timeout will brake


def test_device_lost_mid_session_brakes_the_arm(panda):
    dev = FakeHid()
    unplugged = threading.Event()

    def opener():
        if unplugged.is_set():
            raise DeviceNotFoundError("spacemouse: no 3Dconnexion device found")
        return dev

    src = SpaceMouseSource(open_handle=opener, reconnect_interval=0.02)
    src.start()
    session = Session(panda, {"qp": QPController(panda)}, "qp", source=src)
    try:
        for _ in range(30):
            dev.push(combined(y=-350))
            settle(src, src.parser.reports + 1)
            session.tick()
        assert np.linalg.norm(session.last.qdot) > 0.1
        unplugged.set()
        dev.fail_after = True
        assert wait_until(lambda: not src.connected)
        statuses = [session.tick().status for _ in range(30)]
        assert session.state.device_status == "device lost"
        assert Status.COMMAND_TIMEOUT in statuses
        assert np.allclose(session.last.qdot, 0.0, atol=1e-9)  # braked to rest
        assert session.log.rows[-1]["device_status"] == "device lost"
    finally:
        src.stop()


def test_open_without_hidapi_or_device_names_the_fix(monkeypatch):
    monkeypatch.setattr(sm, "hid", None)
    with pytest.raises(DeviceError, match="pip install hidapi"):
        sm.open_hidapi()

    class NoDevices:
        @staticmethod
        def enumerate():
            return [{"vendor_id": 0x1234, "product_id": 1, "path": b"/dev/hidraw0"}]

        device = object

    monkeypatch.setattr(sm, "hid", NoDevices)
    with pytest.raises(DeviceNotFoundError, match="spacenavd"):
        sm.open_hidapi()


def test_permission_denied_names_the_udev_rule(monkeypatch, tmp_path):
    node = tmp_path / "hidraw7"
    node.write_text("")

    class Device:
        def open_path(self, path):
            raise OSError("open failed")

    class Hid:
        device = Device

        @staticmethod
        def enumerate():
            return [{"vendor_id": 0x256F, "product_id": 0xC635, "path": str(node).encode()}]

    monkeypatch.setattr(sm, "hid", Hid)
    monkeypatch.setattr(sm.os, "access", lambda path, mode: False)
    with pytest.raises(DevicePermissionError, match="udev rule"):
        sm.open_hidapi()


def test_known_models_sort_first():
    listing = [
        {"vendor_id": 0x046D, "product_id": 0xC52B, "path": b"a"},  # a Logitech receiver
        {"vendor_id": 0x256F, "product_id": 0xC635, "path": b"b"},
    ]
    assert sm.find_devices(listing)[0]["path"] == b"b"
