"""The last guard before a real arm: the limit filter, without a robot."""

import numpy as np
import pytest

from controller import QPController, load_robot
from teleop.limit_check import check_trajectory
from teleop.plants.limit_filter import LimitFilter
from teleop.scenarios import build_scenarios

RATE = 60.0
DT = 1 / RATE


@pytest.fixture(scope="module")
def fr3():
    return load_robot("fr3")


def test_a_bang_bang_stream_comes_out_inside_every_fr3_limit(fr3):
    """+-v_max on every joint, flipping each tick (what plain DLS near a singularity is
    like): unfiltered it breaks the acceleration and jerk limits; filtered, integrated
    at the same rate, it passes Franka's position, velocity profile, acceleration and
    jerk limits."""
    filt = LimitFilter(fr3)
    filt.reset()
    q = fr3.q_home.copy()
    raw, sent, qs = [], [], []
    for k in range(240):
        command = fr3.v_max * (1.0 if (k // 3) % 2 == 0 else -1.0)
        v = filt(q, command, DT)
        q[fr3.qpos_idx] += v * DT
        raw.append(command)
        sent.append(v)
        qs.append(q[fr3.qpos_idx].copy())
    t = np.arange(len(sent)) * DT
    assert not check_trajectory(fr3, t, np.array(qs), np.array(raw), window=DT).ok
    report = check_trajectory(fr3, t, np.array(qs), np.array(sent), window=DT)
    assert report.position_margin > 0 and report.velocity_margin > 0, report.lines()
    # At the limit, to the last bits of a float: the filter uses all of a_max.
    assert report.acceleration_ratio <= 1.0 + 1e-12 and report.jerk_ratio <= 1.0
    assert report.acceleration_ratio > 0.99  # and it is the binding limit
    assert filt.clipped_steps > 0


def test_the_qp_stream_passes_unchanged(fr3):
    """On the circle nothing binds: what the QP sends is already inside the filter's
    bounds (the same AccelerationLimit), so the filter changes nothing."""
    ctrl = QPController(fr3)
    filt = LimitFilter(fr3)
    filt.reset()
    for tick in build_scenarios(RATE, fr3)["circle"]().ticks:
        q_before = ctrl.q
        r = ctrl.step(tick.twist, DT)
        v = r.qdot[fr3.dof_idx]
        np.testing.assert_array_equal(filt(q_before, v, DT), v)
    assert filt.clipped_steps == 0
