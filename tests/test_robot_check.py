"""``python -m teleop.robot_check``'s command line (the check itself: test_franky_plant)."""

import json
import select
import socket
import subprocess
import sys
import time

import numpy as np
import pytest

from controller import TeleopIKError
from teleop import robot_check
from teleop.limit_check import LimitReport
from teleop.robot_check import MAX_LATE_SHARE, CheckResult, FrankySim, verdict


def run_check_cli(*args):
    return subprocess.run(
        [sys.executable, "-m", "teleop.robot_check", *args],
        capture_output=True,
        text=True,
        timeout=120,
    )


@pytest.mark.parametrize("host", ["10.0.0.1", "nonexistent.invalid", "0.0.0.0"])
def test_a_host_off_loopback_is_a_one_line_error(host):
    r = run_check_cli("--host", host)
    assert r.returncode == 2
    assert (
        r.stderr.strip()
        .splitlines()[-1]
        .endswith("(a real arm: python -m teleop --plant franky --host ADDRESS)")
    )
    assert "Traceback" not in r.stderr


def test_a_taken_port_is_a_one_line_error():
    with socket.socket() as taken:  # franky's port on a loopback address of its own
        taken.bind(("127.0.0.3", 1337))
        taken.listen()
        r = run_check_cli("--host", "127.0.0.3")
    assert r.returncode == 2
    assert r.stderr.startswith("robot_check: error: cannot serve franky-sim at 127.0.0.3")
    assert len(r.stderr.strip().splitlines()) == 1


def limit_report(acceleration_ratio=0.8, position_margin=0.3):
    return LimitReport(
        samples=10_000,
        rate_hz=1000.0,
        position_margin=position_margin,
        velocity_margin=0.3,
        acceleration_ratio=acceleration_ratio,
        jerk_ratio=0.6,
    )


def check_result(late_packets, exit_code=0, limits=None, measured=None):
    return CheckResult(
        exit_code=exit_code,
        end_reason="script end",
        limits=limits or limit_report(),
        measured=measured or limit_report(),
        tracking_rms_mm=0.7,
        tracking_max_mm=4.0,
        latency_ms=3.0,
        ticks=600,
        late_packets=late_packets,
    )


@pytest.mark.parametrize(
    ("result", "word", "code"),
    [
        (check_result(late_packets=1500), "PASS", 0),  # a pass is a pass, however slow
        (check_result(late_packets=100, limits=limit_report(1.2)), "FAIL", 1),
        (check_result(late_packets=1500, limits=limit_report(1.2)), "NO VERDICT", 3),
        (check_result(late_packets=1500, exit_code=3, limits=limit_report(1.2)), "FAIL", 1),
        (
            check_result(1500, limits=limit_report(1.2), measured=limit_report(0.8, -0.01)),
            "FAIL",
            1,
        ),
    ],
    ids=["pass-slow", "fail-judged", "slow-host", "session-failed", "arm-out-of-limits"],
)
def test_a_host_that_missed_ticks_gets_no_verdict_on_the_commands_limits(result, word, code):
    line, exit_code = verdict(result)
    assert line.startswith(word) and exit_code == code
    assert result.judgeable == (result.late_share <= MAX_LATE_SHARE)
    if code == 3:
        assert "15% of the simulator's ticks" in line and "without --realtime" in line


def test_a_franky_sim_whose_udp_socket_cannot_be_reached_is_refused(monkeypatch):
    """The real franky-sim with its UDP socket renamed away: a one-line error, the server
    shut down (its port is free for the next one)."""
    monkeypatch.setattr(robot_check, "_UDP_STATE", ("_no_such_socket",))
    for lockstep in (True, False):
        with pytest.raises(TeleopIKError, match="neither bind them to 127.0.0.18.*1.0.4"):
            with FrankySim("127.0.0.18", lockstep=lockstep):
                pass
    monkeypatch.undo()
    with FrankySim("127.0.0.18", lockstep=True) as sim:
        time.sleep(0.05)
    assert len(sim.recording.arrays()[0]) > 0


def test_a_franky_sim_whose_hand_server_is_elsewhere_is_refused(monkeypatch):
    """The arm's hand server (franky's Gripper, its own UDP socket) not where the check
    looks for it: refused before anything serves franky."""
    monkeypatch.setattr(robot_check, "_GRIPPER_SERVER", "_no_hand_server")
    with pytest.raises(TeleopIKError, match="neither bind them to 127.0.0.18"):
        with FrankySim("127.0.0.18"):
            pass


FRANKY_CLIENT = """
import json, sys
import franky
host = sys.argv[1]
robot = franky.Robot(host, realtime_config=franky.RealtimeConfig.Ignore)
gripper = franky.Gripper(host)
q0 = list(robot.current_joint_state.position)
robot.relative_dynamics_factor = 0.1
robot.move(franky.JointMotion(q0[:6] + [q0[6] + 0.1]))
q1 = list(robot.current_joint_state.position)
print(json.dumps({"q0": q0, "q1": q1, "width": gripper.width}), flush=True)
sys.stdin.read()  # connected until the test has looked at the sockets
"""
"""franky moving joint 7 and reading the hand, in a process of its own: libfranka makes
the thread that runs a motion SCHED_FIFO 99 where it can (as root), and every process
started from that thread after it would inherit that (a software-WebGL browser spinning
at FIFO 99 starved a whole CI run)."""


def test_franky_s_udp_sockets_are_on_the_loopback_host_while_it_flies():
    """franky-sim opens them for every interface; the check's arm and hand sockets are on
    its host, and franky reads the state and moves the arm through them."""
    host = "127.0.0.19"
    with FrankySim(host) as sim:
        client = subprocess.Popen(
            [sys.executable, "-c", FRANKY_CLIENT, host],
            stdin=subprocess.PIPE,
            stdout=subprocess.PIPE,
            stderr=subprocess.PIPE,
            text=True,
        )
        try:
            ready, _, _ = select.select([client.stdout], [], [], 60.0)
            line = client.stdout.readline() if ready else ""
            assert line, client.stderr.read() if client.poll() is not None else "no reply"
            (arm,) = sim._server.robot_servers
            hand = getattr(arm, robot_check._GRIPPER_SERVER)
            addresses = [getattr(s, robot_check._UDP_SOCKET).getsockname() for s in (arm, hand)]
        finally:
            client.stdin.close()
            client.wait(timeout=30)
    assert all(address == host and port > 0 for address, port in addresses), addresses
    moved = json.loads(line)
    q0, q1 = np.array(moved["q0"]), np.array(moved["q1"])
    # Joint 7 0.1 rad on (franky-sim's servo leaves it 0.013 short: measured), the rest held.
    assert 0.07 < q1[6] - q0[6] < 0.12 and np.abs(q1[:6] - q0[:6]).max() < 0.01
    assert 0.0 <= moved["width"] <= 0.08  # the hand's state came through its socket
