"""End to end in a real window: Xvfb, the passive viewer, pynput, keys from xdotool."""

import os
import select
import signal
import subprocess
import sys
import time

import numpy as np
import pytest
from PIL import Image

from teleop.robot_check import FrankySim
from teleop.session_log import load_log

pytestmark = pytest.mark.display


class App:
    """``python -m teleop`` in a real X window, driven by xdotool."""

    def __init__(self, display, tmp_path, *extra):
        self.env = {**os.environ, "DISPLAY": display}
        self.env.pop("MUJOCO_GL", None)
        self.log = tmp_path / "session.npz"
        self.plot = tmp_path / "cond.png"
        self.proc = subprocess.Popen(
            [
                sys.executable,
                "-m",
                "teleop",
                "--log",
                str(self.log),
                "--plot",
                str(self.plot),
                "--duration",
                "60",
                *extra,
            ],
            stdout=subprocess.PIPE,
            stderr=subprocess.PIPE,
            text=True,
            env=self.env,
        )
        line = ""
        deadline = time.monotonic() + 60
        while "Teleop ready" not in line:
            # Never block past the deadline on a silent app (a stuck start must fail).
            ready, _, _ = select.select([self.proc.stdout], [], [], 1.0)
            if ready:
                line = self.proc.stdout.readline()
                if not line and self.proc.poll() is not None:
                    pytest.fail(f"teleop exited early: {self.proc.stderr.read()}")
            if time.monotonic() > deadline:
                self.proc.kill()
                pytest.fail(
                    f"teleop did not start within 60 s: {self.proc.communicate()[1][-2000:]}"
                )
        out = self.xdo("search", "--sync", "--name", "MuJoCo")
        self.windows = out.split()  # GLFW may report more than one window id
        self.window = self.windows[-1]
        self.xdo("windowactivate", "--sync", self.window, check=False)
        self.xdo("windowfocus", "--sync", self.window, check=False)
        time.sleep(1.5)  # let the loop run a few ticks at rest

    def xdo(self, *args, check=True):
        r = subprocess.run(
            ["xdotool", *args], env=self.env, capture_output=True, text=True, timeout=30
        )
        if check:
            assert r.returncode == 0, r.stderr
        return r.stdout

    def hold(self, key, seconds):
        self.xdo("keydown", key)
        time.sleep(seconds)
        self.xdo("keyup", key)
        time.sleep(0.4)

    def finish(self, timeout=30):
        try:
            out, err = self.proc.communicate(timeout=timeout)
        except subprocess.TimeoutExpired:
            self.proc.kill()  # never leave a window behind for the next test
            out, err = self.proc.communicate()
            pytest.fail(
                f"teleop did not exit within {timeout} s; stdout: {out[-600:]!r}; stderr: {err[-2000:]}"
            )
        return self.proc.returncode, out, err


def _moved_while(log, key, axis):
    a = log.arrays
    held = np.array([key in h.split("+") for h in a["held"]])
    idx = np.flatnonzero(held)
    assert len(idx) > 10, f"{key!r} was held for only {len(idx)} ticks"
    start, end = idx[0], min(idx[-1] + 5, len(held) - 1)
    moved = a["tcp_pos"][end] - a["tcp_pos"][start]
    expected = held.sum() * log.meta["dt"] * 0.15
    return moved, expected


