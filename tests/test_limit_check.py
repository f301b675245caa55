"""The FR3 limit checker, on trajectories that do and do not violate Franka's limits."""

import numpy as np
import pytest

from controller import load_robot
from tasks.acceleration_limit import profile_velocity_bounds
from teleop.limit_check import check_trajectory

RATE = 1000.0


@pytest.fixture(scope="module")
def fr3():
    return load_robot("fr3")


def smooth_stream(fr3, amplitude=0.3, seconds=2.0):
    """A slow sine on every joint around home: well inside every limit."""
    t = np.arange(0, seconds, 1 / RATE)
    w = 2 * np.pi * 0.5
    q = fr3.q_home[fr3.qpos_idx] + amplitude * np.sin(w * t)[:, None] * np.ones(7)
    dq = amplitude * w * np.cos(w * t)[:, None] * np.ones(7)
    return t, q, dq


def test_a_smooth_stream_passes(fr3):
    report = check_trajectory(fr3, *smooth_stream(fr3))
    assert report.ok, report.lines()
    assert report.acceleration_ratio == pytest.approx(0.3 * np.pi**2 / 10, rel=0.02)


def test_position_violation_is_caught(fr3):
    t, q, dq = smooth_stream(fr3)
    q[500, 3] = fr3.q_max[3] + 0.01  # joint 4 past -0.1518
    report = check_trajectory(fr3, t, q, dq)
    assert not report.ok and report.position_margin == pytest.approx(-0.01)


def test_position_dependent_velocity_violation_is_caught(fr3):
    """Fast toward the limit while close to it: inside v_max, outside the profile."""
    t, q, dq = smooth_stream(fr3, amplitude=0.0)
    q[:, 0] = 2.70  # 0.04 rad below joint 1's limit
    dq[:, 0] = 0.5  # v_max is 2.62, but here the profile allows about 0.49
    p = fr3.spec.velocity_profile
    _, hi = profile_velocity_bounds(
        np.array([2.70]), np.array([2.62]), np.array([p.dq_offset[0]]), np.array([p.ddq_dec[0]]),
        np.array([p.q_low[0]]), np.array([p.q_up[0]]),
    )  # fmt: skip
    assert hi[0] < 0.5 < 2.62
    report = check_trajectory(fr3, t, q, dq)
    assert not report.ok and report.velocity_margin == pytest.approx(hi[0] - 0.5)


def test_acceleration_and_jerk_violations_are_caught(fr3):
    t, q, dq = smooth_stream(fr3, amplitude=0.0)
    dq[1000:, 5] = 1.0  # a 1 rad/s velocity step in one sample
    report = check_trajectory(fr3, t, q, dq)
    assert not report.ok and report.acceleration_ratio > 1.0 and report.jerk_ratio > 1.0


def test_no_derivative_is_taken_across_samples_without_a_command(fr3):
    """An aborted motion (the command vanishes at speed; the robot stops itself) and the
    next motion from rest: each checked on its own. The same jump inside one motion is a
    violation."""
    t, q, dq = smooth_stream(fr3)
    gap = slice(400, 450)  # the robot's own stop: no command
    jumped = dq.copy()
    jumped[gap] = 0.0
    assert not check_trajectory(fr3, t, q, jumped, window=0.001).ok
    dq[gap] = np.nan
    report = check_trajectory(fr3, t, q, dq, window=0.001)
    assert report.ok, report.lines()
    assert report.acceleration_ratio == pytest.approx(0.3 * np.pi**2 / 10, rel=0.02)
