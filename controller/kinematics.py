"""TCP Jacobian, pose and conditioning metrics.

Twists and Jacobian rows are ordered ``[v; w]``: linear velocity of the TCP point
[m/s] then angular velocity [rad/s], both expressed in world-aligned axes (the
convention of ``mujoco.mj_jacSite``).
"""

from __future__ import annotations

import math
from typing import NamedTuple

import mujoco
import numpy as np
from scipy.linalg import lapack


class JacobianMetrics(NamedTuple):
    """Conditioning of the 6xN TCP Jacobian ``[jacp; jacr]`` (arm columns)."""

    cond: float
    """sigma_max / sigma_min (the Day 3 lab's ``np.linalg.cond(J_arm)``)."""
    sigma_min: float
    """Smallest singular value."""
    manipulability: float
    """Yoshikawa's measure sqrt(det(J J^T)) = product of singular values."""


def _singular_values(jac: np.ndarray) -> list[float] | None:
    """The singular values of ``jac``, largest first; None if LAPACK fails or one is not
    finite. A handful of floats: plain Python is faster than numpy on them.
    """
    _, sigma, _, info = lapack.dgesvd(jac, compute_uv=0)  # singular values only
    values = sigma.tolist()
    if info != 0 or not all(map(math.isfinite, values)):
        return None
    return values


def jacobian_metrics(jac_world: np.ndarray) -> JacobianMetrics:
    """Compute cond(J), sigma_min and manipulability from one SVD of ``jac_world``."""
    values = _singular_values(jac_world)
    if values is None:
        return JacobianMetrics(float("inf"), 0.0, 0.0)
    s_min = values[-1]
    cond = values[0] / s_min if s_min > 0.0 else float("inf")
    return JacobianMetrics(cond, s_min, math.prod(values))


def jacobian_cond(jac: np.ndarray) -> float:
    """cond(J) alone, as ``jacobian_metrics`` computes it (the look-ahead's test)."""
    values = _singular_values(jac)
    if values is None or values[-1] <= 0.0:
        return float("inf")
    return values[0] / values[-1]


def tcp_jacobian(
    model: mujoco.MjModel,
    data: mujoco.MjData,
    site_id: int,
    dof_idx: np.ndarray,
    jac_full: np.ndarray | None = None,
) -> np.ndarray:
    """World-aligned TCP Jacobian ``[jacp; jacr]`` restricted to the arm, shape (6, n_arm).

    ``data`` must hold up-to-date kinematics (``mj_kinematics`` and ``mj_comPos``).
    ``jac_full`` is an optional (6, nv) scratch buffer.
    """
    if jac_full is None:
        jac_full = np.empty((6, model.nv))
    mujoco.mj_jacSite(model, data, jac_full[:3], jac_full[3:], site_id)
    return jac_full[:, dof_idx]
