"""Device sessions replay exactly; missing devices and unwritable outputs fail up front."""

import numpy as np
import pytest

from controller import DLSController, QPController
from teleop.app import main
from teleop.devices import SpaceMouseSource
from teleop.session import Session
from teleop.session_log import load_log

from .test_app import run_cli
from .test_devices_spacemouse import FakeHid, buttons, combined, settle


@pytest.fixture
def spacemouse_log(panda, tmp_path):
    """A 3 s session from a synthesised SpaceMouse stream: push, twist, press left."""
    dev = FakeHid()
    src = SpaceMouseSource(open_handle=lambda: dev)
    src.start()
    session = Session(
        panda, {"qp": QPController(panda), "dls": DLSController(panda)}, "qp", source=src
    )
    rng = np.random.default_rng(3)
    try:
        for k in range(180):
            axes = (rng.normal(0, 120, size=6) + [0, -200, 0, 0, 0, 150 * (k > 90)]).astype(int)
            dev.push(combined(*np.clip(axes, -350, 350).tolist()))
            if k == 60:
                dev.push(buttons(1))
            if k == 61:
                dev.push(buttons(0))
            settle(src, src.parser.reports + src.parser.malformed + 1)
            session.tick()
    finally:
        src.stop()
    return session, session.log.save(tmp_path / "mouse")


def test_spacemouse_session_replays_exactly(spacemouse_log, tmp_path):
    _, path = spacemouse_log
    original = load_log(path)
    assert original.meta["device"] == "spacemouse"
    assert original.arrays["raw"].shape == (180, 7)
    assert "gripper" in original.arrays["actions"]
    assert (
        main(
            ["--script", str(path), "--log", str(tmp_path / "r"), "--plot", str(tmp_path / "r.png")]
        )
        == 0
    )
    replay = load_log(tmp_path / "r.npz")
    np.testing.assert_array_equal(replay.arrays["q"], original.arrays["q"])
    np.testing.assert_array_equal(replay.arrays["raw"], original.arrays["raw"])
    assert replay.meta["device"] == "spacemouse"


def test_spacemouse_session_replays_through_dls(spacemouse_log, tmp_path):
    _, path = spacemouse_log
    code = main(
        ["--script", str(path), "--controller", "dls", "--log", str(tmp_path / "d"),
         "--plot", str(tmp_path / "d.png")]
    )  # fmt: skip
    assert code == 0
    original, replay = load_log(path), load_log(tmp_path / "d.npz")
    np.testing.assert_array_equal(replay.arrays["twist_cmd"], original.arrays["twist_cmd"])
    assert set(replay.arrays["controller"]) == {"dls"}


@pytest.mark.parametrize("device", ["spacemouse", "gamepad"])
def test_missing_device_is_one_line_and_exit_2(device, tmp_path):
    r = run_cli("--device", device, "--headless", "--log", str(tmp_path / "x"))
    assert r.returncode == 2, r.stderr
    lines = [ln for ln in r.stderr.splitlines() if ln.strip()]
    assert len(lines) == 1 and lines[0].startswith(f"teleop: error: {device}:")
    assert "Traceback" not in r.stderr and not (tmp_path / "x.npz").exists()


@pytest.mark.parametrize("flag", ["--log", "--plot", "--record"])
def test_unwritable_output_fails_before_the_session(flag, tmp_path):
    blocker = tmp_path / "file"
    blocker.write_text("not a folder")
    bad = str(blocker / ("out.mp4" if flag == "--record" else "out.png"))
    r = run_cli("--script", "circle", flag, bad)
    assert r.returncode == 2, r.stderr
    assert r.stderr.count("\n") == 1 and "is not a folder" in r.stderr
    assert "Max condition number" not in r.stdout  # no session ran


def test_output_failing_at_the_end_exits_non_zero(tmp_path, monkeypatch, capsys):
    from teleop import app

    def broken(*args, **kwargs):
        raise OSError("disk full")

    monkeypatch.setattr(app, "plot_condition", broken)
    code = main(
        ["--script", "circle", "--log", str(tmp_path / "s"), "--plot", str(tmp_path / "c.png")]
    )
    assert code == 1
    assert (tmp_path / "s.npz").exists()  # the log is still written
    assert "cannot write the figure: disk full" in capsys.readouterr().err
