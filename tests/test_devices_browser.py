"""The browser control state: roles, sequence numbers, release, stall -> not fresh."""

from __future__ import annotations

import numpy as np

from teleop.devices.base import FULL_SPEED
from teleop.devices.browser import BrowserControl, BrowserSource
from teleop.keymap import Action


class Clock:
    def __init__(self):
        self.now = 100.0

    def __call__(self):
        return self.now


def make(stall=0.15):
    clock = Clock()
    control = BrowserControl(stall_timeout=stall, clock=clock)
    return control, BrowserSource(control), clock


def test_first_claim_controls_and_a_second_page_only_watches():
    control, source, _ = make()
    control.connect(1)
    control.connect(2)
    assert control.role(1) == "free"
    assert control.receive(1, {"type": "claim", "seq": 0})
    assert not control.receive(2, {"type": "claim", "seq": 0})
    assert (control.role(1), control.role(2)) == ("control", "watch")
    assert not control.receive(2, {"type": "keys", "seq": 1, "held": ["w"]})
    assert control.stats.from_watchers == 1
    cmd = source.poll(0.0)
    np.testing.assert_array_equal(cmd.twist, np.zeros(6))
    # The controller leaves: the watcher may claim.
    control.disconnect(1)
    assert control.role(2) == "free"
    assert control.receive(2, {"type": "claim", "seq": 2})
    assert control.role(2) == "control"


def test_held_keys_give_the_keyboard_twist_and_presses_give_actions():
    control, source, _ = make()
    control.connect(7)
    control.receive(7, {"type": "claim", "seq": 1})
    control.receive(7, {"type": "keys", "seq": 2, "held": ["w", "q", "bogus"], "pressed": ["g"]})
    control.receive(7, {"type": "action", "seq": 3, "name": "home"})
    cmd = source.poll(0.0)
    np.testing.assert_allclose(cmd.twist, [FULL_SPEED[0], 0, FULL_SPEED[0], 0, 0, 0])
    assert cmd.fresh and cmd.keys == ("q", "w")
    assert cmd.actions == (Action.GRIPPER, Action.HOME)
    assert source.poll(0.0).actions == ()  # presses are consumed once


def test_stale_and_malformed_messages_are_dropped():
    control, source, _ = make()
    control.connect(1)
    control.receive(1, {"type": "claim", "seq": 5})
    assert control.receive(1, {"type": "keys", "seq": 6, "held": ["w"]})
    # An older message arriving late must not re-press a released key.
    assert control.receive(1, {"type": "keys", "seq": 8, "held": []})
    assert not control.receive(1, {"type": "keys", "seq": 7, "held": ["w"]})
    assert control.stats.stale == 1
    for bad in (
        None,
        [],
        {"type": "keys"},
        {"type": "keys", "seq": "9"},
        {"seq": 10},
        {"type": "action", "seq": 11, "name": "explode"},
        {"type": "keys", "seq": True},
    ):
        assert not control.receive(1, bad)
    assert control.stats.malformed == 7
    assert not np.any(source.poll(0.0).twist)


def test_release_and_disconnect_drop_every_held_key():
    control, source, _ = make()
    control.connect(1)
    control.receive(1, {"type": "claim", "seq": 0})
    control.receive(1, {"type": "keys", "seq": 1, "held": ["w", "a"]})
    assert np.any(source.poll(0.0).twist)
    control.receive(1, {"type": "release", "seq": 2})
    assert source.poll(0.0).fresh and not np.any(source.poll(0.0).twist)
    control.receive(1, {"type": "keys", "seq": 3, "held": ["s"]})
    control.disconnect(1)
    cmd = source.poll(0.0)
    assert not cmd.fresh and not np.any(cmd.twist) and cmd.status == "device lost"
    assert control.stats.releases == 2


def test_a_silent_page_stops_being_fresh_after_the_stall_timeout():
    control, source, clock = make(stall=0.15)
    control.connect(1)
    control.receive(1, {"type": "claim", "seq": 0})
    control.receive(1, {"type": "keys", "seq": 1, "held": ["w"]})
    clock.now += 0.14
    assert source.poll(0.0).fresh
    clock.now += 0.02  # 0.16 s of silence: the controller's timeout takes over
    cmd = source.poll(0.0)
    assert not cmd.fresh and not np.any(cmd.twist)
    control.receive(1, {"type": "keys", "seq": 2, "held": ["w"]})  # heartbeat again
    assert source.poll(0.0).fresh
