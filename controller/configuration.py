"""A ``mink.Configuration`` that computes each frame Jacobian once per configuration and
integrates a velocity in one compiled call.
"""

from __future__ import annotations

import mink
import mujoco
import numpy as np
from numba import types

from tasks.jit import (
    VECTOR,
    compiled,
    mj_comPos,
    mj_integratePos,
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


class CachedConfiguration(mink.Configuration):
    """``mink.Configuration`` whose frame Jacobians are cached until the next ``update``.

    The QP's frame task and the step metrics then share one ``mj_jacSite`` call.
    Callers must not modify a returned Jacobian.
    """

    def __init__(self, model: mujoco.MjModel, q: np.ndarray | None = None):
        super().__init__(model, q)
        self._make_addresses()

    def _make_addresses(self) -> None:
        """The structs' addresses (a copy's are its own: made again on unpickling)."""
        self._addresses = (
            self.model._address,
            self.data._address,
            self.data.qpos.ctypes.data,
            self.model.nv,
            self.model.neq > 0,
        )

    def __setstate__(self, state: dict) -> None:
        # copy.deepcopy and pickle give the copy its own structs: their addresses again.
        self.__dict__.update(state)
        self._make_addresses()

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
        """Body Jacobian of a frame (see ``mink.Configuration``), cached."""
        key = (frame_name, frame_type)
        jac = self._jac_cache.get(key)
        if jac is None:
            jac = super().get_frame_jacobian(frame_name, frame_type)
            self._jac_cache[key] = jac
        return jac
