"""The franky plant against a real franky-sim server on loopback (the real franky client)."""

import os
import signal
import subprocess
import sys
import time

import numpy as np
import pytest

from controller import load_robot
from teleop.limit_check import check_trajectory
from teleop.robot_check import SETTLE_TICKS, FrankySim, judged_packets, run_check
from teleop.session_log import load_log

from .test_app import run_cli


def test_dls_on_a_real_arm_is_refused_without_the_flag(tmp_path):
    r = run_cli("--robot", "fr3", "--plant", "franky", "--host", "127.0.0.1", "--controller",
                "dls", "--script", "circle", "--log", str(tmp_path / "x"))  # fmt: skip
    assert r.returncode != 0 and "--allow-dls-on-robot" in r.stderr
    assert len(r.stderr.strip().splitlines()) == 1 and not (tmp_path / "x.npz").exists()


def test_franky_plant_needs_a_franka(tmp_path):
    r = run_cli("--plant", "franky", "--host", "127.0.0.1", "--script", "circle")
    assert r.returncode == 2 and "use --robot fr3" in r.stderr


def test_unreachable_host_is_one_line_within_seconds(tmp_path):
    t0 = time.monotonic()
    r = run_cli("--robot", "fr3", "--plant", "franky", "--host", "127.0.0.254", "--script",
                "circle", "--log", str(tmp_path / "x"))  # fmt: skip
    assert r.returncode == 2 and time.monotonic() - t0 < 15
    assert r.stderr.startswith("teleop: error: cannot reach the robot at 127.0.0.254:1337")
    assert len(r.stderr.strip().splitlines()) == 1 and "Traceback" not in r.stderr


@pytest.fixture(scope="module")
def circle_check(tmp_path_factory):
    out = tmp_path_factory.mktemp("check")
    return run_check(host="127.0.0.11", script="circle", out=out, tracking_threshold=0.05), out


def test_qp_session_on_franky_sim_tracks_and_stays_in_the_limits(circle_check):
    result, out = circle_check
    assert result.exit_code == 0 and result.end_reason == "script end"
    # In lockstep every tick of a motion waits for franky's packet, however slow the host
    # (in real time 9-15 % of the ticks came late on a host 2.5-3x slower than usual).
    assert result.late_share < 0.005, result.late_packets
    # franky's 1 kHz command (what a robot checks) inside every limit, and what franky-sim's
    # arm did, sampled at its 1 kHz loop: inside the position limits and the
    # position-dependent velocity limits.
    assert result.limits.rate_hz >= 250 and result.limits.ok, result.limits.lines()
    assert result.measured.position_margin > 0 and result.measured.velocity_margin > 0
    # Measured alone: RMS 0.8 mm, max 3.4 mm; on a loaded 2-core machine franky-sim runs
    # slower than real time and the arm lags more (RMS 6 mm, max 9 mm seen).
    assert result.tracking_max_mm < 25.0 and result.tracking_rms_mm < 10.0
    assert 0 < result.latency_ms < 50
    # What we sent: every 60 Hz command inside Franka's limits (the stream a robot checks).
    fr3 = load_robot("fr3")
    log = load_log(out / "check.npz")
    sent = check_trajectory(fr3, log.arrays["t"], log.arrays["q"][:, :7],
                            log.arrays["qdot"][:, :7], window=1 / 60)  # fmt: skip
    assert sent.ok, sent.lines()


def test_the_full_robot_check_runs_without_a_fault(tmp_path):
    """Circle, the stretch into the singularity, joint 7 into its limit, a stalled input,
    at the app's 0.05 rad tracking threshold: no reflex, no tracking fault; franky's 1 kHz
    command inside every FR3 limit (position, position-dependent velocity, acceleration,
    jerk) and the arm inside the position and velocity limits. The arm's own acceleration
    is franky-sim's servo's (joint 7's chatters at its 12 Nm torque limit): reported, not
    asserted."""
    result = run_check(host="127.0.0.15", out=tmp_path)
    assert result.exit_code == 0 and result.end_reason == "script end", result.end_reason
    assert result.late_share < 0.005, result.late_packets  # lockstep: no slips
    assert result.ok and result.limits.ok, result.limits.lines()
    # Measured here: command at 0.80 a_max (franky's factor), also on every packet, and
    # 0.61-0.69 j_max; margins +0.36-0.38 rad and +0.31-0.33 rad/s, also on a host 3x
    # slower than usual, where the simulator ran at a third of real time.
    assert result.limits.acceleration_ratio < 0.9 and result.limits.jerk_ratio < 0.9
    assert result.every_packet_acceleration_ratio < 0.9
    assert result.measured.position_margin > 0.05 and result.measured.velocity_margin > 0.05
    # Measured alone: RMS 0.65-0.85 mm, max 4.2-5.9 mm (before the feedback compared the
    # reading with the newest reference: 6.9 mm, max 68 mm, and a fault at 0.05 rad).
    assert result.tracking_rms_mm < 3.0 and result.tracking_max_mm < 20.0


