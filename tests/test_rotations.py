"""The hot path's quaternion helpers against mink's Lie-group classes."""

import numpy as np
from mink import SO3

from tasks.rotations import mat_to_quat, quat_angle, quat_error, quat_from_rotvec, quat_mul


def random_quats(rng, n):
    q = rng.normal(size=(n, 4))
    return q / np.linalg.norm(q, axis=1, keepdims=True)


def test_quat_error_is_the_world_rotation_vector_and_quat_angle_its_norm():
    rng = np.random.default_rng(0)
    for qa, qb in zip(random_quats(rng, 200), random_quats(rng, 200), strict=True):
        expected = (SO3(wxyz=qa) @ SO3(wxyz=qb).inverse()).log()  # log(R_a R_b^T)
        w = quat_error(qa, qb)
        np.testing.assert_allclose(w, expected, atol=1e-12)
        assert abs(quat_angle(qa, qb) - np.linalg.norm(expected)) < 1e-12


def test_quat_from_rotvec_quat_mul_and_mat_to_quat_agree_with_so3():
    rng = np.random.default_rng(1)
    for qa, rotvec in zip(random_quats(rng, 100), rng.uniform(-3, 3, (100, 3)), strict=True):
        expected = SO3.exp(rotvec) @ SO3(wxyz=qa)
        got = quat_mul(quat_from_rotvec(rotvec), qa)
        np.testing.assert_allclose(SO3(wxyz=got).as_matrix(), expected.as_matrix(), atol=1e-12)
        back = mat_to_quat(expected.as_matrix().ravel())
        np.testing.assert_allclose(SO3(wxyz=back).as_matrix(), expected.as_matrix(), atol=1e-12)
