"""``python -m teleop --web`` flown from a real browser (Debian chromium through Playwright).

The app runs in its own process on loopback; the page is viser's client with our page
script; the session log says what the arm did. Skipped with a reason only outside CI
when chromium or Playwright is missing (CI installs both).
"""

from __future__ import annotations

import io
import json
import os
import re
import select
import shutil
import signal
import subprocess
import sys
import time
import urllib.error
import urllib.request

import numpy as np
import pytest
from PIL import Image
from websockets.exceptions import InvalidStatus
from websockets.sync.client import connect

from controller import Status
from teleop.session_log import load_log

playwright_api = pytest.importorskip("playwright.sync_api") if not os.environ.get("CI") else None
if playwright_api is None:
    import playwright.sync_api as playwright_api  # CI: a missing install must fail

CHROMIUM = shutil.which("chromium") or shutil.which("chromium-browser")
if CHROMIUM is None:
    if os.environ.get("CI"):
        raise RuntimeError("CI must install Debian's chromium (apt-get install chromium)")
    pytest.skip("chromium is not installed (apt-get install chromium)", allow_module_level=True)

STOP_SPEED = 1e-3
"""TCP speed counted as stopped [m/s]."""
STOP_WITHIN = 0.4
"""Seconds from the release to rest [s]: at 0.15 m/s the Panda passes its target and
rests where its braking ends, 0.08 s later at a steady 60 Hz (0.15 s when it was drawn
back to the target: README, the twist target); ticks late on two busy cores stretch
that (measured 0.32 s in a full suite run before)."""


class WebApp:
    """The app serving its page, and the log it writes when it ends."""

    def __init__(self, tmp_path, *args: str):
        self.log_path = tmp_path / "web.npz"
        # The duration is a safety net (a test ends its session from the page): on a
        # loaded machine (a full run beside two busy processes) 60 s ran out first.
        self.proc = subprocess.Popen(
            [sys.executable, "-m", "teleop", "--web", "--port", "0", "--duration", "120",
             "--log", str(self.log_path), "--plot", str(tmp_path / "cond.png"), *args],
            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
        )  # fmt: skip
        ready, _, _ = select.select([self.proc.stdout], [], [], 60.0)  # never block forever
        line = self.proc.stdout.readline() if ready else ""
        match = re.search(r"open (http://\S+)", line)
        if match is None:
            self.proc.kill()
            raise AssertionError(f"no URL printed: {line!r} {self.proc.stderr.read()}")
        self.url = match.group(1)
        self.base = self.url.split("?")[0].rstrip("/")

    def finish(self, timeout: float = 30.0):
        """Wait for the app to end (the page's quit), else SIGTERM it; return
        (exit code, output, log)."""
        try:
            out, err = self.proc.communicate(timeout=timeout)
        except subprocess.TimeoutExpired:
            self.proc.send_signal(signal.SIGTERM)
            out, err = self.proc.communicate(timeout=timeout)
        return self.proc.returncode, out + err, load_log(self.log_path)


@pytest.fixture(scope="module")
def browser():
    with playwright_api.sync_playwright() as pw:
        b = pw.chromium.launch(executable_path=CHROMIUM, headless=True)
        yield b
        b.close()


@pytest.fixture
def app(tmp_path, browser):
    apps = []
    PAGE_ERRORS.clear()
    PAGE_CONSOLE.clear()

    def start(*args):
        apps.append(WebApp(tmp_path, *args))
        return apps[-1]

    yield start
    for a in apps:
        if a.proc.poll() is None:
            a.proc.kill()
            a.proc.wait()
    for context in browser.contexts:  # every page of this test stops rendering
        context.close()
    assert PAGE_ERRORS == []


PAGE_ERRORS: list[str] = []
"""Uncaught errors in any test page's scripts (asserted empty after each test)."""
PAGE_CONSOLE: list[str] = []
"""The test pages' console messages (shown when a check on the page fails)."""
SMALL = {"width": 640, "height": 400}
"""Viewport of the pages not screenshotted (software WebGL costs CPU per pixel)."""
LARGE = {"width": 1280, "height": 800}


