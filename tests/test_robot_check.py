"""``python -m teleop.robot_check``'s command line (the check itself: test_franky_plant)."""

import socket
import subprocess
import sys

import pytest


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
