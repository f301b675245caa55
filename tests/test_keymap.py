from dataclasses import dataclass

import numpy as np
import pytest

from teleop.devices.keyboard import KeyboardInput, key_token
from teleop.keymap import Action, actions_from_keys, twist_from_keys


@dataclass
class FakeKeyCode:  # pynput.keyboard.KeyCode: has .char
    char: str


@dataclass
class FakeKey:  # pynput.keyboard.Key member: has .name, no .char
    name: str


def test_callbacks_map_to_twists_and_release_stops():
    kb = KeyboardInput()
    kb.on_press(FakeKeyCode("w"))
    kb.on_press(FakeKey("up"))
    held, pressed = kb.snapshot()
    assert held == {"w", "up"} and pressed == ["w", "up"]
    np.testing.assert_allclose(twist_from_keys(held, 0.15, 0.5), [0.15, 0, 0, 0.5, 0, 0])
    kb.on_press(FakeKeyCode("w"))  # auto-repeat: no new press
    assert kb.snapshot()[1] == []
    kb.on_release(FakeKeyCode("w"))
    kb.on_release(FakeKey("up"))
    held, _ = kb.snapshot()
    np.testing.assert_array_equal(twist_from_keys(held, 0.15, 0.5), 0.0)


@pytest.mark.parametrize(
    ("key", "index", "sign"),
    [
        ("w", 0, 1),
        ("s", 0, -1),
        ("a", 1, 1),
        ("d", 1, -1),
        ("q", 2, 1),
        ("e", 2, -1),
        ("up", 3, 1),
        ("down", 3, -1),
        ("left", 4, 1),
        ("right", 4, -1),
        ("z", 5, 1),
        ("x", 5, -1),
    ],
)
def test_each_motion_key(key, index, sign):
    twist = twist_from_keys({key}, 0.15, 0.5)
    expected = np.zeros(6)
    expected[index] = sign * (0.15 if index < 3 else 0.5)
    np.testing.assert_allclose(twist, expected)


def test_opposite_keys_cancel_and_unknown_keys_ignored():
    assert np.all(twist_from_keys({"w", "s", "k", "f12"}, 0.15, 0.5) == 0.0)
    assert actions_from_keys(["k", "g", "tab", "h", "c", "esc"]) == [
        Action.GRIPPER,
        Action.HOME,
        Action.SWITCH_CONTROLLER,
        Action.QUIT,
    ]


def test_uppercase_and_keys_without_char():
    assert key_token(FakeKeyCode("W")) == "w"
    assert key_token(FakeKey("esc")) == "esc"
    assert key_token(object()) is None


@pytest.mark.display
def test_real_pynput_key_objects(xdisplay, monkeypatch):
    monkeypatch.setenv("DISPLAY", xdisplay)
    from pynput.keyboard import Key, KeyCode

    kb = KeyboardInput()
    kb.on_press(KeyCode.from_char("q"))
    kb.on_press(Key.left)
    kb.on_press(Key.esc)
    held, pressed = kb.snapshot()
    assert held == {"q", "left", "esc"}
    assert actions_from_keys(pressed) == [Action.QUIT]
    np.testing.assert_allclose(twist_from_keys(held, 0.15, 0.5), [0, 0, 0.15, 0, 0.5, 0])


def test_a_dead_listener_thread_reads_as_not_alive():
    import threading

    kb = KeyboardInput()
    assert kb.alive  # never started: nothing to lose
    thread = threading.Thread(target=lambda: None)
    thread.start()
    thread.join()  # the listener thread died
    kb._listener = thread
    assert not kb.alive