def test_keys_move_the_arm_and_esc_writes_everything(xdisplay, tmp_path):
    app = App(xdisplay, tmp_path)
    app.hold("w", 1.0)
    app.hold("q", 0.7)
    for key in ("3", "0", "grave"):  # viewer shortcuts: geom groups, labels
        app.xdo("key", key)
        time.sleep(0.2)
    app.xdo("key", "Escape")
    code, out, err = app.finish()
    assert code == 0, err
    assert "Max condition number reached:" in out and "Session ended: esc" in out
    assert app.plot.stat().st_size > 10_000
    log = load_log(app.log)
    moved, expected = _moved_while(log, "w", 0)
    assert moved[0] == pytest.approx(expected, rel=0.1, abs=0.003)
    assert abs(moved[1]) < 0.003 and abs(moved[2]) < 0.003
    moved, expected = _moved_while(log, "q", 2)
    assert moved[2] == pytest.approx(expected, rel=0.1, abs=0.003)
    # The viewer saw W and Q (its wireframe / camera-frame shortcuts) and was put back.
    assert log.meta["viewer_flags_end"] == log.meta["viewer_flags_start"]
    assert log.meta["viewer_flag_restores"] >= 1
    # The loop ran at its 60 Hz on the wall clock (a real rate limiter, not free-running).
    rate = 1.0 / np.median(np.diff(log.arrays["wall"]))
    assert 45.0 < rate < 63.0, f"loop ran at {rate:.1f} Hz"


HOLD_SIM_TIME = 0.15
"""franky-sim's time [s] W is held for (at least 1 s, at most 5 s of wall time)."""


def _sim_time(sim) -> float:
    """franky-sim's simulated time [s] at its last tick (0 before the first)."""
    sim_time = sim.recording.arrays()[1]
    return float(sim_time[-1]) if len(sim_time) else 0.0


def _fly_franky_sim(xdisplay, tmp_path):
    """Hold W on the FR3 flying franky-sim, then Esc with W still held: (exit code, stdout,
    stderr, the app, franky-sim's wall times and joint velocities, the exit's wall time)."""
    with FrankySim("127.0.0.17") as sim:
        time.sleep(0.2)
        # The tracking threshold at twice the default: with the whole suite beside it,
        # franky-sim starves behind its reference (one CI run: 0.051 rad on joint 4, the
        # default 0.05 tripped); the fault itself is tested in test_session_tracking.
        app = App(xdisplay, tmp_path, "--robot", "fr3", "--plant", "franky", "--host",
                  "127.0.0.17", "--no-realtime", "--tracking-threshold", "0.1")  # fmt: skip
        sim_t0 = _sim_time(sim)
        app.xdo("keydown", "w")
        time.sleep(1.0)
        deadline = time.monotonic() + 4.0
        while _sim_time(sim) - sim_t0 < HOLD_SIM_TIME and time.monotonic() < deadline:
            time.sleep(0.1)  # a loaded machine slows franky-sim: hold W for its time
        app.xdo("key", "Escape")  # with W still held: the arm is moving
        code, out, err = app.finish()
        exited = time.monotonic()
        app.xdo("keyup", "w", check=False)
        wall, _, _, dq = sim.recording.arrays()
    return code, out, err, app, wall, dq, exited


def test_keys_fly_franky_sim_and_esc_brings_the_arm_to_rest(xdisplay, tmp_path):
    """The keyboard in the viewer flying the FR3 on franky-sim: W moves the arm along x,
    Esc ends the session with the stop motion joined (the arm at rest when it exits)."""
    code, out, err, app, wall, dq, exited = _fly_franky_sim(xdisplay, tmp_path)
    if code != 0 and "lost the connection" in err:
        # franky-sim runs in this process at about a quarter of real time beside the
        # software-GL viewer; one CI run (the suite on two busy cores) starved it until
        # libfranka dropped the connection ("Net Exception"), which the app reported as it
        # should (one line, exit 3). Such a run says nothing about the keys: fly once more.
        (tmp_path / "again").mkdir()
        code, out, err, app, wall, dq, exited = _fly_franky_sim(xdisplay, tmp_path / "again")
    assert code == 0 and "Session ended: esc" in out, err
    log = load_log(app.log)
    assert log.meta["plant"] == "franky"
    moved = log.arrays["tcp_pos"][-1] - log.arrays["tcp_pos"][0]
    # W: +x. franky-sim beside the software-GL viewer runs at ~1/4 of real time, and the
    # loop plans on its clock: 10-15 mm measured for 1 s of wall time alone, 1.5 mm with a
    # soak and the test suite beside it (hence W held for HOLD_SIM_TIME of its time).
    assert moved[0] > 0.004 and abs(moved[1]) < 0.3 * moved[0], moved
    assert np.abs(dq).max() > 0.05  # franky-sim's arm moved
    # At rest when the process exited (joint 7 rings in franky-sim's servo).
    assert np.abs(dq[wall <= exited][-50:, :6]).max() < 1e-2


