import numpy as np
import pytest

from controller import (
    DLSController,
    InvalidCommandError,
    InvalidParameterError,
    QPController,
    Status,
)

DT = 1 / 60


@pytest.fixture(params=["qp", "dls"])
def ctrl(request, panda):
    return QPController(panda) if request.param == "qp" else DLSController(panda)


@pytest.mark.parametrize("bad", [np.nan, np.inf, -np.inf])
def test_non_finite_twist_is_a_safe_hold(ctrl, bad):
    ctrl.step(np.array([0.1, 0, 0, 0, 0, 0]), DT)
    q0 = ctrl.q
    twist = np.array([0.1, 0, 0, 0, 0, 0])
    twist[3] = bad
    r = ctrl.step(twist, DT)
    assert r.status is Status.INVALID_COMMAND
    np.testing.assert_array_equal(r.q, q0)
    np.testing.assert_array_equal(r.qdot, 0.0)
    assert r.pos_error < 1e-12  # target re-anchored: no jump when commands resume
    r = ctrl.step(np.array([0.1, 0, 0, 0, 0, 0]), DT)
    assert r.status is Status.TRACKING


@pytest.mark.parametrize("dt", [0.0, -0.01, np.nan])
def test_bad_dt_is_a_safe_hold(ctrl, dt):
    q0 = ctrl.q
    r = ctrl.step(np.array([0.1, 0, 0, 0, 0, 0]), dt)
    assert r.status is Status.INVALID_COMMAND
    np.testing.assert_array_equal(r.q, q0)


def test_huge_dt_is_clamped(ctrl):
    p0 = ctrl.T_world_tcp.translation()
    r = ctrl.step(np.array([0.1, 0, 0, 0, 0, 0]), 100.0)
    moved = np.linalg.norm(ctrl.T_world_tcp.translation() - p0)
    assert moved <= 0.1 * ctrl.max_dt + 1e-3
    assert np.all(np.isfinite(r.q))


def test_absurd_twist_is_clipped_to_cartesian_limits(ctrl, panda):
    r = ctrl.step(np.array([100.0, 0, 0, 0, 0, 1e6]), DT)
    v_lin, v_ang = panda.v_cartesian_max
    assert r.command_clipped
    assert np.linalg.norm(r.twist_applied[:3]) <= v_lin + 1e-9
    assert np.linalg.norm(r.twist_applied[3:]) <= v_ang + 1e-9


def test_wrong_shape_raises(ctrl):
    with pytest.raises(InvalidCommandError, match="shape"):
        ctrl.step(np.zeros(3), DT)


def test_step_before_reset_steps_from_home(panda):
    ctrl = QPController(panda)
    r = ctrl.step(np.zeros(6), DT)
    np.testing.assert_allclose(r.q, panda.q_home, atol=1e-9)


def test_a_twist_that_is_not_numbers_raises_the_command_error(ctrl):
    with pytest.raises(InvalidCommandError, match="6 numbers"):
        ctrl.step("forward", DT)
    with pytest.raises(InvalidCommandError, match="6 numbers"):
        ctrl.step({"vx": 0.1}, DT)


@pytest.mark.parametrize("call", ["reset", "move_toward", "set_posture_target"])
@pytest.mark.parametrize("q", [np.zeros(3), "home", np.full(9, np.nan)])
def test_a_bad_configuration_is_a_parameter_error_naming_the_call(panda, call, q):
    ctrl = QPController(panda)
    q0 = ctrl.q
    args = (q, DT) if call == "move_toward" else (q,)
    with pytest.raises(InvalidParameterError, match=f"{call} needs"):
        getattr(ctrl, call)(*args)
    np.testing.assert_array_equal(ctrl.q, q0)  # nothing moved


@pytest.mark.parametrize("make", [QPController, DLSController])
def test_singularity_takes_params_robot_or_none(panda, make):
    with pytest.raises(InvalidParameterError, match="singularity takes"):
        make(panda, singularity="on")
    assert make(panda, singularity="robot").singularity == panda.spec.singularity
    assert make(panda, singularity=None).singularity is None
