"""Gamepad: the real pygame / SDL game-controller path, driven by an SDL virtual pad."""

import threading
import time

import numpy as np
import pytest

from teleop.app import main
from teleop.devices import DeviceNotFoundError, GamepadSource
from teleop.keymap import Action
from teleop.session_log import load_log

from .virtual_joystick import VirtualPad


@pytest.fixture
def pad():
    vpad = VirtualPad().attach()
    src = GamepadSource()
    src.start()
    yield vpad, src
    src.stop()
    vpad.detach()


STICK_CASES = [
    ("lefty", -1.0, 0, +0.15),  # left stick up: +x
    ("lefty", +1.0, 0, -0.15),
    ("leftx", -1.0, 1, +0.15),  # left stick left: +y
    ("righty", -1.0, 4, +0.5),  # right stick up: pitch +y
    ("rightx", -1.0, 5, +0.5),  # right stick left: yaw +z
]


@pytest.mark.parametrize(("axis", "value", "index", "expected"), STICK_CASES)
def test_sticks_map_to_the_documented_axes(pad, axis, value, index, expected):
    vpad, src = pad
    vpad.set_axis(axis, value)
    cmd = src.poll(0.0)
    want = np.zeros(6)
    want[index] = expected
    np.testing.assert_allclose(cmd.twist, want, atol=1e-4)
    assert cmd.fresh and cmd.status == "ok"


def test_triggers_and_bumpers(pad):
    vpad, src = pad
    vpad.set_trigger("righttrigger", 1.0)
    assert src.poll(0.0).twist[2] == pytest.approx(0.15, abs=1e-4)
    vpad.set_trigger("righttrigger", 0.0)
    vpad.set_trigger("lefttrigger", 1.0)
    assert src.poll(0.0).twist[2] == pytest.approx(-0.15, abs=1e-4)
    vpad.set_trigger("lefttrigger", 0.0)
    vpad.set_button("rightshoulder", True)
    np.testing.assert_allclose(src.poll(0.0).twist, [0, 0, 0, 0.5, 0, 0], atol=1e-4)


def test_deadzone_and_curve(pad):
    vpad, src = pad
    vpad.set_axis("lefty", -0.08)  # inside the 0.1 deadzone
    vpad.set_axis("rightx", 0.05)
    assert np.all(src.poll(0.0).twist == 0.0)
    vpad.set_axis("lefty", -0.55)
    expected = 0.15 * ((0.55 - 0.1) / 0.9) ** 1.5
    assert src.poll(0.0).twist[0] == pytest.approx(expected, rel=1e-3)


def test_buttons_fire_actions_once(pad):
    vpad, src = pad
    vpad.set_button("a", True)
    assert src.poll(0.0).actions == (Action.GRIPPER,)
    assert src.poll(0.0).actions == ()
    vpad.set_button("a", False)
    vpad.set_button("b", True)
    vpad.set_button("dpup", True)
    assert set(src.poll(0.0).actions) == {Action.HOME, Action.FASTER}


def test_unplug_and_replug(pad):
    vpad, src = pad
    vpad.set_axis("lefty", -1.0)
    assert src.poll(0.0).twist[0] > 0
    vpad.detach()
    lost = src.poll(0.0)
    assert lost.status == "device lost" and not lost.fresh and not lost.twist.any()
    vpad.attach()
    vpad.set_axis("leftx", -1.0)
    back = src.poll(0.0)
    assert back.status == "ok" and back.twist[1] == pytest.approx(0.15, abs=1e-4)
    assert src.losses == 1


def test_no_pad_is_a_device_error():
    with pytest.raises(DeviceNotFoundError, match="no game controller"):
        GamepadSource().start()


def test_the_app_flies_the_arm_from_the_pad(tmp_path):
    """The real app loop (headless, real time) reads the virtual pad through pygame."""
    vpad = VirtualPad().attach()

    def operator():
        time.sleep(0.5)
        vpad.set_axis("lefty", -1.0)  # push forward for 1 s
        time.sleep(1.0)
        vpad.set_axis("lefty", 0.0)
        time.sleep(0.5)
        vpad.set_button("back", True)  # quit

    thread = threading.Thread(target=operator)
    thread.start()
    try:
        code = main(
            [
                "--device",
                "gamepad",
                "--headless",
                "--duration",
                "10",
                "--log",
                str(tmp_path / "pad"),
                "--plot",
                str(tmp_path / "pad.png"),
            ]
        )
    finally:
        thread.join()
        vpad.detach()
    assert code == 0
    log = load_log(tmp_path / "pad.npz")
    assert log.meta["device"] == "gamepad" and log.meta["end_reason"] == "quit"
    assert log.arrays["t"][-1] < 5.0  # ended by the Back button, not the duration
    x = log.arrays["tcp_pos"][:, 0]
    assert 0.08 < x.max() - x[0] < 0.2  # about 1 s at 0.15 m/s
    moving = log.arrays["twist_cmd"][:, 0] > 0
    assert np.all(log.arrays["raw"][moving, 1] < -0.99)  # lefty logged raw
    assert abs(x[-1] - x.max()) < 0.002  # stopped after release, not drawn back (3 mm before)
