"""The teleop command line, headless: scripts, outputs, errors."""

import gc
import os
import signal
import subprocess
import sys

import numpy as np
import pytest

from teleop import app
from teleop.app import main
from teleop.session_log import load_log


def run_cli(*args, env=None, timeout=120):
    env = dict(os.environ if env is None else env)
    return subprocess.run(
        [sys.executable, "-m", "teleop", *args],
        capture_output=True,
        text=True,
        timeout=timeout,
        env=env,
    )


def test_headless_day3_script_writes_log_plot_and_summary(tmp_path, capsys):
    code = main(
        [
            "--script",
            "day3",
            "--controller",
            "dls",
            "--log",
            str(tmp_path / "s"),
            "--plot",
            str(tmp_path / "c.png"),
        ]
    )
    out = capsys.readouterr().out
    assert code == 0
    assert (tmp_path / "c.png").stat().st_size > 10_000
    log = load_log(tmp_path / "s.npz")
    assert 29.0 < log.arrays["t"][-1] + 1 / 60 <= 30.5  # the lab's ~30 s
    max_line = [ln for ln in out.splitlines() if ln.startswith("Max condition number reached: ")]
    above_line = [
        ln for ln in out.splitlines() if ln.startswith("Time spent above threshold (cond > 500): ")
    ]
    assert max_line and above_line
    assert float(max_line[0].split(": ")[1]) == pytest.approx(log.arrays["cond"].max(), rel=1e-3)
    assert float(above_line[0].split(": ")[1].rstrip(" s")) > 1.0  # DLS spikes past 500


def test_replay_of_a_log_reproduces_it(tmp_path, capsys):
    assert (
        main(
            ["--script", "stretch", "--log", str(tmp_path / "a"), "--plot", str(tmp_path / "a.png")]
        )
        == 0
    )
    assert (
        main(
            [
                "--script",
                str(tmp_path / "a.npz"),
                "--log",
                str(tmp_path / "b"),
                "--plot",
                str(tmp_path / "b.png"),
            ]
        )
        == 0
    )
    a, b = load_log(tmp_path / "a.npz"), load_log(tmp_path / "b.npz")
    np.testing.assert_array_equal(a.arrays["q"], b.arrays["q"])


@pytest.mark.parametrize(
    "robot, tolerance",
    [("panda", 0.05), ("iiwa14", 0.005)],  # position servos; computed torque on motors
)
def test_duration_and_physics_mode(tmp_path, robot, tolerance):
    assert (
        main(
            [
                "--robot",
                robot,
                "--script",
                "circle",
                "--duration",
                "2",
                "--sim",
                "physics",
                "--log",
                str(tmp_path / "p"),
                "--plot",
                str(tmp_path / "p.png"),
            ]
        )
        == 0
    )
    log = load_log(tmp_path / "p.npz")
    assert len(log) == 120
    # The servos follow the IK's joint targets closely.
    err = np.abs(log.arrays["q_plant"][:, :7] - log.arrays["q"][:, :7]).max()
    assert err < tolerance


def test_record_writes_a_video(tmp_path):
    video = tmp_path / "clip.mp4"
    r = run_cli(
        "--script",
        "circle",
        "--duration",
        "0.5",
        "--record",
        str(video),
        "--log",
        str(tmp_path / "r"),
        "--plot",
        str(tmp_path / "r.png"),
        env={**os.environ, "MUJOCO_GL": "egl"},
    )
    assert r.returncode == 0, r.stderr
    assert video.stat().st_size > 5_000
    assert "recording clip.mp4" in r.stderr  # the progress bar


@pytest.mark.parametrize(
    "args",
    [
        ["--rate", "0"],
        ["--rate", "nan"],
        ["--damping", "-1"],
        ["--controller", "ik"],
        ["--solver", "nosuch"],
        ["--duration", "-3"],
        ["--sim", "fast"],
        ["--record", "clip.avi"],
        ["--web", "--port", "70000"],
        ["--web", "--port", "http"],
        ["--web", "--bind", "my-laptop"],
    ],
)
def test_invalid_cli_values_exit_2(args):
    with pytest.raises(SystemExit) as exc:
        main(args)
    assert exc.value.code == 2


