"""The cached, compiled ``mink.Configuration``: the same state and Jacobians as mink's own,
bit for bit."""

import copy

import mink
import numpy as np
import pytest

from controller import load_robot
from controller.configuration import CachedConfiguration

STATE = ("qpos", "xpos", "xquat", "xmat", "site_xpos", "site_xmat", "cdof", "cinert")


def _same_state(a, b) -> None:
    for name in STATE:
        np.testing.assert_array_equal(getattr(a.data, name), getattr(b.data, name), err_msg=name)


@pytest.mark.parametrize("name", ["panda", "ur5e", "so_arm100"])
def test_integrating_equals_minks_to_the_last_bit(name):
    """Random velocities, three step lengths, strided and integer velocities too (those
    take mink's own path): the positions, frames and the Jacobian mink reads after each
    step equal a plain ``mink.Configuration``'s, and so do the equality constraints'
    rows where the model has some (the Panda's fingers).
    """
    robot = load_robot(name)
    ours, mink_cfg = CachedConfiguration(robot.model), mink.Configuration(robot.model)
    ours.update(robot.q_home), mink_cfg.update(robot.q_home)
    rng = np.random.default_rng(2)
    nv = robot.model.nv
    for k in range(200):
        v = rng.normal(0.0, 1.0, nv)
        if k % 5 == 1:
            v = np.repeat(v, 2)[::2]  # a strided view of the same numbers
        elif k % 5 == 2:
            v = np.round(v * 3).astype(int)  # integers: mink converts them
        dt = (1 / 60, 1 / 500, 0.02)[k % 3]
        ours.get_frame_jacobian(robot.tcp_site, "site")  # cached before the step...
        ours.integrate_inplace(v, dt)
        mink_cfg.integrate_inplace(v, dt)
        _same_state(ours, mink_cfg)
        np.testing.assert_array_equal(  # ... and forgotten by it
            ours.get_frame_jacobian(robot.tcp_site, "site"),
            mink_cfg.get_frame_jacobian(robot.tcp_site, "site"),
        )
        if robot.model.neq:
            assert ours.data.nefc == mink_cfg.data.nefc > 0
            np.testing.assert_array_equal(ours.data.efc_J, mink_cfg.data.efc_J)


def test_a_velocity_of_the_wrong_size_is_minks_error(panda):
    ours, mink_cfg = CachedConfiguration(panda.model), mink.Configuration(panda.model)
    before = ours.data.qpos.copy()
    with pytest.raises(Exception) as theirs:
        mink_cfg.integrate_inplace(np.zeros(panda.model.nv - 1), 0.01)
    with pytest.raises(type(theirs.value)):
        ours.integrate_inplace(np.zeros(panda.model.nv - 1), 0.01)
    np.testing.assert_array_equal(ours.data.qpos, before)  # nothing written


def test_a_copy_integrates_its_own_state(panda):
    """A deep copy's structs are its own: integrating it leaves the original alone, and
    it integrates as the original does (its addresses were made again)."""
    original = CachedConfiguration(panda.model, panda.q_home)
    twin = copy.deepcopy(original)
    v = np.random.default_rng(4).normal(0.0, 1.0, panda.model.nv)
    twin.integrate_inplace(v, 0.1)
    np.testing.assert_array_equal(original.data.qpos, panda.q_home)
    original.integrate_inplace(v, 0.1)
    _same_state(original, twin)


@pytest.mark.parametrize("name", ["panda", "ur5e", "so_arm100"])
def test_a_sites_body_jacobian_equals_minks_to_the_last_bit(name):
    """300 random configurations: the compiled site Jacobian (``mj_jacSite`` and the
    rotation's adjoint, summed as numpy's product sums) equals mink's; a body's goes
    through mink's own path; an unknown site is mink's error."""
    robot = load_robot(name)
    ours, mink_cfg = CachedConfiguration(robot.model), mink.Configuration(robot.model)
    rng = np.random.default_rng(3)
    body = robot.model.body(robot.model.site_bodyid[robot.tcp_site_id]).name
    for _ in range(300):
        q = robot.q_home.copy()
        q[robot.qpos_idx] = rng.uniform(robot.q_min, robot.q_max)
        ours.update(q), mink_cfg.update(q)
        for frame, kind in [(robot.tcp_site, "site"), (robot.tcp_site_id, "site"), (body, "body")]:
            np.testing.assert_array_equal(
                ours.get_frame_jacobian(frame, kind), mink_cfg.get_frame_jacobian(frame, kind)
            )
    with pytest.raises(mink.exceptions.InvalidFrame):
        ours.get_frame_jacobian("no such site", "site")


def test_a_copy_computes_its_own_jacobian(panda):
    original = CachedConfiguration(panda.model, panda.q_home)
    twin = copy.deepcopy(original)
    twin.integrate_inplace(np.full(panda.model.nv, 0.5), 0.2)
    reference = mink.Configuration(panda.model, twin.data.qpos.copy())
    np.testing.assert_array_equal(
        twin.get_frame_jacobian("tcp", "site"), reference.get_frame_jacobian("tcp", "site")
    )
    at_home = mink.Configuration(panda.model, panda.q_home)
    np.testing.assert_array_equal(
        original.get_frame_jacobian("tcp", "site"), at_home.get_frame_jacobian("tcp", "site")
    )
