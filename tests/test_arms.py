"""UR5e (6-DoF) and SO-ARM100 (5-DoF): registry data, tracking, and constraints at their
singularities (the QP keeps every limit; plain DLS does not)."""

import math

import numpy as np
import pytest

from controller import DLSController, QPController, Status, load_robot
from controller.kinematics import jacobian_metrics
from controller.registry import ROBOTS
from teleop.hud import hud_lines
from teleop.session import SessionState

from .test_singularities import push_and_circle

DT = 1 / 60

# Arm configurations measured singular (cond([jacp; jacr]) asserted in the tests).
SINGULAR = {
    "ur5e": {
        # wrist 2 = 0: wrist 1 and wrist 3 axes parallel.
        "wrist": (-math.pi / 2, -math.pi / 2, math.pi / 2, -math.pi / 2, 0.0, 0.0),
        "near_wrist": (-math.pi / 2, -math.pi / 2, math.pi / 2, -math.pi / 2, -0.01, 0.0),
        # elbow = 0: the arm stretched straight up.
        "elbow": (-math.pi / 2, -math.pi / 2, 0.0, -math.pi / 2, -math.pi / 2, 0.0),
        "near_elbow": (-math.pi / 2, -math.pi / 2, 0.01, -math.pi / 2, -math.pi / 2, 0.0),
        # The wrist centre on the base axis (found by minimising sigma_min).
        "shoulder": (-math.pi / 2, -2.8513354, 2.2555139, -math.pi / 2, -math.pi / 2, 0.0),
        "near_shoulder": (-math.pi / 2, -2.8563, 2.2555139, -math.pi / 2, -math.pi / 2, 0.0),
    },
    "so_arm100": {
        # Stretched: the elbow at 0.2823 rad lines up the links (an offset in the model).
        "stretched": (0.0, -1.57, 0.28230856, 0.5, -1.5708),
        "near_stretched": (0.0, -1.57, 0.2923, 0.5, -1.5708),
        # Wrist pitched back, the TCP on the base axis: base rotation only spins it.
        "wrist_pitch": (0.0, -2.86345428, 1.87592698, -0.58327592, -1.5708),
    },
}
CASES = [(robot, name) for robot, starts in SINGULAR.items() for name in starts]


def run(ctrl, robot, start):
    q = robot.q_home.copy()
    q[robot.qpos_idx] = start
    ctrl.reset(q)
    jac = ctrl.tcp_jacobian()
    metrics = jacobian_metrics(jac)
    worst = {"position": 0.0, "velocity": 0.0, "acceleration": 0.0}
    qdot_prev = np.zeros(robot.n_arm)
    finite = True
    for twist in push_and_circle():
        r = ctrl.step(twist, DT)
        qdot = r.qdot[robot.dof_idx]
        worst["position"] = max(worst["position"], -r.limit_margin)
        worst["velocity"] = max(worst["velocity"], r.vel_ratio)
        worst["acceleration"] = max(
            worst["acceleration"], float(np.max(np.abs(qdot - qdot_prev) / (robot.a_max * DT)))
        )
        qdot_prev = qdot
        finite &= bool(np.all(np.isfinite(r.q)) and np.all(np.isfinite(r.qdot)))
    return metrics, worst, finite


@pytest.mark.parametrize(("robot_name", "start"), CASES)
@pytest.mark.parametrize("solver", ["daqp", "osqp"])
def test_qp_keeps_every_limit_at_the_singularities(robot_name, start, solver):
    robot = load_robot(robot_name)
    ctrl = QPController(robot, solver=solver)
    metrics, worst, finite = run(ctrl, robot, SINGULAR[robot_name][start])
    assert metrics.cond >= 500 or metrics.sigma_min < 1e-3, f"not singular: {metrics}"
    assert finite
    assert worst["position"] <= 1e-6, f"position limit violated by {worst['position']:.2e} rad"
    assert worst["velocity"] <= 1.0 + 1e-6, f"{worst['velocity']:.3f} x v_max"
    assert worst["acceleration"] <= 1.0 + 1e-6, f"{worst['acceleration']:.3f} x a_max"
    assert ctrl.acceleration_relaxations == 0


# What plain DLS breaks on each stream (measured; the QP keeps all three).
DLS_BREAKS = {
    "wrist": ("velocity", "acceleration"),  # 1.86 x v_max, 73 x a_max
    "near_wrist": ("velocity", "acceleration"),
    "elbow": ("acceleration",),  # 3.4 x a_max
    "near_elbow": ("acceleration",),
    "shoulder": ("acceleration",),  # 1.9 x a_max
    "near_shoulder": ("acceleration",),
    "stretched": ("position",),  # 0.94 rad past a joint limit
    "near_stretched": ("position",),
    "wrist_pitch": ("acceleration",),  # 1.3 x a_max
}


@pytest.mark.parametrize(("robot_name", "start"), CASES)
def test_plain_dls_breaks_limits_on_the_same_streams(robot_name, start):
    robot = load_robot(robot_name)
    metrics, worst, _ = run(DLSController(robot), robot, SINGULAR[robot_name][start])
    assert metrics.cond >= 500 or metrics.sigma_min < 1e-3
    excess = {"position": worst["position"] > 1e-3}
    excess["velocity"] = worst["velocity"] > 1.2
    excess["acceleration"] = worst["acceleration"] > 1.2
    broken = tuple(k for k in ("position", "velocity", "acceleration") if excess[k])
    assert broken == DLS_BREAKS[start], worst


