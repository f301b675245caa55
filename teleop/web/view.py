"""The browser view: viser (scene and panel) behind the gateway, updated from a session."""

from __future__ import annotations

import contextlib
import io
import socket
import time

import viser

from controller import Robot, StepResult

from ..devices.browser import BrowserControl
from ..pacing import pacer
from ..session import Session
from .access import AccessPolicy
from .gateway import Gateway
from .panel import HudPanel
from .scene import ArmScene, camera_pose

SCENE_RATE = 30.0
"""Scene updates per second [Hz] (the arm, the target frame, the ellipsoid)."""
HUD_RATE = 10.0
"""HUD and plot updates per second [Hz]."""


class WebView:
    """Serve the arm, the HUD and the key capture on ``bind:port``."""

    def __init__(
        self,
        robot: Robot,
        control: BrowserControl,
        bind: str,
        port: int,
        policy: AccessPolicy,
    ):
        self.robot = robot
        # viser prints its own (internal) address; the gateway's URL is the one to open.
        with contextlib.redirect_stdout(io.StringIO()):
            self.server = viser.ViserServer(host="127.0.0.1", port=0, verbose=False)
        # The share button would open a public tunnel past the gateway's token.
        self.server.gui.configure_theme(show_share_button=False, dark_mode=False)
        position, look_at = camera_pose(robot)
        self.server.initial_camera.position = tuple(position)
        self.server.initial_camera.look_at = tuple(look_at)
        self.server.initial_camera.up = (0.0, 0.0, 1.0)
        self.scene = ArmScene(self.server, robot)
        self.panel = HudPanel(self.server)
        self.gateway = Gateway(bind, port, self.server.get_port(), control, policy)
        self.policy = policy
        self._next_scene = 0.0
        self._next_hud = 0.0

    def start(self) -> None:
        """Bind the gateway (WebServerError if it cannot)."""
        try:
            self.gateway.start()
        except BaseException:
            self.server.stop()
            raise

    @property
    def url(self) -> str:
        """The URL to open (with the token when one is needed)."""
        host = self.gateway.host
        if host in ("0.0.0.0", "::"):
            host = socket.gethostname()
        return self.policy.url(host, self.gateway.port)

    def show(self, session: Session, r: StepResult) -> None:
        """Push this tick to the page when its scene or HUD is due (wall-clock rates)."""
        now = time.monotonic()
        ctrl = session.controller
        if now >= self._next_scene:
            self._next_scene = now + 1.0 / SCENE_RATE
            self.scene.update(session.plant.data, r.target, ctrl.tcp_jacobian()[:3], r.cond)
        if now >= self._next_hud:
            self._next_hud = now + 1.0 / HUD_RATE
            self.panel.update(session.t, session.state, r, getattr(ctrl, "solver", ""))

    def stop(self) -> None:
        """Close the page's connections and both servers."""
        self.gateway.stop()
        with contextlib.redirect_stdout(io.StringIO()):
            self.server.stop()


def run_web(session: Session, view: WebView, duration: float | None, rate: float) -> str:
    """The browser as the device, in real time at ``rate`` Hz; return the end reason."""
    limiter = pacer(session.plant, rate)
    t_end = None if duration is None else time.monotonic() + duration
    while t_end is None or time.monotonic() < t_end:
        r = session.tick()
        if session.state.quit_requested:
            return "quit (page)"
        view.show(session, r)
        limiter.sleep()
    return "duration"