def test_unknown_script_and_bad_log_are_one_line_errors(tmp_path):
    r = run_cli("--script", "dance")
    assert r.returncode == 1 and "unknown script 'dance'" in r.stderr
    assert "Traceback" not in r.stderr
    bad = tmp_path / "bad.npz"
    bad.write_bytes(b"garbage")
    r = run_cli("--script", str(bad))
    assert r.returncode == 1 and "not an .npz archive" in r.stderr
    assert "pickle" not in r.stderr  # numpy's guess at a text file, not ours
    assert len(r.stderr.strip().splitlines()) == 1
    bad.write_bytes(b"PK\x03\x04 a zip header, then nothing")
    r = run_cli("--script", str(bad))
    assert r.returncode == 1 and "not a readable session log (truncated" in r.stderr
    assert len(r.stderr.strip().splitlines()) == 1


def test_a_figure_format_matplotlib_lacks_is_refused_before_the_session(tmp_path):
    log = tmp_path / "s.npz"
    r = run_cli("--script", "circle", "--plot", str(tmp_path / "c.xyz"), "--log", str(log))
    assert r.returncode == 2 and "cannot write the figure as .xyz" in r.stderr
    assert len(r.stderr.strip().splitlines()) == 1
    assert not log.exists()  # refused before the session, not lost at its end


def test_a_scene_on_an_arm_without_a_gripper_is_a_one_line_error():
    r = run_cli("--robot", "iiwa14", "--scene", "pick_cube", "--sim", "physics", "--script", "pick")
    assert r.returncode == 1 and "needs a robot with a gripper (panda, " in r.stderr
    assert "not the KUKA LBR iiwa 14" in r.stderr and len(r.stderr.strip().splitlines()) == 1


def test_host_without_the_franky_plant_is_a_one_line_error():
    r = run_cli("--web", "--host", "0.0.0.0", "--duration", "1")
    assert r.returncode == 1 and "--host is the robot's address" in r.stderr
    assert "--bind" in r.stderr and len(r.stderr.strip().splitlines()) == 1


@pytest.mark.parametrize(
    "flags, says",
    [
        (("--web", "--script", "day3"), "--web is a command source, so is --script"),
        (("--device", "gamepad", "--script", "day3"), "--device is a command source"),
        (("--web", "--device", "spacemouse"), "drop --device"),
    ],
)
def test_two_command_sources_are_a_one_line_error(flags, says):
    r = run_cli(*flags)
    assert r.returncode == 1 and says in r.stderr
    assert len(r.stderr.strip().splitlines()) == 1


def test_no_display_says_what_to_do():
    env = {k: v for k, v in os.environ.items() if k not in ("DISPLAY", "WAYLAND_DISPLAY")}
    r = run_cli(env=env)
    assert r.returncode == 1
    assert "no display" in r.stderr and "--script day3" in r.stderr
    assert "Traceback" not in r.stderr


def test_missing_model_is_a_one_line_error(tmp_path):
    r = run_cli("--script", "circle", env={**os.environ, "MENAGERIE_ROOT": str(tmp_path)})
    assert r.returncode == 1 and "MENAGERIE_ROOT" in r.stderr
    assert len(r.stderr.strip().splitlines()) == 1


def test_an_exception_in_the_loop_still_writes_log_and_figure(tmp_path):
    r = run_cli(
        "--script",
        "circle",
        "--inject-fault",
        "90",
        "--log",
        str(tmp_path / "s"),
        "--plot",
        str(tmp_path / "c.png"),
    )
    assert r.returncode == 1
    assert "injected fault" in r.stderr and "Traceback" not in r.stderr
    assert (tmp_path / "c.png").exists()
    assert len(load_log(tmp_path / "s.npz")) == 90
    assert "Max condition number reached" in r.stdout


