import copy
import gc

import mujoco
import numpy as np
import pytest
from mink import SO3
from scipy.linalg import lapack

from controller import DLSController, load_robot
from controller.kinematics import (
    SvdScratch,
    _cond,
    _singular_values,
    jacobian_metrics,
    tcp_jacobian,
)


def _fk(robot, data, q):
    data.qpos[:] = q
    mujoco.mj_kinematics(robot.model, data)
    mujoco.mj_comPos(robot.model, data)
    sid = robot.tcp_site_id
    return data.site_xpos[sid].copy(), data.site_xmat[sid].reshape(3, 3).copy()


def test_tcp_jacobian_matches_finite_differences(panda):
    rng = np.random.default_rng(0)
    data = mujoco.MjData(panda.model)
    for _ in range(5):
        q = panda.q_home.copy()
        q[panda.qpos_idx] = rng.uniform(panda.q_min + 0.1, panda.q_max - 0.1)
        _fk(panda, data, q)
        jac = tcp_jacobian(panda.model, data, panda.tcp_site_id, panda.dof_idx)
        p0, R0 = _fk(panda, data, q)
        h = 1e-6
        jac_fd = np.zeros((6, panda.n_arm))
        for k, qadr in enumerate(panda.qpos_idx):
            qp = q.copy()
            qp[qadr] += h
            p1, R1 = _fk(panda, data, qp)
            jac_fd[:3, k] = (p1 - p0) / h
            jac_fd[3:, k] = SO3.from_matrix(R1 @ R0.T).log() / h
        np.testing.assert_allclose(jac, jac_fd, atol=1e-5)


def test_metrics_against_closed_forms():
    rng = np.random.default_rng(1)
    jac = rng.normal(size=(6, 7))
    m = jacobian_metrics(jac)
    np.testing.assert_allclose(m.cond, np.linalg.cond(jac))
    np.testing.assert_allclose(m.manipulability, np.sqrt(np.linalg.det(jac @ jac.T)))
    np.testing.assert_allclose(m.sigma_min, np.sqrt(np.linalg.eigvalsh(jac @ jac.T)[0]))
    singular = jac.copy()
    singular[5] = singular[4]
    assert jacobian_metrics(singular).cond > 1e12


def jacobian_cond(jac):
    """The look-ahead's cond (``cond_after``'s last call) of ``jac``."""
    return _cond(jac, *SvdScratch.for_shape(*jac.shape))


def test_the_look_ahead_cond_is_the_metrics_cond():
    rng = np.random.default_rng(4)
    for _ in range(50):
        jac = rng.normal(size=(6, 7))
        assert jacobian_cond(jac) == pytest.approx(jacobian_metrics(jac).cond, rel=1e-12)
        assert jacobian_cond(jac) == pytest.approx(np.linalg.cond(jac), rel=1e-10)
    singular = rng.normal(size=(6, 7))
    singular[5] = 0.0
    assert jacobian_cond(singular) == float("inf")
    assert jacobian_cond(np.full((6, 7), np.nan)) == float("inf")


def _lapack_values(jac):
    _, values, _, info = lapack.dgesvd(jac, compute_uv=0)
    assert info == 0
    return values


def test_the_compiled_svd_is_scipys_lapack_bit_for_bit():
    """The compiled call gives ``scipy.linalg.lapack.dgesvd``'s singular values exactly,
    on wide, square and tall matrices, scaled over 6 decades, nearly rank-deficient ones
    and views that are not contiguous."""
    rng = np.random.default_rng(5)
    compared = 0
    for shape in [(6, 7), (6, 6), (6, 5), (3, 7), (6, 9)]:
        scratch = SvdScratch.for_shape(*shape)
        for t in range(60):
            jac = rng.normal(size=shape) * 10.0 ** rng.uniform(-3, 3)
            if t % 3 == 0:
                jac[-1] = jac[0] * (1 + 1e-9 * rng.normal())
            if t % 4 == 0:
                jac = np.hstack([jac, jac])[:, ::2]  # a strided view of the same values
            k = _singular_values(jac, *scratch)
            np.testing.assert_array_equal(scratch.floats[:k], _lapack_values(jac))
            compared += 1
    assert compared == 300


def test_a_scratch_too_small_for_the_matrix_is_refused():
    with pytest.raises(ValueError, match="SvdScratch.for_shape"):
        jacobian_metrics(np.ones((6, 7)), SvdScratch.for_shape(6, 5))


def _cond_after_by_the_bindings(robot, q, dq_arm):
    data = mujoco.MjData(robot.model)
    data.qpos[:] = q
    data.qpos[robot.qpos_idx] += dq_arm
    mujoco.mj_kinematics(robot.model, data)
    mujoco.mj_comPos(robot.model, data)
    jac = np.empty((6, robot.model.nv))
    mujoco.mj_jacSite(robot.model, data, jac[:3], jac[3:], robot.tcp_site_id)
    values = _lapack_values(jac[:, robot.dof_idx])
    return values[0] / values[-1]


@pytest.mark.parametrize("name", ["panda", "so_arm100"])
def test_the_look_ahead_is_the_bindings_computation_bit_for_bit(name):
    """The compiled look-ahead (MuJoCo's kinematics and LAPACK's SVD called from compiled
    code) gives the cond the bindings' calls give, at random configurations and
    displacements, and leaves the controller's own state as it was; a deep copy looks
    ahead on its own scratch state, also once the original is gone."""
    robot = load_robot(name)
    ctrl = DLSController(robot)
    rng = np.random.default_rng(6)
    for _ in range(20):
        q = robot.q_home.copy()
        q[robot.qpos_idx] = rng.uniform(robot.q_min + 0.1, robot.q_max - 0.1)
        ctrl.reset(q)
        dq = rng.normal(scale=0.05, size=robot.n_arm)
        assert ctrl._cond_after(dq) == _cond_after_by_the_bindings(robot, q, dq)
        np.testing.assert_array_equal(ctrl.q, q)
    twin = copy.deepcopy(ctrl)
    assert twin._addresses[1] != ctrl._addresses[1]
    q, dq = ctrl.q.copy(), rng.normal(scale=0.05, size=robot.n_arm)
    del ctrl
    gc.collect()
    assert twin._cond_after(dq) == _cond_after_by_the_bindings(robot, q, dq)
