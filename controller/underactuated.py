"""Arms with fewer than six joints: which commanded rotations they cannot make.

A 5-DoF arm spends three joints on the commanded translation; what is left moves the
TCP's orientation in a 2-D subspace of angular velocities. The remaining direction is
unavailable at this pose. This project's choice (a *projected command*): the commanded
angular velocity loses its component along the unavailable axes, and the target's
orientation error along them is dropped every step (re-anchored to the TCP), so that
rotation never winds up, never pulls the position off and never makes the QP fail.
Translations are tracked in full.
"""

from __future__ import annotations

import numpy as np


def unavailable_rotation_axes(jac: np.ndarray) -> np.ndarray:
    """Unit angular-velocity axes (world) the arm cannot produce while holding position.

    Args:
        jac: World-aligned ``[jacp; jacr]``, shape (6, n) with 3 <= n < 6.

    Returns:
        Array (6 - n, 3): the structural deficit's directions, orthonormal; rows are
        the left singular vectors of ``jacr N`` with the smallest singular values, where
        ``N`` spans the null space of ``jacp``.

    """
    n = jac.shape[1]
    deficit = 6 - n
    if deficit <= 0:
        return np.zeros((0, 3))
    _, _, vt = np.linalg.svd(jac[:3])
    null = vt[3:].T  # (n, n - 3)
    u, _, _ = np.linalg.svd(jac[3:] @ null)  # (3, 3), singular values descending
    return u[:, 3 - deficit :].T.copy()


def remove_components(vector: np.ndarray, axes: np.ndarray) -> np.ndarray:
    """``vector`` minus its components along orthonormal ``axes`` (rows)."""
    if len(axes) == 0:
        return vector
    return vector - axes.T @ (axes @ vector)