def open_page(browser, url, role="control", viewport=SMALL):
    page = browser.new_page(viewport=viewport)
    page.on("pageerror", lambda exc: PAGE_ERRORS.append(str(exc)))
    page.on("console", lambda msg: PAGE_CONSOLE.append(f"{msg.type}: {msg.text}"))
    page.goto(url)
    wait_role(page, role)
    return page


def poll(page, script: str, arg=None, timeout: float = 30.0, what: str = ""):
    """Run ``script`` (a JS function of ``arg``) in the page every 0.1 s until it returns a
    truthy value; return it. Playwright's own waits poll on the page's animation frames,
    which software WebGL on two loaded cores starved: a ``wait_for_selector`` timed out
    after 10 s with its condition already true, a ``click`` after 30 s (sibling CI and a
    local run).
    """
    deadline = time.monotonic() + timeout
    while True:
        try:
            found = page.evaluate(script, arg)
        except playwright_api.Error:  # a navigation replaced the context: try again
            found = None
        if found:
            return found
        if time.monotonic() > deadline:
            raise AssertionError(
                f"{what or script} not seen in {timeout} s; console: {PAGE_CONSOLE}"
            )
        time.sleep(0.1)


def wait_role(page, role: str, timeout: float = 30.0) -> None:
    """Wait until the overlay shows ``role`` (control, watch, free, ...)."""
    poll(page, ROLE_IS, role, timeout, f"role {role}")


ROLE_IS = "r => document.getElementById('teleop-role')?.dataset.role === r"
PRESS = """s => {
  const b = document.querySelector(s);
  if (!b || b.getClientRects().length === 0) return false;
  b.click();
  return true;
}"""


def press(page, selector: str) -> None:
    """Press an overlay button once it is shown: its click event, handled by page.js's own
    listener (see :func:`poll` for why not Playwright's ``click``)."""
    poll(page, PRESS, selector, what=f"button {selector}")


def screenshot(page, path=None) -> bytes:
    """A full-size screenshot; the page is kept small otherwise (software WebGL renders
    a 1280x800 page at about 3 frames/s here, and key events wait for the frames)."""
    page.set_viewport_size(LARGE)
    time.sleep(1.5)
    # A frame at this size can take long on a slow host: a CI run timed out at
    # Playwright's default 30 s once (software WebGL, the machine 2.5x slower than usual).
    shot = page.screenshot(path=None if path is None else str(path), timeout=120_000)
    page.set_viewport_size(SMALL)
    time.sleep(0.5)
    return shot


def held_mask(log, key):
    return np.array([key in h.split("+") for h in log.arrays["held"]])


def tcp_speed(log):
    """Each tick's own TCP speed [m/s]: its displacement over its step (0 on the first).
    A central difference would give a still tick half its successor's motion."""
    a = log.arrays
    step = np.linalg.norm(np.diff(a["tcp_pos"], axis=0), axis=1) / np.diff(a["t"])
    return np.concatenate(([0.0], step))


def stop_delay(log, t_release, before=None):
    """Seconds from ``t_release`` until the TCP speed stays below STOP_SPEED (counting the
    ticks where ``before`` is True, if given: all of them by default)."""
    t, speed = log.arrays["t"], tcp_speed(log)
    counted = (t >= t_release) if before is None else (t >= t_release) & before
    moving = np.flatnonzero(counted & (speed > STOP_SPEED))
    return 0.0 if len(moving) == 0 else float(t[moving[-1]] - t_release)