def wait_for_motion(sim, timeout=30.0):
    """Until franky-sim's arm moves (the app takes a while to start on a loaded machine)."""
    t_end = time.monotonic() + timeout
    while time.monotonic() < t_end:
        _, _, _, dq = sim.recording.arrays()
        # Joints 1-6: joint 7 rings at about +-0.08 rad/s in franky-sim's idle hold.
        if len(dq) and np.abs(dq[-20:, :6]).max() > 0.05:
            return
        time.sleep(0.05)
    raise AssertionError("the arm never moved")


def start_circle(host, tmp_path):
    """The app flying the circle on franky-sim at ``host``, in its own process."""
    return subprocess.Popen(
        [sys.executable, "-m", "teleop", "--robot", "fr3", "--plant", "franky", "--host", host,
         "--no-realtime", "--script", "circle", "--log", str(tmp_path / "s"),
         "--plot", str(tmp_path / "s.png")],
        stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
    )  # fmt: skip


def test_connection_lost_mid_session_stops_with_outputs(tmp_path):
    with FrankySim("127.0.0.12") as sim:
        time.sleep(0.2)
        proc = start_circle("127.0.0.12", tmp_path)
        wait_for_motion(sim)
        sim.stop()
        _, err = proc.communicate(timeout=60)
    assert proc.returncode not in (0, None), err
    assert (tmp_path / "s.npz").exists() and (tmp_path / "s.png").exists()
    assert "Traceback" not in err


@pytest.mark.parametrize(
    ("host", "sig", "code"),
    [("127.0.0.13", signal.SIGTERM, 143), ("127.0.0.16", signal.SIGINT, 130)],
    ids=["sigterm", "ctrl-c"],
)
def test_a_signal_brings_the_arm_to_rest_before_exit(tmp_path, host, sig, code):
    """SIGTERM and Ctrl-C (SIGINT) mid-motion: the stop motion is joined, then exit."""
    with FrankySim(host) as sim:
        time.sleep(0.2)
        proc = start_circle(host, tmp_path)
        wait_for_motion(sim)  # in the circle: the arm is moving
        time.sleep(0.3)
        proc.send_signal(sig)
        out, err = proc.communicate(timeout=60)
        exited = time.monotonic()
        wall, _, _, dq = sim.recording.arrays()
    assert proc.returncode == code, (out, err)
    before_exit = dq[wall <= exited][-50:]
    # At rest when the process exited (joint 7 rings at about +-0.08 rad/s in franky-sim's
    # own idle hold, with or without a client: the simulator's, not a command).
    assert np.abs(before_exit[:, :6]).max() < 1e-2
    assert np.abs(dq).max() > 0.05  # and it had been moving
    assert os.path.exists(tmp_path / "s.npz")


def test_plain_dls_unfiltered_is_refused_or_breaks_the_limits(tmp_path):
    """The same kind of session through plain DLS, filter off: what the QP prevents."""
    result = run_check(
        host="127.0.0.14",
        script="stretch",
        out=tmp_path,
        tracking_threshold=0.3,
        extra_args=("--controller", "dls", "--allow-dls-on-robot", "--unsafe-no-limit-filter"),
    )
    refused = result.exit_code == 3 and "refused" in result.end_reason
    assert refused or not result.limits.ok, (result.end_reason, result.limits.lines())
    # The arm leaves the envelope: measured 26x a_max and past the velocity profile.
    assert not result.measured.ok and not result.ok


def test_a_late_packet_is_not_read_as_a_jump_in_the_command():
    """franky-sim repeats the last packet on a tick whose packet came late, and the
    packets right after it carry the slip. A ramp at 0.9 a_max with one late packet and a
    catch-up jump after it reads 1.35 a_max per tick and more with the jump; judged on the
    packets clear of the slip, 0.9. A jump anywhere else is still seen."""
    fr3 = load_robot("fr3")
    a = 0.9 * fr3.a_max
    t = np.arange(200) * 0.001
    dq_d = np.outer(t, a)
    fresh = np.ones(len(t), dtype=bool)
    dq_d[100] = dq_d[99]  # tick 100 repeated tick 99's packet
    fresh[100] = False
    dq_d[102] += 0.3 * fr3.a_max * 0.001  # the catch-up: a step in the change
    q = np.tile(fr3.q_home[:7], (len(t), 1))
    per_tick = check_trajectory(fr3, t, q, dq_d, window=0.001)
    judged = judged_packets(dq_d, fresh)
    assert not judged[100 : 101 + SETTLE_TICKS].any() and judged[101 + SETTLE_TICKS :].all()
    clear = check_trajectory(fr3, t[judged], q[judged], dq_d[judged], window=0.001)
    assert per_tick.acceleration_ratio > 1.0
    assert clear.acceleration_ratio == pytest.approx(0.9, abs=1e-9)
    dq_d[150:] += 0.5 * fr3.a_max * 0.001  # a real jump, clear of any late packet
    judged = judged_packets(dq_d, fresh)
    jump = check_trajectory(fr3, t[judged], q[judged], dq_d[judged], window=0.001)
    assert jump.acceleration_ratio > 1.0
