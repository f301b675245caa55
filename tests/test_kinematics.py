import mujoco
import numpy as np
import pytest
from mink import SO3

from controller.kinematics import jacobian_cond, jacobian_metrics, tcp_jacobian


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


def test_jacobian_cond_is_the_metrics_cond():
    rng = np.random.default_rng(4)
    for _ in range(50):
        jac = rng.normal(size=(6, 7))
        assert jacobian_cond(jac) == pytest.approx(jacobian_metrics(jac).cond, rel=1e-12)
        assert jacobian_cond(jac) == pytest.approx(np.linalg.cond(jac), rel=1e-10)
    singular = rng.normal(size=(6, 7))
    singular[5] = 0.0
    assert jacobian_cond(singular) == float("inf")
    assert jacobian_cond(np.full((6, 7), np.nan)) == float("inf")