def test_holding_w_moves_the_tcp_forward_and_release_stops_it(browser, app, tmp_path):
    web = app()
    page = open_page(browser, web.url)
    before = settled_screenshot(page)
    page.keyboard.down("w")
    # 1 s: inside the free workspace (cond < 20, x < 0.65 m) even if the key-up comes
    # 1.3 s late. A full run beside a busy process: 1.23 s late for a 1.5 s press, the arm
    # at x 0.70 m and cond 45 at the release, where the damped arm still rang for 0.5 s.
    time.sleep(1.0)
    page.keyboard.up("w")
    time.sleep(1.0)
    after = screenshot(page, tmp_path / "page.png")
    for _ in range(3):  # a frame may still be on its way (measured once in CI: none moved)
        if scene_change(before, after) > 500:
            break
        after = screenshot(page, tmp_path / "page.png")
    press(page, "button[data-action=quit]")
    code, out, log = web.finish()
    assert code == 0 and "Session ended: quit (page)" in out
    a = log.arrays
    w = held_mask(log, "w")
    i0, i1 = np.flatnonzero(w)[[0, -1]]
    # Held about 1 s of wall time (software-rendering chromium on two busy cores delays
    # key events: measured up to 0.5 s late, a 2.51 s hold for a 2 s press, in a full
    # suite run; on a machine 1.8x slower, 2.35 and 2.46 s for a 1.5 s press, and 2.73 s
    # beside a busy process).
    assert 0.8 <= a["wall"][i1] - a["wall"][i0] <= 2.5
    dp = a["tcp_pos"][i1] - a["tcp_pos"][i0]
    # +x at 0.15 m/s (measured 0.151 m/s over the hold's simulated time, the ramp in it).
    assert dp[0] > 0.13 * (a["t"][i1] - a["t"][i0]) and dp[0] > 0.1, dp
    assert abs(dp[1]) < 0.02 and abs(dp[2]) < 0.02
    assert stop_delay(log, a["t"][i1]) < STOP_WITHIN
    x_after = a["tcp_pos"][i1:, 0]
    # Rests where it stopped (3 mm back before the coast rule). In free space: released
    # after 1.4-2.3 s of W from home the Panda comes back 0.6-1.7 mm (simulated, 60 Hz;
    # 1.2 mm at x 0.59 m, cond 12.8); nearer the workspace edge more (2.4-3.6 mm after
    # 2.5-2.7 s, x 0.68-0.70 m, cond 26-47: CI runs on slow hosts got there with a late
    # key-up, 2.9 mm once).
    cond_at_release = a["cond"][i1]
    came_back = x_after.max() - x_after[-1]
    assert came_back < (0.002 if cond_at_release < 20 else 0.004), (came_back, cond_at_release)
    assert log.meta["browser"]["messages"] > 20  # key events and the 50 ms heartbeat
    # The camera did not take W: the view changed only where the arm moved.
    assert_arm_drawn_and_moved(before, after)


def settled_screenshot(page, tries: int = 20) -> bytes:
    """A screenshot once the arm is drawn and the view stopped changing: the meshes, and
    then the scene's lighting, may still be on their way (a CI run under load took the
    first shot before the floor's shading settled: the corner 4 grey levels brighter
    than after, read as a camera move)."""
    shot = screenshot(page)
    for _ in range(tries):
        time.sleep(0.2)
        again = screenshot(page)
        if dark_pixels(again) > 300 and corner_change(shot, again) < 0.5:
            return again
        shot = again
    return shot


def corner_change(before: bytes, after: bytes) -> float:
    """Mean grey-level change of the floor in the lower right corner, where the arm
    never is: any change there is the camera's (or the lighting's)."""
    a, b = gray(before), gray(after)
    return float(np.abs(a[700:790, 1000:1270] - b[700:790, 1000:1270]).mean())


def gray(png: bytes) -> np.ndarray:
    return np.asarray(Image.open(io.BytesIO(png)).convert("L"), float)


def dark_pixels(png: bytes) -> int:
    """Dark pixels in the scene (left of the panel, above the buttons): the Panda's
    black joint caps; the floor and its grid lines are lighter."""
    return int((gray(png)[150:700, 320:940] < 90).sum())


def scene_change(before: bytes, after: bytes) -> int:
    """Pixels of the scene (as in ``dark_pixels``) that changed markedly between two shots."""
    a, b = gray(before), gray(after)
    return int((np.abs(a[150:700, 320:940] - b[150:700, 320:940]) > 40).sum())


