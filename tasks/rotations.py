"""Fast quaternion adapters for the per-step hot path (wxyz, via MuJoCo's C functions).

Public APIs take and return ``mink.SE3`` / ``mink.SO3``; these helpers only keep the
inner loop free of Python-level Lie-group objects. :func:`rotvec_quat_into` is
:func:`quat_from_rotvec` for compiled loops (the same operations: the same bits).
"""

from __future__ import annotations

import math

import mujoco
import numpy as np
from numba import types

from .jit import VECTOR, compiled


def mat_to_quat(xmat: np.ndarray, out: np.ndarray | None = None) -> np.ndarray:
    """Unit quaternion wxyz of a 3x3 rotation given as 9 row-major values (into ``out``)."""
    quat = np.empty(4) if out is None else out
    mujoco.mju_mat2Quat(quat, xmat)
    return quat


def quat_error(quat_a: np.ndarray, quat_b: np.ndarray) -> np.ndarray:
    """Rotation vector [rad] of ``R_a R_b^T`` (world axes): ``log(R_a R_b^T)``.

    ``mju_subQuat`` gives the shortest rotation in ``b``'s frame (``q_b exp(w) = q_a``);
    rotated by ``q_b`` it is the world-axes vector.
    """
    local = np.empty(3)
    mujoco.mju_subQuat(local, quat_a, quat_b)
    w = np.empty(3)
    mujoco.mju_rotVecQuat(w, local, quat_b)
    return w


def quat_angle(quat_a: np.ndarray, quat_b: np.ndarray) -> float:
    """Angle [rad] of the rotation between two orientations: ``|quat_error(a, b)|``
    (the same in either frame, so without the rotation into world axes).
    """
    local = np.empty(3)
    mujoco.mju_subQuat(local, quat_a, quat_b)
    return mujoco.mju_norm3(local)


def quat_from_rotvec(rotvec: np.ndarray) -> np.ndarray:
    """Quaternion wxyz of ``exp(rotvec)``."""
    x, y, z = rotvec.tolist()
    angle = math.sqrt(x * x + y * y + z * z)
    if angle == 0.0:
        return np.array([1.0, 0.0, 0.0, 0.0])
    s = math.sin(0.5 * angle) / angle
    return np.array([math.cos(0.5 * angle), x * s, y * s, z * s])


@compiled(types.void(types.float64, types.float64, types.float64, VECTOR, types.int64))
def rotvec_quat_into(x, y, z, out, at):
    """:func:`quat_from_rotvec` of ``(x, y, z)`` [rad] into ``out[at : at + 4]``."""
    angle = math.sqrt(x * x + y * y + z * z)
    if angle == 0.0:
        out[at], out[at + 1], out[at + 2], out[at + 3] = 1.0, 0.0, 0.0, 0.0
        return
    s = math.sin(0.5 * angle) / angle
    out[at], out[at + 1], out[at + 2], out[at + 3] = math.cos(0.5 * angle), x * s, y * s, z * s


def quat_mul(quat_a: np.ndarray, quat_b: np.ndarray) -> np.ndarray:
    """Product ``quat_a * quat_b`` (normalised)."""
    out = np.empty(4)
    mujoco.mju_mulQuat(out, quat_a, quat_b)
    mujoco.mju_normalize4(out)
    return out
