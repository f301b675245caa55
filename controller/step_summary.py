"""A step's scalar measures after its move, in one compiled call.

``StepResult``'s limit margin, velocity ratio and tracking errors took seven numpy and
MuJoCo binding calls on a few floats each; compiled, every controller's step counts 35 k
instructions fewer (Panda: DLS 352 -> 317 k, QP core 506 -> 471 k). :func:`step_summary`
makes the same computations in one loop and calls the same MuJoCo functions
(``mju_dist3``, ``mju_mat2Quat``, ``mju_subQuat``, ``mju_norm3``) on the same numbers, so
it gives the same bits.
"""

from __future__ import annotations

from numba import types

from tasks.jit import (
    INDICES,
    MATRIX,
    VECTOR,
    VECTOR_IN,
    compiled,
    minimum,
    mju_dist3,
    mju_mat2Quat,
    mju_norm3,
    mju_subQuat,
)

SCRATCH = 3
"""Floats of :func:`step_summary`'s scratch: the rotation vector between the target and
the TCP."""


@compiled(
    types.UniTuple(types.float64, 4)(
        VECTOR_IN, INDICES, VECTOR_IN, VECTOR_IN, VECTOR_IN, INDICES, VECTOR_IN, VECTOR_IN,
        VECTOR_IN, MATRIX, MATRIX, types.int64, VECTOR, VECTOR, VECTOR, VECTOR,
    )
)  # fmt: skip
def step_summary(
    qpos, qpos_idx, q_min, q_max, qdot, dof_idx, inv_v_max, target_p, target_quat,
    site_xpos, site_xmat, site, quat_tcp, scratch, margins, target_wxyz_xyz,
):  # fmt: skip
    """(smallest joint-limit margin [rad], max |qdot_i| / v_max_i, TCP-to-target distance
    [m], TCP-to-target angle [rad]) after a step.

    Writes each arm joint's margin into ``margins`` (n,), the TCP's orientation (wxyz)
    into ``quat_tcp`` (4,) and the target as mink's ``wxyz_xyz`` into ``target_wxyz_xyz``
    (7,); ``scratch``: :data:`SCRATCH` floats. The smallest and the
    largest are the first such, as Python's ``min`` and ``max`` of the lists pick them.
    """
    smallest = 0.0
    for i in range(len(qpos_idx)):
        q = qpos[qpos_idx[i]]
        margins[i] = minimum(q - q_min[i], q_max[i] - q)
        if i == 0 or margins[i] < smallest:
            smallest = margins[i]
    ratio = 0.0
    for i in range(len(dof_idx)):
        r = abs(qdot[dof_idx[i]] * inv_v_max[i])
        if i == 0 or r > ratio:
            ratio = r
    for k in range(4):
        target_wxyz_xyz[k] = target_quat[k]
    for k in range(3):
        target_wxyz_xyz[4 + k] = target_p[k]
    at, rotvec = target_wxyz_xyz.ctypes.data, scratch.ctypes.data
    distance = mju_dist3(at + 4 * 8, site_xpos.ctypes.data + site * 3 * 8)
    mju_mat2Quat(quat_tcp.ctypes.data, site_xmat.ctypes.data + site * 9 * 8)
    mju_subQuat(rotvec, at, quat_tcp.ctypes.data)
    return smallest, ratio, distance, mju_norm3(rotvec)