@pytest.mark.parametrize(("sig", "code"), [(signal.SIGTERM, 143), (signal.SIGINT, 130)])
def test_signals_still_write_log_and_figure(xdisplay, tmp_path, sig, code):
    app = App(xdisplay, tmp_path)
    app.hold("a", 0.5)
    app.proc.send_signal(sig)
    rc, out, err = app.finish()
    assert rc == code, err
    assert app.plot.exists() and load_log(app.log).arrays["held"].size > 10
    assert "Max condition number reached:" in out


def _send_wm_delete(display, window):
    """What a window manager's close button sends (there is no WM under Xvfb)."""
    from Xlib import X, protocol
    from Xlib import display as xdisplay

    d = xdisplay.Display(display)
    win = d.create_resource_object("window", int(window))
    protocols = d.intern_atom("WM_PROTOCOLS")
    delete = d.intern_atom("WM_DELETE_WINDOW")
    event = protocol.event.ClientMessage(
        window=win, client_type=protocols, data=(32, [delete, X.CurrentTime, 0, 0, 0])
    )
    win.send_event(event, event_mask=X.NoEventMask)
    d.flush()
    d.close()


def test_closing_the_window_writes_everything_and_exits_0(xdisplay, tmp_path):
    app = App(xdisplay, tmp_path)
    app.hold("d", 0.5)
    # Under Xvfb (no window manager) the viewer now and then misses a WM_DELETE_WINDOW
    # (seen in about 1 of 8 runs, more under load: its loop keeps running). Click "close"
    # again, as a user would.
    for _ in range(15):
        for window in app.xdo("search", "--name", "MuJoCo", check=False).split():
            _send_wm_delete(xdisplay, window)  # fresh ids: the viewer may replace its window
        try:
            app.proc.wait(timeout=3)
            break
        except subprocess.TimeoutExpired:
            continue
    code, out, err = app.finish()
    assert code == 0, err
    assert "Session ended: window closed" in out
    assert app.plot.exists() and len(load_log(app.log)) > 10


def test_hud_shows_the_status_and_metrics(xdisplay, tmp_path):
    """A screenshot of the real window has the HUD (text drawn top left)."""
    import shutil

    if not shutil.which("ffmpeg"):
        pytest.skip("ffmpeg is needed to grab the screen")
    app = App(xdisplay, tmp_path)
    shot = tmp_path / "shot.png"
    # Software rendering on a busy machine may not have drawn the first frame yet (a CI
    # run grabbed an all-black screen 1.5 s after the window appeared): grab again, up to
    # 10 s, until the HUD is there.
    for _ in range(20):
        subprocess.run(
            ["ffmpeg", "-loglevel", "error", "-y", "-f", "x11grab", "-video_size", "1280x800",
             "-i", xdisplay, "-frames:v", "1", str(shot)],
            check=True, env=app.env, timeout=30,
        )  # fmt: skip
        img = np.asarray(Image.open(shot).convert("L"), dtype=float)
        hud = img[5:230, 5:220]  # the HUD box: light text on a dark panel
        if (hud > 200).mean() > 0.01:
            break
        time.sleep(0.5)
    app.xdo("key", "Escape")
    code, _, err = app.finish()
    assert code == 0, err
    assert (hud > 200).mean() > 0.01 and (hud < 80).mean() > 0.3
