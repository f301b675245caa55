"""Unavailable rotation axes of arms with fewer than six joints, checked against an
independent computation: the rotations the arm makes while its TCP point stays put are
``jacr N`` with ``N`` a basis of the null space of ``jacp`` (scipy's ``null_space``), so
an unavailable axis is orthogonal to every one of them and the available ones span them.
"""

import mujoco
import numpy as np
import pytest
from scipy.linalg import null_space

from controller.kinematics import tcp_jacobian
from controller.underactuated import remove_components, unavailable_rotation_axes


def _rotations_holding_position(jac: np.ndarray) -> np.ndarray:
    """(3, k) the angular velocities the arm makes with the TCP point still."""
    return jac[3:] @ null_space(jac[:3])


def _so_arm100_jacobians(robot, count: int, seed: int = 0) -> list[np.ndarray]:
    """World-aligned TCP Jacobians at random configurations inside the joint range."""
    rng = np.random.default_rng(seed)
    data = mujoco.MjData(robot.model)
    jacs = []
    for _ in range(count):
        q = robot.q_home.copy()
        q[robot.qpos_idx] = rng.uniform(robot.q_min, robot.q_max)
        data.qpos[:] = q
        mujoco.mj_kinematics(robot.model, data)
        mujoco.mj_comPos(robot.model, data)
        jacs.append(tcp_jacobian(robot.model, data, robot.tcp_site_id, robot.dof_idx).copy())
    return jacs


def _check_axes(jac: np.ndarray) -> None:
    axes = unavailable_rotation_axes(jac)
    n = jac.shape[1]
    assert axes.shape == (6 - n, 3)
    np.testing.assert_allclose(axes @ axes.T, np.eye(6 - n), atol=1e-12)  # orthonormal
    reachable = _rotations_holding_position(jac)  # (3, n - 3)
    scale = np.linalg.norm(jac[3:], 2)
    # Unavailable: no rotation the arm makes with the point held has a component along them.
    assert np.abs(axes @ reachable).max(initial=0.0) < 1e-12 * max(scale, 1.0)
    # Available: the remaining directions are all reachable (n - 3 of them, full rank).
    if n > 3:
        assert np.linalg.matrix_rank(reachable, tol=1e-9 * scale) == n - 3


def test_the_so_arm100_cannot_turn_about_its_axis_anywhere_in_its_range(so_arm100):
    for jac in _so_arm100_jacobians(so_arm100, 25):
        assert jac.shape == (6, 5)
        _check_axes(jac)


@pytest.mark.parametrize("n", [3, 4, 5])
def test_random_jacobians_of_three_to_five_joints(n):
    rng = np.random.default_rng(n)
    for _ in range(20):
        _check_axes(rng.standard_normal((6, n)))


def test_six_or_more_joints_have_no_unavailable_axis():
    rng = np.random.default_rng(6)
    for n in (6, 7):
        assert unavailable_rotation_axes(rng.standard_normal((6, n))).shape == (0, 3)


def test_remove_components_is_the_orthogonal_projection():
    rng = np.random.default_rng(1)
    axes, _ = np.linalg.qr(rng.standard_normal((3, 2)))  # two orthonormal columns
    axes = axes.T
    w = rng.standard_normal(3)
    projector = np.eye(3) - axes.T @ axes
    np.testing.assert_allclose(remove_components(w, axes), projector @ w, atol=1e-15)
    assert np.abs(axes @ remove_components(w, axes)).max() < 1e-15
    assert remove_components(w, np.zeros((0, 3))) is w  # nothing to remove: unchanged