@pytest.mark.parametrize("name", ["ur5e", "so_arm100"])
def test_registry_entries_have_sourced_limits(name):
    spec = ROBOTS[name]
    robot = load_robot(name)
    assert len(spec.v_max) == len(spec.a_max) == spec.n_arm == robot.n_arm
    assert np.all(robot.v_max > 0) and np.all(robot.a_max > 0)
    assert len(spec.limits_source) > 80  # says where the numbers come from
    assert robot.tcp_site_id >= 0 and spec.collision_groups
    home_margin = robot.arm_limit_margin(robot.q_home).min()
    assert home_margin > 0.2
    ctrl = QPController(robot)
    ctrl.reset(robot.q_home)
    assert jacobian_metrics(ctrl.tcp_jacobian()).cond < spec.singularity.lower  # home is free
    assert len(ctrl.collision_limits) == 2


def test_ur5e_and_so_arm100_numbers():
    ur = load_robot("ur5e")
    np.testing.assert_allclose(np.rad2deg(ur.v_max), 180.0)  # UR5e datasheet
    so = load_robot("so_arm100")
    np.testing.assert_allclose(so.v_max, 2 * np.pi * 42 / 60)  # STS3215 at 6 V
    assert so.gripper_actuator_id is not None and len(so.gripper_qpos_idx) == 1


def test_ur5e_posture_task_is_off_and_translations_track(ur5e):
    ctrl = QPController(ur5e)
    assert ctrl.params.posture_cost == 0.0  # no null space for it to live in
    for direction in ([0, 1, 0], [0, 0, 1], [-1, 0, 0]):
        ctrl.reset(ur5e.q_home)
        twist = np.r_[0.15 * np.array(direction, float), 0, 0, 0]
        for _ in range(30):  # the 0.5 m/s^2 command ramp reaches 0.15 m/s in 0.3 s
            ctrl.step(twist, DT)
        p0 = ctrl.T_world_tcp.translation()
        for _ in range(60):
            r = ctrl.step(twist, DT)
            assert r.status is Status.TRACKING
        achieved = np.linalg.norm(ctrl.T_world_tcp.translation() - p0) / (60 * DT)
        assert abs(achieved - 0.15) / 0.15 < 0.02, f"{direction}: {achieved:.4f} m/s"


def test_ur5e_holds_position_while_rotating_and_orientation_while_translating(ur5e):
    ctrl = QPController(ur5e)
    ctrl.reset(ur5e.q_home)
    p0 = ctrl.T_world_tcp.translation()
    drift = 0.0
    for k in range(300):
        w = 0.3 * np.array([np.cos(k / 60), np.sin(k / 60), 0.5])
        ctrl.step(np.r_[0, 0, 0, w], DT)
        drift = max(drift, np.linalg.norm(ctrl.T_world_tcp.translation() - p0))
    assert drift < 2e-3, f"position drift {drift * 1e3:.2f} mm"
    ctrl.reset(ur5e.q_home)
    R0 = ctrl.T_world_tcp.rotation()
    turn = 0.0
    for k in range(300):
        v = 0.1 * np.array([0.0, np.cos(k * DT * 2), np.sin(k * DT * 2)])
        ctrl.step(np.r_[v, 0, 0, 0], DT)
        turn = max(turn, np.linalg.norm((ctrl.T_world_tcp.rotation() @ R0.inverse()).log()))
    assert np.rad2deg(turn) < 0.5


def test_so_arm100_tracks_translations(so_arm100):
    ctrl = QPController(so_arm100)
    for direction in ([1, 0, 0], [0, 0, 1], [0, -1, 0]):
        ctrl.reset(so_arm100.q_home)
        twist = np.r_[0.05 * np.array(direction, float), 0, 0, 0]
        for _ in range(20):
            ctrl.step(twist, DT)
        p0 = ctrl.T_world_tcp.translation()
        for _ in range(60):
            ctrl.step(twist, DT)
        moved = ctrl.T_world_tcp.translation() - p0
        achieved = moved @ np.array(direction, float) / (60 * DT)
        assert abs(achieved - 0.05) / 0.05 < 0.03, f"{direction}: {achieved:.4f} m/s"
        off_axis = np.linalg.norm(moved - (moved @ direction) * np.array(direction))
        assert off_axis < 1e-3


def test_so_arm100_unreachable_rotation_neither_winds_up_nor_drifts(so_arm100):
    """Command 5 s of rotation about the axis the arm cannot turn about (and a mix)."""
    ctrl = QPController(so_arm100)
    ctrl.reset(so_arm100.q_home)
    first = ctrl.step(np.zeros(6), DT)
    (u,) = first.unavailable_axes  # 5 joints: one unavailable rotation axis
    assert abs(np.linalg.norm(u) - 1) < 1e-9
    p0 = ctrl.T_world_tcp.translation()
    drift, rot_err = 0.0, 0.0
    for k in range(300):
        w = 0.5 * u if k < 150 else 0.5 * (u + np.array([0.0, 0.0, 0.3]))
        r = ctrl.step(np.r_[0, 0, 0, w], DT)
        assert r.status is not Status.QP_FAILED
        drift = max(drift, np.linalg.norm(ctrl.T_world_tcp.translation() - p0))
        rot_err = max(rot_err, r.rot_error)
        assert abs(r.twist_applied[3:] @ r.unavailable_axes[0]) < 1e-9  # projected out
    assert drift < 2e-3, f"position drift {drift * 1e3:.2f} mm"
    assert rot_err < 0.02, f"orientation backlog {rot_err:.3f} rad (wind-up)"
    labels, values = hud_lines(SessionState(active="qp"), r, "daqp")
    assert "unavailable" in labels and "rotation about" in values


def test_six_dof_arms_report_no_unavailable_axes(ur5e):
    ctrl = QPController(ur5e)
    ctrl.reset(ur5e.q_home)
    assert ctrl.step(np.zeros(6), DT).unavailable_axes.shape == (0, 3)
