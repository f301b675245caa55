"""Compiled inner loops: numba's ``njit`` as this package uses it, numpy's float maximum
and minimum, a fused multiply-add, MuJoCo's C functions, LAPACK's ``dgesvd``.

A collision step with a few dozen pairs in range spent most of its time in the costs
of Python's and numpy's calls, not in arithmetic (measured on the Panda's 32 pairs:
4.5 k instructions for each ``mj_geomDistance`` call through the bindings, 1.5 k of them
MuJoCo's own work). The broadphase, the distance queries, the rows' batch and the bounds
are loops (``tasks.collision``, ``tasks.contact_jacobian``), as are the acceleration
limit's box and the QP's variable bounds (``tasks.acceleration_limit``,
``controller.arm_qp``: numpy's calls on seven floats cost 86 k instructions a step on the
Panda and 476 k on the FR3, the loops 37 k), compiled for their
signatures when those modules are imported and cached beside the sources (or in numba's
user cache where those are read-only); the queries call MuJoCo's C function on the
bindings' own structs (``_address``), the same function the bindings call. The
conditioning metrics and the singularity look-ahead (``controller.kinematics``) call
MuJoCo's kinematics and scipy's LAPACK ``dgesvd`` the same way (a look-ahead through the
bindings, f2py and numpy's copies: 92 k instructions; compiled: 71 k, most of it LAPACK's
own work on the 6x7 SVD, about 38 k). So are the rest of the look-ahead's arithmetic
(``controller.singularity``: its damped-inverse step, 59 -> 17 k a call through numpy's
products and f2py's ``dposv``, and the command in the Jacobian's frame;
``tasks.acceleration_limit.braking_displacement``: the stopping displacement, 30 -> 7 k)
and the presolve's test of which collision rows the bounds imply (``controller.arm_qp``:
about 70 -> 20 k a collision step).
"""

from __future__ import annotations

import ctypes
import glob
import os

import llvmlite.binding as llvm
import mujoco
import numba
from llvmlite import ir
from numba import types
from numba.extending import get_cython_function_address, intrinsic

njit = numba.njit(cache=True, nogil=True)
"""``numba.njit`` with the on-disk cache (IEEE arithmetic: no fastmath), compiled on
first call (for tests and the bench; the controller's loops use :func:`compiled`)."""


def compiled(signature: str):
    """``numba.njit`` for ``signature``, compiled (or loaded from the cache) when the
    module defining it is imported: never in a control step (a first call would take
    0.3 s there, measured in a soak's first collision evaluation).
    """
    return numba.njit(signature, cache=True, nogil=True)


@intrinsic
def fmuladd(typingctx, a, b, c):
    """``a * b + c`` fused where the CPU has an FMA unit (one rounding), as BLAS's
    kernels accumulate a dot product; else a product and a sum (LLVM's ``fmuladd``).
    """
    sig = types.float64(types.float64, types.float64, types.float64)

    def codegen(context, builder, signature, args):
        double = ir.DoubleType()
        fnty = ir.FunctionType(double, [double, double, double])
        fn = builder.module.declare_intrinsic("llvm.fmuladd", [double], fnty)
        return builder.call(fn, args)

    return sig, codegen


def _mujoco_library() -> ctypes.CDLL:
    """The C library the bindings load (a second load of the same file is the same one)."""
    for folder in mujoco.__path__:
        for pattern in ("libmujoco.so*", "libmujoco*.dylib", "mujoco.dll"):
            found = sorted(glob.glob(os.path.join(folder, pattern)))
            if found:
                library = ctypes.CDLL(found[0])
                if library.mj_version() != mujoco.mj_version():
                    break
                return library
    raise ImportError(
        f"MuJoCo's C library {mujoco.mj_versionString()} was not found beside its Python "
        f"bindings in {list(mujoco.__path__)}: reinstall mujoco (pip install --force-reinstall mujoco)"
    )


def _bind(name: str, address: int, signature) -> types.ExternalFunction:
    """The C function at ``address`` for compiled code, bound by ``name`` (as numba's
    cache stores it): bound again at each import, before any cached code is loaded.
    """
    llvm.add_symbol(name, address)
    return types.ExternalFunction(name, signature)


def _c_function(library: ctypes.CDLL, name: str, signature) -> types.ExternalFunction:
    """``library``'s C function ``name`` for compiled code."""
    return _bind(name, ctypes.cast(getattr(library, name), ctypes.c_void_p).value, signature)


VECTOR_IN = types.Array(types.float64, 1, "A", readonly=True)
"""A float64 vector a compiled loop only reads: any layout, writable or not (a robot's
read-only limits, a view of a row), so no caller's array is refused at the call."""
VECTOR = types.float64[::1]
"""A contiguous float64 vector (an output, or one passed to C by its address)."""
INDICES = types.int64[::1]
"""Contiguous int64 indices (qpos or dof addresses)."""
MATRIX = types.float64[:, ::1]
"""A C-ordered float64 matrix."""
MATRIX_IN = types.Array(types.float64, 2, "A", readonly=True)
"""A float64 matrix a compiled loop only reads, any layout (a column selection's view)."""


