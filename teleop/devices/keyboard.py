"""Keyboard input through pynput: a held-keys set and a queue of presses.

The pynput callbacks only record intent; the control loop reads a snapshot each
tick. ``pynput`` is imported in :meth:`KeyboardInput.start` only: importing it
without a display raises (an optional back end probed at start, not a cycle).
"""

from __future__ import annotations

import threading
import time
from typing import Any

from ..keymap import MOTION_KEYS, actions_from_keys, twist_from_keys
from .base import FULL_SPEED, CommandSource, DeviceCommand
from .errors import DeviceError

START_TIMEOUT = 5.0
"""Longest wait for pynput's listener to become ready [s]."""
START_ATTEMPTS = 2


def _wait_ready(listener: Any, timeout: float) -> bool:
    """True once the listener is ready; False if its thread died or ``timeout`` passed
    (pynput's own ``wait`` blocks forever when the listener thread dies first).
    """
    ready = threading.Event()
    threading.Thread(target=lambda: (listener.wait(), ready.set()), daemon=True).start()
    deadline = time.monotonic() + timeout
    while not ready.wait(0.05):
        if not listener.is_alive() or time.monotonic() > deadline:
            return False
    return True


class KeyboardUnavailableError(DeviceError):
    """pynput cannot read the keyboard (no display, no permission)."""


def key_token(key: Any) -> str | None:
    """Normalise a pynput key (``KeyCode`` with ``.char`` or ``Key`` with ``.name``)."""
    char = getattr(key, "char", None)
    if char:
        return char.lower()
    name = getattr(key, "name", None)
    return name or None


class KeyboardInput:
    """Thread-safe record of held keys and presses from pynput callbacks."""

    def __init__(self) -> None:
        self._lock = threading.Lock()
        self._held: set[str] = set()
        self._pressed: list[str] = []
        self._listener: Any = None

    # pynput callbacks (listener thread): record only.
    def on_press(self, key: Any) -> None:
        """Pynput press callback."""
        token = key_token(key)
        if token is None:
            return
        with self._lock:
            if token not in self._held:
                self._pressed.append(token)
            self._held.add(token)

    def on_release(self, key: Any) -> None:
        """Pynput release callback."""
        token = key_token(key)
        if token is None:
            return
        with self._lock:
            self._held.discard(token)

    def snapshot(self) -> tuple[frozenset[str], list[str]]:
        """Held keys now, and the keys pressed since the last snapshot."""
        with self._lock:
            pressed, self._pressed = self._pressed, []
            return frozenset(self._held), pressed

    @property
    def alive(self) -> bool:
        """True while the listener thread runs (always True if never started)."""
        return self._listener is None or bool(self._listener.is_alive())

    def start(self) -> None:
        """Start the pynput listener; raise KeyboardUnavailableError if it cannot read keys."""
        try:
            from pynput import keyboard
        except Exception as exc:
            raise KeyboardUnavailableError(
                f"pynput cannot read the keyboard ({str(exc).splitlines()[0]}); on Linux start "
                "an X display (or Xvfb with +extension RECORD), on macOS allow the terminal in "
                "Settings > Privacy > Accessibility, or run headless: python -m teleop --script day3"
            ) from None
        # The listener thread can die before it is ready (seen once under Xvfb in CI):
        # then pynput's wait() never returns. Wait with a deadline, and try again once.
        for _ in range(START_ATTEMPTS):
            listener = keyboard.Listener(on_press=self.on_press, on_release=self.on_release)
            listener.start()
            if _wait_ready(listener, START_TIMEOUT):
                break
            listener.stop()
        else:
            raise KeyboardUnavailableError(
                f"pynput's keyboard listener did not start within {START_TIMEOUT:g} s "
                f"({START_ATTEMPTS} tries): check the X display (Xvfb needs +extension "
                "RECORD), or run headless: python -m teleop --script day3"
            )
        if getattr(listener, "IS_TRUSTED", True) is False:
            raise KeyboardUnavailableError(
                "pynput is not trusted to read keys: allow this terminal in Settings > Privacy "
                "> Accessibility, or run headless: python -m teleop --script day3"
            )
        self._listener = listener

    def stop(self) -> None:
        """Stop the listener."""
        if self._listener is not None:
            self._listener.stop()


RAW_NAMES = ("x", "y", "z", "rx", "ry", "rz")


def command_from_keys(
    held: frozenset[str] | set[str] | tuple[str, ...],
    pressed: list[str] | tuple[str, ...] = (),
    fresh: bool = True,
) -> DeviceCommand:
    """The command for held and just-pressed key tokens (the keyboard's map).

    ``raw`` holds the per-axis deflection in {-1, 0, 1}.
    """
    twist = twist_from_keys(held, *FULL_SPEED)
    keys = tuple(sorted(k for k in held if k in MOTION_KEYS))
    return DeviceCommand(
        twist=twist,
        fresh=fresh,
        actions=tuple(actions_from_keys(pressed)),
        raw=twist_from_keys(held, 1.0, 1.0),
        keys=keys,
        status="ok" if fresh else "device lost",
    )


class KeyboardSource(CommandSource):
    """The keyboard (pynput) as a command source.

    A dead listener thread delivers nothing fresh: the controller repeats the last
    command for its timeout (0.1 s), then stops the arm; the status says "device lost".
    Esc held counts as the quit action.
    """

    name = "keyboard"
    raw_names = RAW_NAMES

    def __init__(self, keyboard: KeyboardInput | None = None):
        self.keyboard = keyboard or KeyboardInput()

    def start(self) -> None:
        """Start the pynput listener (KeyboardUnavailableError without a display)."""
        self.keyboard.start()

    def poll(self, now: float) -> DeviceCommand:
        """Held keys to a twist, presses to actions."""
        held, pressed = self.keyboard.snapshot()
        if "esc" in held and "esc" not in pressed:
            pressed = [*pressed, "esc"]
        alive = self.keyboard.alive
        if not alive:
            return command_from_keys((), pressed, fresh=False)
        return command_from_keys(held, pressed)

    def stop(self) -> None:
        """Stop the listener."""
        self.keyboard.stop()