def assert_arm_drawn_and_moved(before: bytes, after: bytes) -> None:
    """Both screenshots show the arm, it moved between them, the camera did not."""
    assert dark_pixels(before) > 300 and dark_pixels(after) > 300, "the arm is not drawn"
    assert scene_change(before, after) > 500, f"the arm did not move on the page: {PAGE_CONSOLE}"
    assert corner_change(before, after) < 2.0, "the camera moved (W reached viser)"


def test_two_keys_at_once_move_along_both_axes(browser, app):
    web = app()
    page = open_page(browser, web.url)
    page.keyboard.down("w")
    page.keyboard.down("q")
    time.sleep(1.5)
    page.keyboard.up("w")
    page.keyboard.up("q")
    time.sleep(0.5)
    press(page, "button[data-action=quit]")
    _, _, log = web.finish()
    both = held_mask(log, "w") & held_mask(log, "q")
    i0, i1 = np.flatnonzero(both)[[0, -1]]
    dp = log.arrays["tcp_pos"][i1] - log.arrays["tcp_pos"][i0]
    assert dp[0] > 0.1 and dp[2] > 0.1
    assert abs(dp[0] - dp[2]) < 0.3 * dp[0]  # the same speed on both axes


def test_blurring_the_page_with_a_key_held_stops_the_arm(browser, app):
    web = app()
    page = open_page(browser, web.url)
    page.keyboard.down("a")
    time.sleep(1.0)
    # The window loses focus while A is still down (no keyup ever arrives).
    page.evaluate("window.dispatchEvent(new Event('blur'))")
    time.sleep(1.0)
    press(page, "button[data-action=quit]")
    _, _, log = web.finish()
    a = held_mask(log, "a")
    assert a.sum() > 30
    t_blur = log.arrays["t"][np.flatnonzero(a)[-1]]
    assert stop_delay(log, t_blur) < STOP_WITHIN
    assert log.meta["browser"]["releases"] >= 1


def test_a_stalled_control_socket_brakes_within_the_timeout(app):
    """A client that stops sending (socket open, no heartbeat): not fresh after 0.15 s,
    then the controller's 0.1 s timeout brakes."""
    web = app()
    ws_url = web.base.replace("http://", "ws://") + "/teleop/control"
    with connect(ws_url, open_timeout=10) as ws:
        ws.send(json.dumps({"type": "claim", "seq": 0}))
        for seq in range(1, 40):  # 2 s of W with a 50 ms heartbeat
            ws.send(json.dumps({"type": "keys", "seq": seq, "held": ["w"]}))
            time.sleep(0.05)
        t_silent = time.monotonic()
        time.sleep(1.5)  # stalled: open, silent
        t_quit = time.monotonic()
        ws.send(json.dumps({"type": "action", "seq": 100, "name": "quit"}))
        time.sleep(0.2)  # open until the quit's tick has run (else a race: see below)
    _, _, log = web.finish()
    a = log.arrays
    wall0 = log.meta["wall0_monotonic"]
    # The quit ends the stall: the tick that takes it sees a live page still holding W
    # (that client never released it) and moves the arm, so only the ticks before it
    # count. Failed twice in CI, "moving 1.37 s into the stall": the socket closed right
    # after the quit, and a tick that took the quit before the close moved; the speed, a
    # central difference then, gave the tick before it half that motion.
    stalled = wall0 + a["wall"] < t_quit
    fresh = (a["fresh"] > 0.5) & stalled
    last_fresh_w = np.flatnonzero(fresh & held_mask(log, "w"))[-1]
    assert abs((wall0 + a["wall"][last_fresh_w]) - t_silent) < 0.3
    delay = stop_delay(log, a["t"][last_fresh_w], stalled)
    assert delay < 0.15 + 0.1 + STOP_WITHIN, _moving_ticks(log, last_fresh_w, stalled)
    assert not fresh[last_fresh_w + 15 : last_fresh_w + 60].any()  # 0.25-1 s later
    assert Status.COMMAND_TIMEOUT.value in set(a["status"][last_fresh_w : last_fresh_w + 30])


