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

from tasks.jit import compiled, dgesvd, mj_comPos, mj_jacSite, mj_kinematics


class JacobianMetrics(NamedTuple):
    """Conditioning of the 6xN TCP Jacobian ``[jacp; jacr]`` (arm columns)."""

    cond: float
    """sigma_max / sigma_min (the Day 3 lab's ``np.linalg.cond(J_arm)``)."""
    sigma_min: float
    """Smallest singular value."""
    manipulability: float
    """Yoshikawa's measure sqrt(det(J J^T)) = product of singular values."""


SVD_INTS = 8
"""Length of the int32 scratch an SVD takes: LAPACK's sizes, info and the job letter."""


def svd_floats(rows: int, cols: int) -> int:
    """Length of the float scratch an SVD of a ``rows`` x ``cols`` matrix takes."""
    minmn = min(rows, cols)
    return minmn + 2 + rows * cols + max(3 * minmn + max(rows, cols), 5 * minmn, 1)


class SvdScratch(NamedTuple):
    """The buffers LAPACK's SVD writes (through their addresses): made once by a caller
    that repeats SVDs of one shape (the controller: every step's metrics, the look-ahead).
    """

    floats: np.ndarray
    ints: np.ndarray

    @classmethod
    def for_shape(cls, rows: int, cols: int) -> SvdScratch:
        """Buffers for the SVDs of ``rows`` x ``cols`` matrices."""
        return cls(np.empty(svd_floats(rows, cols)), np.empty(SVD_INTS, np.int32))


@compiled("intp(float64[:, :], float64[:], int32[:])")
def _singular_values(jac, floats, ints):
    """The singular values of ``jac`` (largest first) into ``floats[:k]``; returns ``k``,
    0 if LAPACK fails or one is not finite. ``floats`` and ``ints`` (``svd_floats`` and
    ``SVD_INTS`` long) are the caller's: LAPACK writes them through their addresses.

    ``scipy.linalg.lapack.dgesvd(jac, compute_uv=0)`` from compiled code (the look-ahead's
    and every step's metrics): the same LAPACK function on the same column-major copy with
    the same workspace size, so the same values bit for bit (``tests/test_kinematics.py``).
    """
    m, n = jac.shape
    minmn = min(m, n)
    lwork = max(3 * minmn + max(m, n), 5 * minmn, 1)
    if floats.size < minmn + 2 + m * n + lwork or ints.size < 8:
        raise ValueError("SVD scratch too small for this matrix: make it with SvdScratch.for_shape")
    a = minmn + 2  # floats: s (minmn), u and vt (unreferenced: no vectors), a, work
    for j in range(n):
        for i in range(m):
            floats[a + i + j * m] = jac[i, j]
    ints[0], ints[1], ints[2], ints[3], ints[4], ints[5], ints[6] = m, n, m, 1, 1, lwork, 0
    ints[7] = 78  # "N" (jobu, jobvt): singular values only
    f, i = floats.ctypes.data, ints.ctypes.data
    job = i + 28
    dgesvd(job, job, i, i + 4, f + a * 8, i + 8, f, f + minmn * 8, i + 12,
           f + (minmn + 1) * 8, i + 16, f + (a + m * n) * 8, i + 20, i + 24)  # fmt: skip
    if ints[6] != 0:
        return 0
    for k in range(minmn):
        if not math.isfinite(floats[k]):
            return 0
    return minmn


@compiled("UniTuple(float64, 3)(float64[:, :], float64[:], int32[:])")
def _metrics(jac, floats, ints):
    """(cond, sigma_min, manipulability) of ``jac``; (inf, 0, 0) if its SVD fails."""
    k = _singular_values(jac, floats, ints)
    if k == 0:
        return math.inf, 0.0, 0.0
    s_min = floats[k - 1]
    cond = floats[0] / s_min if s_min > 0.0 else math.inf
    product = 1.0
    for j in range(k):
        product *= floats[j]
    return cond, s_min, product


@compiled("float64(float64[:, :], float64[:], int32[:])")
def _cond(jac, floats, ints):
    """cond(``jac``), inf if its SVD fails or it is singular."""
    k = _singular_values(jac, floats, ints)
    if k == 0 or floats[k - 1] <= 0.0:
        return math.inf
    return floats[0] / floats[k - 1]


def jacobian_metrics(jac_world: np.ndarray, scratch: SvdScratch | None = None) -> JacobianMetrics:
    """Compute cond(J), sigma_min and manipulability from one SVD of ``jac_world``."""
    if scratch is None:
        scratch = SvdScratch.for_shape(*jac_world.shape)
    return JacobianMetrics(*_metrics(jac_world, *scratch))


@compiled(
    "float64(intp, intp, float64[:], float64[::1], intp[:], float64[:], intc, float64[:, ::1],"
    " intp[:], float64[:], int32[:])"
)
def cond_after(model, data, qpos_now, qpos, qpos_arm, dq_arm, site, jac, dof_arm, floats, ints):
    """The cond of the TCP Jacobian after an arm displacement ``dq_arm`` [rad] from
    ``qpos_now``, on a scratch ``MjData`` (``data``, ``model``: the structs' addresses;
    ``qpos``: its qpos): ``mj_kinematics``, ``mj_comPos`` and ``mj_jacSite`` into ``jac``
    (6, nv), then ``dof_arm``'s columns' cond. The bindings' calls, made from compiled
    code: the singularity look-ahead runs this 2-3 times on a step near a singularity.
    ``qpos`` (nq) and ``jac`` must be the scratch's own and C-ordered (MuJoCo writes them).
    """
    if jac.shape[0] != 6 or qpos.size != qpos_now.size:
        raise ValueError("cond_after takes the scratch MjData's qpos and a (6, nv) Jacobian")
    for k in range(qpos.size):
        qpos[k] = qpos_now[k]
    for k in range(qpos_arm.size):
        qpos[qpos_arm[k]] += dq_arm[k]
    mj_kinematics(model, data)
    mj_comPos(model, data)
    address = jac.ctypes.data
    mj_jacSite(model, data, address, address + 3 * jac.shape[1] * 8, site)
    return _cond(jac[:, dof_arm], floats, ints)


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
