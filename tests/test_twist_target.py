import numpy as np
import pytest
from mink import SE3, SO3

from controller import InvalidParameterError
from tasks import Leash, TwistTarget
from tasks.rotations import quat_from_rotvec, quat_mul

DT = 1 / 60


def _pose(p, w=(0.0, 0.0, 0.0)):
    return SE3.from_rotation_and_translation(SO3.exp(np.array(w)), np.array(p, float))


def test_integrates_translation_and_rotation_separately():
    target = TwistTarget(Leash(max_distance=10.0, max_angle=10.0))
    start = _pose([0.3, 0.0, 0.5], [0.1, 0.2, 0.3])
    target.reset(start)
    for _ in range(120):  # 2 s of pure rotation, TCP assumed to follow
        T = target.advance(np.array([0, 0, 0, 0.0, 0.0, 0.5]), DT, target.T_world_target)
    np.testing.assert_allclose(T.translation(), start.translation(), atol=1e-12)
    R_rel = T.rotation() @ start.rotation().inverse()
    np.testing.assert_allclose(R_rel.log(), [0, 0, 1.0], atol=1e-9)  # about the world z axis
    for _ in range(60):  # 1 s of pure translation
        T2 = target.advance(np.array([0.1, -0.2, 0.05, 0, 0, 0]), DT, target.T_world_target)
    np.testing.assert_allclose(T2.translation() - T.translation(), [0.1, -0.2, 0.05], atol=1e-12)
    np.testing.assert_allclose((T2.rotation() @ T.rotation().inverse()).log(), 0, atol=1e-12)


def test_leash_bounds_backlog_but_not_this_steps_increment():
    leash = Leash(max_distance=0.01, max_angle=0.05)
    target = TwistTarget(leash)
    stuck = _pose([0.3, 0.0, 0.5])
    target.reset(stuck)
    v = np.array([0.15, 0, 0, 0, 0, 0.5])
    for _ in range(300):  # the TCP never moves: the target must not wind up
        T = target.advance(v, DT, stuck)
    dist = np.linalg.norm(T.translation() - stuck.translation())
    angle = np.linalg.norm((T.rotation() @ stuck.rotation().inverse()).log())
    assert dist <= leash.max_distance + 0.15 * DT + 1e-12
    assert dist > leash.max_distance  # the step's own increment is kept
    assert angle <= leash.max_angle + 0.5 * DT + 1e-12
    assert target.pull_in(stuck)
    assert np.linalg.norm(target.T_world_target.translation() - stuck.translation()) <= 0.01 + 1e-12


def test_reset_to_current_pose():
    target = TwistTarget()
    target.reset(_pose([0, 0, 0]))
    target.advance(np.array([0.1, 0, 0, 0, 0, 0]), DT, _pose([0, 0, 0]))
    here = _pose([0.5, 0.1, 0.2], [0, 0.3, 0])
    target.reset(here)
    np.testing.assert_allclose(target.T_world_target.as_matrix(), here.as_matrix())
    assert not target.pull_in(here)


def test_invalid_leash():
    with pytest.raises(InvalidParameterError):
        Leash(max_distance=-1.0)


def test_shrink_toward_scales_the_backlog():
    target = TwistTarget(Leash(max_distance=1.0, max_angle=1.0))
    tcp = _pose([0.3, 0.0, 0.5], [0.0, 0.1, 0.0])
    target.reset(_pose([0.34, 0.0, 0.5], [0.0, 0.3, 0.0]))
    p, quat = np.asarray(tcp.translation()), np.asarray(tcp.rotation().wxyz)
    target.shrink_toward(p, quat, 0.5)
    np.testing.assert_allclose(target.p, [0.32, 0.0, 0.5], atol=1e-12)
    angle = np.linalg.norm((target.T_world_target.rotation() @ tcp.rotation().inverse()).log())
    assert angle == pytest.approx(0.1, abs=1e-9)
    target.shrink_toward(p, quat, 0.0)
    np.testing.assert_allclose(target.T_world_target.as_matrix(), tcp.as_matrix(), atol=1e-12)


def advance_by_formulas(target, twist, dt, p_tcp, quat_tcp):
    """``advance_to`` as the numpy and binding calls it was (the leash, then the twist)."""
    target.pull_in_to(p_tcp, quat_tcp)
    target.p = target.p + twist[:3] * dt
    w = twist[3:]
    if w[0] != 0.0 or w[1] != 0.0 or w[2] != 0.0:
        target.quat = quat_mul(quat_from_rotvec(w * dt), target.quat)


def test_the_compiled_advance_equals_the_formulas_to_the_last_bit():
    """Random targets, TCP poses near and past the leash (position and angle), twists with
    and without rotation, views for the TCP's arrays: the same position and quaternion
    bits as the Python path.
    """
    rng = np.random.default_rng(11)
    pulled = 0
    for k in range(3000):
        quat = rng.normal(size=4)
        quat /= np.linalg.norm(quat)
        compiled_one, formulas = TwistTarget(), TwistTarget()
        p0 = rng.normal(size=3)
        for t in (compiled_one, formulas):
            t.reset_to(p0, quat)
        p_tcp = p0 + rng.normal(0.0, 0.01, 3)
        quat_tcp = quat + rng.normal(0.0, 0.05, 4)
        quat_tcp = np.repeat(quat_tcp / np.linalg.norm(quat_tcp), 2)[::2]  # a strided view
        twist = rng.normal(0.0, 0.3, 6)
        if k % 4 == 0:
            twist[3:] = 0.0
        compiled_one.advance_to(twist, DT, p_tcp, quat_tcp)
        advance_by_formulas(formulas, twist, DT, p_tcp, quat_tcp)
        np.testing.assert_array_equal(compiled_one.p, formulas.p)
        np.testing.assert_array_equal(compiled_one.quat, formulas.quat)
        pulled += bool(np.linalg.norm(p_tcp - p0) > 0.01)
    assert pulled > 1000  # the leash pulled in many of them


def test_advance_refuses_arrays_of_the_wrong_size():
    target = TwistTarget()
    with pytest.raises(ValueError, match="twist"):
        target.advance_to(np.zeros(3), DT, np.zeros(3), np.array([1.0, 0, 0, 0]))