@compiled("f8(f8, f8)")
def maximum(a, b):
    """``np.maximum`` of two floats, for compiled loops (NaN propagates)."""
    return a if a > b or a != a else b


@compiled("f8(f8, f8)")
def minimum(a, b):
    """``np.minimum`` of two floats, for compiled loops (NaN propagates)."""
    return a if a < b or a != a else b


@compiled(types.void(MATRIX, types.float64))
def add_to_diagonal(matrix, value):
    """``matrix[i, i] += value`` for every ``i`` (numpy's in-place add on a strided view of
    the diagonal cost 10 k instructions on a 7x7 matrix).
    """
    for i in range(min(matrix.shape[0], matrix.shape[1])):
        matrix[i, i] += value


_MUJOCO = _mujoco_library()
_ADDRESS = types.intp
"""A pointer, as compiled code passes one: ``array.ctypes.data`` or a struct's ``_address``
(the array owned by the caller, so that it outlives the call)."""

mj_geomDistance = _c_function(
    _MUJOCO,
    "mj_geomDistance",
    types.float64(_ADDRESS, _ADDRESS, types.intc, types.intc, types.float64, _ADDRESS),
)
"""``mj_geomDistance(m, d, geom1, geom2, distmax, fromto)`` [m] in C, for compiled loops:
the structs and ``fromto`` (6 doubles, or 0 for none) as addresses."""
mj_kinematics = _c_function(_MUJOCO, "mj_kinematics", types.void(_ADDRESS, _ADDRESS))
"""``mj_kinematics(m, d)``: the structs as addresses."""
mj_comPos = _c_function(_MUJOCO, "mj_comPos", types.void(_ADDRESS, _ADDRESS))
"""``mj_comPos(m, d)``: the structs as addresses."""
mj_integratePos = _c_function(
    _MUJOCO, "mj_integratePos", types.void(_ADDRESS, _ADDRESS, _ADDRESS, types.float64)
)
"""``mj_integratePos(m, qpos, qvel, dt)``: the model, ``qpos`` (nq) and ``qvel`` (nv) as
addresses."""
mj_makeConstraint = _c_function(_MUJOCO, "mj_makeConstraint", types.void(_ADDRESS, _ADDRESS))
"""``mj_makeConstraint(m, d)``: the structs as addresses."""
mj_jacSite = _c_function(
    _MUJOCO, "mj_jacSite", types.void(_ADDRESS, _ADDRESS, _ADDRESS, _ADDRESS, types.intc)
)
"""``mj_jacSite(m, d, jacp, jacr, site)``: the structs and the (3, nv) outputs as addresses."""
dgesvd = _bind(
    "scipy_cython_lapack_dgesvd",
    get_cython_function_address("scipy.linalg.cython_lapack", "dgesvd"),
    types.void(*[_ADDRESS] * 14),
)
"""LAPACK's ``dgesvd`` as scipy links it (``scipy.linalg.lapack.dgesvd`` calls the same
one): its 14 Fortran arguments, each an address."""
mju_dist3 = _c_function(_MUJOCO, "mju_dist3", types.float64(_ADDRESS, _ADDRESS))
"""``mju_dist3(pos1, pos2)`` [m]: the two 3-vectors as addresses."""
mju_mat2Quat = _c_function(_MUJOCO, "mju_mat2Quat", types.void(_ADDRESS, _ADDRESS))
"""``mju_mat2Quat(quat, mat)``: the output quaternion (4) and the 3x3 matrix (9) as addresses."""
mju_subQuat = _c_function(_MUJOCO, "mju_subQuat", types.void(_ADDRESS, _ADDRESS, _ADDRESS))
"""``mju_subQuat(res, qa, qb)``: the rotation vector (3) and the two quaternions as addresses."""
mju_norm3 = _c_function(_MUJOCO, "mju_norm3", types.float64(_ADDRESS))
"""``mju_norm3(vec)``: the 3-vector as an address."""
mju_rotVecQuat = _c_function(_MUJOCO, "mju_rotVecQuat", types.void(_ADDRESS, _ADDRESS, _ADDRESS))
"""``mju_rotVecQuat(res, vec, quat)``: the rotated 3-vector, the vector, the quaternion."""
mju_mulQuat = _c_function(_MUJOCO, "mju_mulQuat", types.void(_ADDRESS, _ADDRESS, _ADDRESS))
"""``mju_mulQuat(res, qa, qb)``: the product and the two quaternions as addresses."""
mju_normalize4 = _c_function(_MUJOCO, "mju_normalize4", types.float64(_ADDRESS))
"""``mju_normalize4(vec)``: the 4-vector normalised in place, as an address (its norm back)."""
