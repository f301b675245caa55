"""Compiled inner loops: numba's ``njit`` as this package uses it, a fused multiply-add,
MuJoCo's C distance query.

A collision step with a few dozen pairs in range spent most of its time in the costs
of Python's and numpy's calls, not in arithmetic (measured on the Panda's 32 pairs:
4.5 k instructions for each ``mj_geomDistance`` call through the bindings, 1.5 k of them
MuJoCo's own work). The broadphase, the distance queries, the rows' batch and the bounds
are loops (``tasks.collision``, ``tasks.contact_jacobian``), compiled for their
signatures when those modules are imported and cached beside the sources (or in numba's
user cache where those are read-only); the queries call MuJoCo's C function on the
bindings' own structs (``_address``), the same function the bindings call.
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
from numba.extending import intrinsic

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


def _c_function(library: ctypes.CDLL, name: str, signature) -> types.ExternalFunction:
    """``library``'s C function ``name`` for compiled code, bound by name (as numba's
    cache stores it) to its address in the loaded library.
    """
    llvm.add_symbol(name, ctypes.cast(getattr(library, name), ctypes.c_void_p).value)
    return types.ExternalFunction(name, signature)


mj_geomDistance = _c_function(
    _mujoco_library(),
    "mj_geomDistance",
    types.float64(types.intp, types.intp, types.intc, types.intc, types.float64, types.intp),
)
"""``mj_geomDistance(m, d, geom1, geom2, distmax, fromto)`` [m] in C, for compiled loops:
the structs and ``fromto`` (6 doubles, or 0 for none) as addresses."""
