"""Constraint satisfaction near singularities: QP holds every limit, plain DLS does not."""

import numpy as np
import pytest

from controller import DLSController, QPController
from controller.kinematics import jacobian_metrics

DT = 1 / 60
POS_TOL = 1e-6  # rad
VEL_TOL = 1e-6  # relative to v_max

# Arm configurations (7 joints) measured singular on the Panda's TCP Jacobian.
SINGULAR_STARTS = {
    # Fully stretched, elbow flip angle: shoulder, elbow and wrist in line.
    "elbow_stretched": [0.0, 0.6, 0.0, -0.467, 0.0, 2.95, 0.785],
    # Elbow straight with joint 6 0.04 rad from its lower limit (-0.0175).
    "elbow_wrist_at_limit": [0.0, 0.3, 0.0, -0.467, 0.0, 0.02, 0.785],
    # Joint 4 0.002 rad from its upper limit (-0.0698), wrist folded.
    "j4_at_upper_limit": [0.607, -0.432, 2.897, -0.072, -1.571, 3.249, 2.773],
    # Joint 2 at zero (joints 1 and 3 coaxial) with the wrist aligned.
    "shoulder": [0.047, 0.0, -1.45, -0.234, -1.007, 2.398, 0.897],
}


def push_and_circle(n=60):
    """6 s: push out, roll, pitch, diagonal with yaw, sideways, back in."""
    twists = [
        [0.15, 0, 0, 0, 0, 0],
        [0, 0, 0, 0, 0.5, 0],
        [0, 0, 0, 0.5, 0, 0],
        [0.1, 0, 0.1, 0, 0, 0.5],
        [0, 0.15, 0, 0, -0.5, 0],
        [-0.15, 0, -0.1, 0, 0, 0],
    ]
    return [np.array(t, float) for t in twists for _ in range(n)]


def run(ctrl, start, robot):
    q = robot.q_home.copy()
    q[robot.qpos_idx] = start
    ctrl.reset(q)
    cond0 = jacobian_metrics(ctrl.tcp_jacobian()).cond
    worst_violation, worst_vel, finite = 0.0, 0.0, True
    for twist in push_and_circle():
        r = ctrl.step(twist, DT)
        worst_violation = max(worst_violation, -r.limit_margin)
        worst_vel = max(worst_vel, r.vel_ratio)
        finite &= bool(np.all(np.isfinite(r.q)) and np.all(np.isfinite(r.qdot)))
    return cond0, worst_violation, worst_vel, finite


@pytest.mark.parametrize("name", SINGULAR_STARTS)
@pytest.mark.parametrize("solver", ["daqp", "osqp"])
def test_qp_keeps_limits_near_singularities(panda, name, solver):
    cond0, violation, vel, finite = run(
        QPController(panda, solver=solver), SINGULAR_STARTS[name], panda
    )
    assert cond0 >= 500, f"{name} is not singular: cond(J) = {cond0:.0f}"
    assert finite
    assert violation <= POS_TOL, f"joint limit violated by {violation:.2e} rad"
    assert vel <= 1.0 + VEL_TOL, f"velocity limit exceeded: {vel:.3f} x v_max"


@pytest.mark.parametrize("name", SINGULAR_STARTS)
def test_plain_dls_breaks_limits_in_the_same_scenarios(panda, name):
    cond0, violation, vel, _ = run(DLSController(panda), SINGULAR_STARTS[name], panda)
    assert cond0 >= 500
    assert violation > 1e-3 or vel > 1.2, "the scenario does not stress the limits"


def test_starts_are_distinct(panda):
    starts = np.array(list(SINGULAR_STARTS.values()))
    d = np.linalg.norm(starts[:, None] - starts[None], axis=-1)
    assert d[np.triu_indices(len(starts), 1)].min() > 0.5