def _moving_ticks(log, start: int, counted) -> str:
    """The ticks after ``start`` where the TCP still moved, for the failure message."""
    a, speed = log.arrays, tcp_speed(log)
    rows = [
        f"t {a['t'][i] - a['t'][start]:.3f} wall {a['wall'][i] - a['wall'][start]:.3f} "
        f"speed {speed[i]:.4f} fresh {a['fresh'][i]:.0f} status {a['status'][i]}"
        for i in np.flatnonzero(counted & (speed > STOP_SPEED))
        if i > start
    ]
    return "TCP moving after the stall began: " + "; ".join(rows[-8:])


def test_a_second_page_watches_and_cannot_command(browser, app):
    web = app()
    first = open_page(browser, web.url, "control")
    second = open_page(browser, web.url, "watch")
    second.keyboard.down("w")
    time.sleep(1.0)
    second.keyboard.up("w")
    press(second, "button[data-action=home]")
    assert second.locator("#teleop-role").get_attribute("data-role") == "watch"
    first.close()  # the controller leaves: the watcher may take control
    wait_role(second, "free", 10.0)
    press(second, "#teleop-claim")
    wait_role(second, "control", 10.0)
    second.keyboard.down("s")
    time.sleep(0.7)
    second.keyboard.up("s")
    press(second, "button[data-action=quit]")
    _, _, log = web.finish()
    assert not held_mask(log, "w").any()  # the watcher's W never reached the session
    assert log.meta["browser"]["from_watchers"] > 0
    s = held_mask(log, "s")
    i0, i1 = np.flatnonzero(s)[[0, -1]]
    assert log.arrays["tcp_pos"][i1, 0] - log.arrays["tcp_pos"][i0, 0] < -0.05


def test_an_explicit_bind_needs_the_token(browser, app):
    web = app("--bind", "127.0.0.2")
    assert "?token=" in web.url and web.url.startswith("http://127.0.0.2:")
    for url in (web.base + "/", web.base + "/?token=wrong"):
        with pytest.raises(urllib.error.HTTPError) as err:
            urllib.request.urlopen(url, timeout=5)
        assert err.value.code == 403
    with pytest.raises(InvalidStatus, match="403"):
        connect(web.base.replace("http://", "ws://") + "/teleop/control", open_timeout=5)
    page = open_page(browser, web.url)  # the token URL works, its websockets by cookie
    press(page, "button[data-action=quit]")
    code, _, log = web.finish()
    assert code == 0 and log.meta["browser"]["refused"] >= 3


def test_a_taken_port_is_a_one_line_error(app, tmp_path):
    web = app()
    port = web.base.rsplit(":", 1)[1]
    proc = subprocess.run(
        [sys.executable, "-m", "teleop", "--web", "--port", port, "--log", str(tmp_path / "b"),
         "--plot", str(tmp_path / "b.png")],
        capture_output=True, text=True, timeout=60,
    )  # fmt: skip
    assert proc.returncode == 2
    assert proc.stderr.count("\n") == 1 and "pick another --port" in proc.stderr
    assert "Traceback" not in proc.stderr
    web.proc.send_signal(signal.SIGTERM)  # the first server still ends with its outputs
    code, out, log = web.finish()
    assert code == 143 and "Session ended: sigterm" in out and len(log.arrays["t"]) > 10


def test_the_screenshot_checks_its_output_before_starting_anything():
    r = subprocess.run(
        [sys.executable, "-m", "teleop.web.screenshot", "--out", "/proc/web_page.png"],
        capture_output=True,
        text=True,
        timeout=60,
    )
    assert r.returncode == 2
    assert r.stderr == (
        "screenshot: error: cannot write the screenshot to /proc/web_page.png: "
        "No such file or directory\n"
    )