def test_stalled_input_in_a_replayed_log_times_out(tmp_path):
    """A replay gap (fresh = 0 in the log) is a stalled input: the arm stops."""
    import json

    from controller import Status

    assert (
        main(
            [
                "--script",
                "circle",
                "--duration",
                "3",
                "--log",
                str(tmp_path / "a"),
                "--plot",
                str(tmp_path / "a.png"),
            ]
        )
        == 0
    )
    with np.load(tmp_path / "a.npz", allow_pickle=False) as npz:
        data = {k: npz[k] for k in npz.files}
    data["fresh"][100:160] = 0.0
    np.savez(tmp_path / "gap.npz", **data)
    assert json.loads(str(data["meta"]))["robot"] == "panda"
    assert (
        main(
            [
                "--script",
                str(tmp_path / "gap.npz"),
                "--log",
                str(tmp_path / "b"),
                "--plot",
                str(tmp_path / "b.png"),
            ]
        )
        == 0
    )
    status = load_log(tmp_path / "b.npz").arrays["status"]
    assert Status.COMMAND_TIMEOUT.value in status[107:160]
    assert Status.COMMAND_TIMEOUT.value not in status[:100]


def test_the_loop_runs_with_the_setup_out_of_the_collectors_sweeps(tmp_path, monkeypatch):
    """The session exists before the loop: a full collection over the setup's objects
    (27 ms in a soak, two 60 Hz ticks) must not run inside it, so the loop starts with
    them frozen out of the collector; after the session they are collectable again."""
    seen = {}
    real = app.run_scripted

    def spy(session, *args):
        swept = gc.get_objects()  # the frozen are not among them
        seen["session swept"] = any(o is session for o in swept)
        seen["model data swept"] = any(o is session.plant for o in swept)
        return real(session, *args)

    monkeypatch.setattr(app, "run_scripted", spy)
    gc.unfreeze()
    code = main(
        ["--script", "circle", "--log", str(tmp_path / "s"), "--plot", str(tmp_path / "c.png")]
    )
    assert code == 0
    assert seen == {"session swept": False, "model data swept": False}
    assert gc.get_freeze_count() == 0


def test_a_dynamics_factor_above_one_is_refused_not_capped():
    r = run_cli("--script", "day3", "--dynamics-factor", "1.5")
    assert r.returncode == 2
    assert r.stderr.strip().splitlines()[-1].endswith("must be a fraction in (0, 1], got '1.5'")


def test_replaying_a_scene_log_without_the_scene_says_so(tmp_path):
    log = tmp_path / "pick"
    r = run_cli("--scene", "pick_cube", "--sim", "physics", "--script", "pick", "--episodes", "1",
                "--log", log, "--plot", tmp_path / "p.png")  # fmt: skip
    assert r.returncode == 0, r.stderr
    r = run_cli("--script", f"{log}.npz", "--duration", "0.5", "--log", tmp_path / "replay",
                "--plot", tmp_path / "r.png")  # fmt: skip
    assert r.returncode == 0
    assert "was recorded in --scene pick_cube; replaying its commands without it" in r.stderr
    r = run_cli("--script", f"{tmp_path / 'replay'}.npz", "--duration", "0.2",
                "--log", tmp_path / "again", "--plot", tmp_path / "a.png")  # fmt: skip
    assert r.returncode == 0 and "note" not in r.stderr  # recorded and replayed without one


def test_a_session_run_in_process_gives_the_callers_sigterm_handler_back(tmp_path):
    """``main`` makes SIGTERM raise for the session only: after it returns (at the end,
    or on bad input) the process's own handler is back, not one that raises.
    """
    previous = signal.getsignal(signal.SIGTERM)

    def handler(signum, frame):
        pass

    signal.signal(signal.SIGTERM, handler)
    try:
        out = ["--log", str(tmp_path / "s"), "--plot", str(tmp_path / "s.png")]
        assert main(["--script", "stretch", "--duration", "0.2", *out]) == 0
        assert signal.getsignal(signal.SIGTERM) is handler
        assert main(["--script", "dance", *out]) == 1  # an error raised inside the session
        assert signal.getsignal(signal.SIGTERM) is handler
        assert main(["--script", "stretch", "--plot", str(tmp_path / "c.xyz")]) == 2
        assert signal.getsignal(signal.SIGTERM) is handler
    finally:
        signal.signal(signal.SIGTERM, previous)
