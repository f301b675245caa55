"""A ``mink.Configuration`` that computes each frame Jacobian once per configuration (a
site's in one compiled call) and integrates a velocity in one compiled call.
"""

from __future__ import annotations

import mink
import mujoco
import numpy as np
from numba import types

from tasks.jit import (
    MATRIX,
    VECTOR,
    compiled,
    fmuladd,
    mj_comPos,
    mj_integratePos,
    mj_jacSite,
    mj_kinematics,
    mj_makeConstraint,
)


@compiled(
    types.boolean(
        types.intp, types.intp, types.intp, types.int64, types.boolean, VECTOR, types.float64
    )
)
def _integrate(model, data, qpos, nv, constrained, qvel, dt):
    """The work of mink's ``integrate_inplace`` on the structs (``model``, ``data``: their
    addresses; ``qpos``: the address of ``data``'s; ``nv``: the model's):
    ``mj_integratePos``, then ``mj_kinematics``, ``mj_comPos`` and, where the model has
    equality constraints (``constrained``), ``mj_makeConstraint``: the calls
    ``Configuration.update`` makes. False (nothing done) if ``qvel`` is not nv long.
    """
    if qvel.size != nv:
        return False
    mj_integratePos(model, qpos, qvel.ctypes.data, dt)
    mj_kinematics(model, data)
    mj_comPos(model, data)
    if constrained:
        mj_makeConstraint(model, data)
    return True


@compiled(types.void(types.intp, types.intp, types.intc, MATRIX, MATRIX, MATRIX))
def _site_body_jacobian(model, data, site, site_xmat, scratch, out):
    """The body Jacobian of ``site`` as mink computes it, into ``out`` (6, nv):
    ``mj_jacSite`` into ``scratch`` (6, nv), then the product with the adjoint of the
    site's inverse rotation, ``[[R^T, 0], [0, R^T]]``, as numpy's matmul computes it (each
    entry a fused multiply-add over the six terms in order, the zero blocks' too: BLAS's
    bits here, tested). ``model``, ``data``: the structs' addresses; ``site_xmat``: the
    data's.
    """
    nv = scratch.shape[1]
    if scratch.shape[0] != 6 or out.shape[0] != 6 or out.shape[1] != nv:
        raise ValueError("the site Jacobian takes (6, nv) scratch and output arrays")
    if not 0 <= site < site_xmat.shape[0]:
        raise ValueError("no such site")
    address = scratch.ctypes.data
    mj_jacSite(model, data, address, address + 3 * nv * 8, site)
    for block in range(2):
        for i in range(3):
            for j in range(nv):
                total = 0.0
                for k in range(6):
                    a = site_xmat[site, (k % 3) * 3 + i] if k // 3 == block else 0.0
                    total = fmuladd(a, scratch[k, j], total)
                out[block * 3 + i, j] = total


class CachedConfiguration(mink.Configuration):
    """``mink.Configuration`` whose frame Jacobians are cached until the next ``update``.

    The QP's frame task and the step metrics then share one ``mj_jacSite`` call.
    Callers must not modify a returned Jacobian.
    """

    def __init__(self, model: mujoco.MjModel, q: np.ndarray | None = None):
        super().__init__(model, q)
        self._make_views()
        self._jac_scratch = np.empty((6, model.nv))

    def _make_views(self) -> None:
        """The structs' addresses and the view of the sites' frames (a copy's are its
        own: made again on unpickling).
        """
        self._addresses = (
            self.model._address,
            self.data._address,
            self.data.qpos.ctypes.data,
            self.model.nv,
            self.model.neq > 0,
        )
        self._site_xmat = self.data.site_xmat

    def __setstate__(self, state: dict) -> None:
        # copy.deepcopy and pickle give the copy its own structs: their addresses again.
        self.__dict__.update(state)
        self._make_views()

    def update(self, q: np.ndarray | None = None) -> None:
        """Run forward kinematics and forget cached Jacobians."""
        self._jac_cache: dict[tuple[str | int, str], np.ndarray] = {}
        super().update(q)

    def integrate_inplace(self, velocity: np.ndarray, dt: float) -> None:
        """Integrate ``velocity`` (nv,) [rad/s, m/s] over ``dt`` [s] as mink does, its
        bindings' four calls made from one compiled call (the same C functions on
        the same numbers); a velocity that is not a contiguous float64 vector of nv
        entries takes mink's own path (and its errors).
        """
        self._jac_cache = {}
        try:
            if _integrate(*self._addresses, velocity, float(dt)):
                return
        except TypeError:  # numba's dispatch refused the array: any other layout or type
            pass
        super().integrate_inplace(velocity, dt)

    def get_frame_jacobian(self, frame_name: str | int, frame_type: str) -> np.ndarray:
        """Body Jacobian of a frame (see ``mink.Configuration``), cached; a site's from
        one compiled call (the same numbers as mink's).
        """
        key = (frame_name, frame_type)
        jac = self._jac_cache.get(key)
        if jac is None:
            if frame_type == "site":
                site = self._resolve_frame_id(frame_name, frame_type)  # mink's checks
                jac = np.empty((6, self.model.nv))
                model, data = self._addresses[:2]
                _site_body_jacobian(model, data, site, self._site_xmat, self._jac_scratch, jac)
            else:
                jac = super().get_frame_jacobian(frame_name, frame_type)
            self._jac_cache[key] = jac
        return jac
