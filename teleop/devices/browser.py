"""The browser page as a command source: held keys and buttons from a websocket client.

The web gateway (``teleop.web``) feeds :class:`BrowserControl` from its network thread;
the control loop polls :class:`BrowserSource` once per tick. The control state knows
which client controls (one at a time; others watch), drops stale or out-of-order
messages by sequence number, releases every key when the controlling client leaves,
and reports nothing fresh once the page has been silent for ``stall_timeout``, so the
controller's 0.1 s command timeout brakes the arm.
"""

from __future__ import annotations

import threading
import time
from collections.abc import Callable
from dataclasses import dataclass, field

from ..keymap import ACTION_KEYS, MOTION_KEYS, Action
from .base import CommandSource, DeviceCommand
from .keyboard import RAW_NAMES, command_from_keys

PAGE_KEYS = frozenset(MOTION_KEYS) | frozenset(ACTION_KEYS)
"""Key tokens the page may send (the desktop key map)."""
ACTIONS_BY_NAME = {a.value: a for a in Action}
"""Button names the page may send."""


@dataclass
class ControlStats:
    """What the control state has accepted and refused (shown in the log's meta)."""

    messages: int = 0
    stale: int = 0
    """Messages dropped for a sequence number not above the last one."""
    from_watchers: int = 0
    """Commands dropped because their client does not control."""
    malformed: int = 0
    releases: int = 0
    """Times every key was released (blur, hidden page, disconnect)."""


@dataclass
class _Client:
    last_seq: int = -1


@dataclass
class BrowserControl:
    """Thread-safe state shared by the web gateway (writer) and the source (reader).

    Messages are dicts decoded from the page's JSON:
    ``{"type": "keys", "seq": n, "held": [...], "pressed": [...]}``,
    ``{"type": "action", "seq": n, "name": "home"}``, ``{"type": "release", "seq": n}``,
    ``{"type": "claim", "seq": n}`` (take control if nobody has it) and
    ``{"type": "ping", "seq": n}`` (the page's heartbeat, every 50 ms).
    """

    stall_timeout: float = 0.15
    """Seconds without a message from the controlling page after which commands are not
    fresh [s] (the page sends at least every 50 ms)."""
    clock: Callable[[], float] = time.monotonic
    stats: ControlStats = field(default_factory=ControlStats)

    def __post_init__(self) -> None:
        self._lock = threading.Lock()
        self._clients: dict[int, _Client] = {}
        self._controller: int | None = None
        self._held: frozenset[str] = frozenset()
        self._pressed: list[str] = []
        self._actions: list[Action] = []
        self._last_message = -float("inf")

    # Gateway side (network thread).
    def connect(self, client_id: int) -> None:
        """A page opened its control socket (it watches until it claims control)."""
        with self._lock:
            self._clients[client_id] = _Client()

    def disconnect(self, client_id: int) -> None:
        """A page's control socket closed: if it controlled, every key is released."""
        with self._lock:
            self._clients.pop(client_id, None)
            if self._controller == client_id:
                self._controller = None
                self._release()

    def role(self, client_id: int) -> str:
        """The page's role: "control", "watch" (another controls) or "free" (nobody does)."""
        with self._lock:
            if self._controller == client_id:
                return "control"
            return "free" if self._controller is None else "watch"

    def receive(self, client_id: int, message: object) -> bool:
        """Apply one page message; return False if it was dropped."""
        with self._lock:
            client = self._clients.get(client_id)
            if client is None or not isinstance(message, dict):
                self.stats.malformed += 1
                return False
            seq = message.get("seq")
            kind = message.get("type")
            if not isinstance(seq, int) or isinstance(seq, bool) or not isinstance(kind, str):
                self.stats.malformed += 1
                return False
            if seq <= client.last_seq:
                self.stats.stale += 1
                return False
            client.last_seq = seq
            if kind == "claim":
                if self._controller is None:
                    self._controller = client_id
                    self._last_message = self.clock()
                return self._controller == client_id
            if self._controller != client_id:
                self.stats.from_watchers += 1
                return False
            ok = self._apply(kind, message)
            if ok:
                self.stats.messages += 1
                self._last_message = self.clock()
            else:
                self.stats.malformed += 1
            return ok

    def _apply(self, kind: str, message: dict) -> bool:
        if kind == "ping":
            return True
        if kind == "release":
            self._release()
            return True
        if kind == "action":
            action = ACTIONS_BY_NAME.get(message.get("name"))
            if action is None:
                return False
            self._actions.append(action)
            return True
        if kind == "keys":
            held, pressed = message.get("held", []), message.get("pressed", [])
            if not (isinstance(held, list) and isinstance(pressed, list)):
                return False
            self._held = frozenset(k for k in held if k in PAGE_KEYS)
            self._pressed.extend(k for k in pressed if k in PAGE_KEYS)
            return True
        return False

    def _release(self) -> None:
        if self._held:
            self.stats.releases += 1
        self._held = frozenset()

    # Control-loop side.
    def snapshot(self) -> tuple[frozenset[str], list[str], list[Action], bool]:
        """(held keys, keys pressed and actions since the last call, page alive)."""
        with self._lock:
            pressed, self._pressed = self._pressed, []
            actions, self._actions = self._actions, []
            alive = (
                self._controller is not None
                and self.clock() - self._last_message <= self.stall_timeout
            )
            return self._held, pressed, actions, alive


class BrowserSource(CommandSource):
    """The browser page (held keys, action buttons) as a command source.

    While no page controls, or the controlling page has been silent past the stall
    timeout, commands are not fresh: the controller brakes after its 0.1 s timeout
    and the HUD shows "device lost".
    """

    name = "browser"
    raw_names = RAW_NAMES

    def __init__(self, control: BrowserControl | None = None):
        self.control = control or BrowserControl()

    def poll(self, now: float) -> DeviceCommand:
        """Held keys to a twist; presses and buttons to actions."""
        held, pressed, actions, alive = self.control.snapshot()
        cmd = command_from_keys(held if alive else (), pressed, fresh=alive)
        if not actions:
            return cmd
        return DeviceCommand(
            twist=cmd.twist,
            fresh=cmd.fresh,
            actions=cmd.actions + tuple(actions),
            raw=cmd.raw,
            keys=cmd.keys,
            status=cmd.status,
        )
