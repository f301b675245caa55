import numpy as np
import pytest

from controller import DLSController, QPController, Status
from teleop.devices import DeviceCommand, command_from_keys
from teleop.keymap import Action
from teleop.session import Session

DT = 1 / 60


@pytest.fixture
def session(panda):
    return Session(panda, {"qp": QPController(panda), "dls": DLSController(panda)}, "qp")


def test_w_moves_tcp_plus_x_at_commanded_speed(session):
    p0 = session.controller.T_world_tcp.translation()
    for _ in range(60):
        session.step(command_from_keys({"w"}))
    moved = session.controller.T_world_tcp.translation() - p0
    assert moved[0] == pytest.approx(0.15, rel=0.03)
    assert abs(moved[1]) < 1e-3 and abs(moved[2]) < 1e-3


def test_switch_controller_keeps_configuration_and_target(session):
    for _ in range(20):
        session.step(command_from_keys({"w"}))
    q, target = session.controller.q, session.controller.target.T_world_target
    session.step(DeviceCommand(actions=(Action.SWITCH_CONTROLLER,)))
    assert session.state.active == "dls"
    dls = session.controller
    np.testing.assert_allclose(
        dls.target.T_world_target.translation(), target.translation(), atol=1e-3
    )
    assert np.linalg.norm(dls.q - q) < 0.05
    assert session.state.switches == [(pytest.approx(20 * DT), "dls")]
    session.step(DeviceCommand(actions=(Action.SWITCH_CONTROLLER,)))
    assert session.state.active == "qp"


def test_home_returns_smoothly_and_motion_cancels_it(session, panda):
    for _ in range(60):
        session.step(command_from_keys({"a", "up"}))
    r = session.step(DeviceCommand(actions=(Action.HOME,)))
    assert r.status is Status.HOMING
    steps = 0
    while session.state.homing and steps < 600:
        r = session.step(command_from_keys(()))
        assert r.vel_ratio <= 0.3 + 1e-9  # smooth: at most 30 % of v_max
        steps += 1
    np.testing.assert_allclose(r.q[panda.qpos_idx], panda.q_home[panda.qpos_idx], atol=1e-9)
    session.step(DeviceCommand(actions=(Action.HOME,)))
    session.step(command_from_keys({"w"}))
    assert not session.state.homing


def test_gripper_toggle_moves_fingers(session, panda):
    session.step(DeviceCommand(actions=(Action.GRIPPER,)))
    for _ in range(40):
        r = session.step(command_from_keys(()))
    assert session.state.gripper_closed
    np.testing.assert_allclose(r.q[panda.gripper_qpos_idx], 0.0, atol=1e-12)
    session.step(DeviceCommand(actions=(Action.GRIPPER,)))
    for _ in range(40):
        r = session.step(command_from_keys(()))
    np.testing.assert_allclose(r.q[panda.gripper_qpos_idx], panda.gripper_open)


def test_tool_frame_maps_keys_through_tcp_rotation(session):
    session.step(DeviceCommand(actions=(Action.SWITCH_FRAME,)))
    assert session.state.frame == "tool"
    R = session.controller.T_world_tcp.rotation().as_matrix()
    np.testing.assert_allclose(session.command_twist(command_from_keys({"w"}))[:3], 0.15 * R[:, 0])
    np.testing.assert_allclose(session.command_twist(command_from_keys({"z"}))[3:], 0.5 * R[:, 2])


def test_pause_and_speed_scale(session):
    session.step(DeviceCommand(actions=(Action.FASTER,)))
    assert session.state.speed_scale == pytest.approx(1.25)
    np.testing.assert_allclose(session.command_twist(command_from_keys({"w"}))[0], 0.15 * 1.25)
    session.step(DeviceCommand(actions=(Action.PAUSE,)))
    q = session.controller.q
    for _ in range(10):
        session.step(command_from_keys({"w"}))
    np.testing.assert_allclose(session.controller.q, q, atol=1e-12)
    assert len(session.log) == 12


def test_homing_from_fast_motion_respects_acceleration_limits(panda):
    ctrl = QPController(panda)
    prev = np.zeros(7)
    for k in range(400):
        if k < 90:
            r = ctrl.step(np.array([0.0, 0.6, -0.3, 0, 0, 2.0]), DT)  # fast, at 4x speed
        else:
            r = ctrl.move_toward(panda.q_home, DT)  # home pressed mid-motion
        qdot = r.qdot[panda.dof_idx]
        assert np.all(np.abs(qdot - prev) <= panda.a_max * DT * (1 + 1e-9)), k
        prev = qdot
    np.testing.assert_allclose(r.q[panda.qpos_idx], panda.q_home[panda.qpos_idx], atol=1e-9)
    assert r.status is Status.TRACKING


def test_r_asks_the_plant_to_recover_and_nothing_else_does(panda):
    from teleop.devices.keyboard import command_from_keys as keys
    from teleop.plants import KinematicPlant

    class CountingPlant(KinematicPlant):
        recovered = 0

        def recover(self):
            self.recovered += 1

    plant = CountingPlant(panda)
    session = Session(panda, {"qp": QPController(panda)}, "qp", plant=plant)
    for _ in range(5):
        session.step(keys({"w"}))
    assert plant.recovered == 0  # never silently
    session.step(keys((), ["r"]))
    assert plant.recovered == 1
    assert "recover" in session.log.rows[-1]["actions"]
