"""On release the arm rests where its coast ends: the catch-up rule, then the controller."""

import numpy as np
import pytest
from mink import SO3

from controller import DLSController, QPController, load_robot
from tasks import TwistTarget
from tasks.coast import CoastStop
from tasks.rotations import quat_error, quat_from_rotvec

DT = 1 / 60
IDENTITY = np.array([1.0, 0.0, 0.0, 0.0])
PUSH_X = np.array([0.3, 0.0, 0.0, 0.0, 0.0, 0.0])


def _target_at(p, quat=IDENTITY):
    target = TwistTarget()
    target.reset_to(np.array(p, float), np.array(quat, float))
    return target


def test_catch_up_drops_only_the_backlog_behind_the_tcp_along_the_direction():
    target = _target_at([0.10, 0.02, 0.0])
    target.catch_up(np.array([0.13, 0.0, 0.0]), IDENTITY, np.array([1.0, 0.0, 0.0]))
    np.testing.assert_allclose(target.p, [0.13, 0.02, 0.0])  # x up to the TCP, y kept
    target.catch_up(np.array([0.12, 0.0, 0.0]), IDENTITY, np.array([1.0, 0.0, 0.0]))
    np.testing.assert_allclose(target.p, [0.13, 0.02, 0.0])  # target ahead: unchanged


def test_catch_up_about_an_axis_matches_the_rotation_computed_with_mink():
    rng = np.random.default_rng(3)
    axis = np.array([0.0, 0.0, 1.0])
    for _ in range(20):
        quat_tcp = SO3.exp(rng.normal(size=3)).wxyz
        w_err = rng.normal(scale=0.04, size=3)  # target = exp(w_err) R_tcp
        target = _target_at([0, 0, 0], (SO3.exp(w_err) @ SO3(quat_tcp)).wxyz)
        target.catch_up(np.zeros(3), quat_tcp, axis=axis)
        expected = w_err if w_err[2] >= 0 else w_err * [1.0, 1.0, 0.0]
        got = (SO3(target.quat) @ SO3(quat_tcp).inverse()).log()
        np.testing.assert_allclose(got, expected, atol=1e-12)


def _release(coast: CoastStop, target: TwistTarget, xs, window=1.0):
    """Command +x, release, then walk the TCP along ``xs``; the target's x per step."""
    coast.command(PUSH_X, lambda: window)
    coast.watch(target, np.array([xs[0], 0, 0]), IDENTITY, DT)
    coast.command(np.zeros(6), lambda: window)
    out = []
    for x in xs[1:]:
        coast.watch(target, np.array([x, 0.0, 0.0]), IDENTITY, DT)
        out.append(float(target.p[0]))
    return out


def test_the_target_moves_up_once_when_the_tcp_stops_moving_forward():
    target = _target_at([0.0, 0.01, 0.0])
    xs = [0.0, 0.010, 0.018, 0.022, 0.023, 0.023, 0.021, 0.020]  # coasts, stops, comes back
    got = _release(CoastStop(), target, xs)
    assert got[:4] == [0.0] * 4  # the coast itself is left alone
    assert got[4:] == [0.023] * 3  # the stop: caught up once, then never again
    assert target.p[1] == 0.01


def test_no_catch_up_after_the_coast_window_or_before_a_release():
    xs = [0.0, 0.01, 0.02, 0.03, 0.03]
    late = _target_at([0.0, 0.0, 0.0])
    assert _release(CoastStop(), late, xs, window=2.5 * DT)[-1] == 0.0  # stop after 4 steps
    coast, pushed = CoastStop(), _target_at([0.0, 0.0, 0.0])
    coast.command(PUSH_X, lambda: 1.0)
    for x in xs:  # still commanded: the command owns the target
        coast.watch(pushed, np.array([x, 0.0, 0.0]), IDENTITY, DT)
    assert pushed.p[0] == 0.0 and not coast.coasting


def test_a_rotation_released_is_caught_up_about_its_axis():
    coast, target = CoastStop(), _target_at([0, 0, 0])
    spin = np.array([0, 0, 0, 0, 0, 1.0])
    angles = [0.0, 0.02, 0.03, 0.03]  # TCP about z: coasts, then stops
    coast.command(spin, lambda: 1.0)
    coast.watch(target, np.zeros(3), IDENTITY, DT)
    coast.command(np.zeros(6), lambda: 1.0)
    for a in angles[1:]:
        coast.watch(target, np.zeros(3), quat_from_rotvec(np.array([0, 0, a])), DT)
    np.testing.assert_allclose(quat_error(target.quat, IDENTITY), [0, 0, 0.03], atol=1e-12)


class _NoCatchUp(QPController):
    """The controller as before the rule: nothing coasts (the target stays put)."""

    def _coast_time(self) -> float:
        return 0.0


def _push_and_release(ctrl, twist, n_push=40, n_after=150):
    """Push, release; (how far past the release point, how far back at the end) along
    the push [m or rad]."""
    linear = bool(np.any(twist[:3]))
    axis = (
        twist[:3] / np.linalg.norm(twist[:3]) if linear else twist[3:] / np.linalg.norm(twist[3:])
    )
    along = []
    for i in range(n_push + n_after):
        ctrl.step(twist if i < n_push else np.zeros(6), DT)
        p, quat = ctrl.tcp_pose_arrays()
        if i == n_push - 1:
            p_rel, quat_rel = p, quat
        if i >= n_push - 1:
            along.append((p - p_rel) @ axis if linear else quat_error(quat, quat_rel) @ axis)
    along = np.array(along)
    assert abs(along[-1] - along[-30]) < 2e-5, "the TCP is not at rest along the push"
    return along.max(), along.max() - along[-1]


@pytest.mark.parametrize("robot_name", ["panda", "fr3", "iiwa14"])
def test_a_released_arm_rests_where_its_coast_ends(robot_name):
    """Measured at 0.3 m/s: the Panda, FR3 and iiwa 14 came back 10 mm (the leash's
    length) after coasting 11-17 mm past the release point; now under 3 mm."""
    robot = load_robot(robot_name)
    past, back = _push_and_release(QPController(robot), PUSH_X)
    past_before, back_before = _push_and_release(_NoCatchUp(robot), PUSH_X)
    assert past == pytest.approx(past_before, abs=1.5e-3)  # the coast is the same
    assert back_before > 8e-3
    assert back < 3e-3


def test_a_released_rotation_rests_where_it_stops(panda):
    spin = np.array([0, 0, 0, 1.5, 0, 0])
    past, back = _push_and_release(QPController(panda), spin)
    _, back_before = _push_and_release(_NoCatchUp(panda), spin)
    assert past > np.radians(1.0)
    assert back_before > np.radians(1.0)
    assert back < np.radians(0.2)


def test_the_dls_baseline_is_unchanged_it_lands_on_its_target(panda):
    ctrl = DLSController(panda)
    assert ctrl._coast_time() == 0.0
    _, back = _push_and_release(ctrl, PUSH_X, n_after=30)
    assert back < 1e-6
