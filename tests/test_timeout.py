"""Command timeout (MoveIt Servo's incoming_command_timeout) and a dying key listener."""

import numpy as np

from controller import DLSController, QPController, Status
from controller.base import REST_SPEED
from teleop.devices import command_from_keys
from teleop.session import Session

DT = 1 / 60


def test_stall_repeats_the_command_then_decelerates_and_resumes(panda):
    ctrl = QPController(panda)
    v = np.array([0, 0.15, 0, 0, 0, 0])
    for _ in range(60):
        ctrl.step(v, DT)
    statuses, speeds = [], []
    prev = ctrl.qdot_arm
    for _ in range(60):  # 1 s without a fresh command
        r = ctrl.step(None, DT)
        statuses.append(r.status)
        qdot = r.qdot[panda.dof_idx]
        assert np.all(np.abs(qdot - prev) <= panda.a_max * DT * (1 + 1e-6))  # within a_max
        prev = qdot
        speeds.append(np.abs(qdot).max())
    # The last command carries on for the 0.1 s timeout (6 ticks), then it times out.
    assert all(s is not Status.COMMAND_TIMEOUT for s in statuses[:6])
    assert all(s is Status.COMMAND_TIMEOUT for s in statuses[7:])
    assert speeds[-1] < 1e-9, "the arm did not come to rest"
    assert speeds[8] < speeds[5]
    r = ctrl.step(v, DT)
    assert r.status is Status.TRACKING and np.abs(r.qdot).max() > 0


def test_an_idle_arm_holds_its_pose_through_command_lapses(panda):
    """A flaky link (0.2 s lapses every 0.7 s) must not move an idle arm: the posture
    task holds the TCP off its target, and a hold that re-anchored the target there moved
    the arm on every resume (0.8 mm after one lapse, 60 mm after 100)."""
    ctrl = QPController(panda)
    for _ in range(120):
        ctrl.step(np.array([0.15, 0, 0, 0, 0, 0]), DT)
    for _ in range(240):  # released: at rest after 4 s
        ctrl.step(np.zeros(6), DT)
    p_rest = ctrl.tcp_pose_arrays()[0].copy()
    assert np.linalg.norm(ctrl.target.p - p_rest) > 5e-4  # the posture task's offset
    statuses = set()
    for _ in range(10):
        for _ in range(12):
            statuses.add(ctrl.step(None, DT).status)
        for _ in range(30):
            ctrl.step(np.zeros(6), DT)
    assert Status.COMMAND_TIMEOUT in statuses
    assert np.linalg.norm(ctrl.tcp_pose_arrays()[0] - p_rest) < 1e-6


def test_a_hold_drops_the_backlog_of_an_arm_a_limit_holds(panda):
    """At rest against the floor margin with the command's backlog inside it: a lapse
    drops the backlog as a moving arm's (the UR5e's soaks came closer when it stayed)."""
    ctrl = QPController(panda)
    for _ in range(300):  # down into the floor margin
        ctrl.step(np.array([0, 0, -0.15, 0, 0, 0]), DT)
    for _ in range(120):  # released, pressed against it
        ctrl.step(np.zeros(6), DT)
    p_tcp = ctrl.tcp_pose_arrays()[0]
    assert np.abs(ctrl.qdot_arm).max() < REST_SPEED
    assert ctrl.collision_limits[0].min_distance < 0.03  # the floor pair in range
    assert np.linalg.norm(ctrl.target.p - p_tcp) > 5e-3
    for _ in range(12):
        r = ctrl.step(None, DT)
    assert r.status is Status.COMMAND_TIMEOUT
    assert np.linalg.norm(ctrl.target.p - ctrl.tcp_pose_arrays()[0]) < 1e-12


def test_dls_times_out_too(panda):
    ctrl = DLSController(panda)
    ctrl.step(np.array([0.1, 0, 0, 0, 0, 0]), DT)
    for _ in range(10):
        r = ctrl.step(None, DT)
    assert r.status is Status.COMMAND_TIMEOUT
    assert np.abs(r.qdot).max() < 1e-9


def test_a_dead_listener_stops_the_arm(panda):
    """The teleop loop passes fresh=keyboard.alive: a dead thread is a stalled input."""
    session = Session(panda, {"qp": QPController(panda)}, "qp")
    for _ in range(30):
        session.step(command_from_keys({"w"}))
    for _ in range(30):
        r = session.step(command_from_keys((), fresh=False))
    assert r.status is Status.COMMAND_TIMEOUT
    assert np.abs(r.qdot).max() < 1e-9
    log = session.log.arrays()
    assert log["fresh"][-1] == 0.0 and log["fresh"][0] == 1.0
