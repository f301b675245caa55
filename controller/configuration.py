"""A ``mink.Configuration`` that computes each frame Jacobian once per configuration."""

from __future__ import annotations

import mink
import numpy as np


class CachedConfiguration(mink.Configuration):
    """``mink.Configuration`` whose frame Jacobians are cached until the next ``update``.

    The QP's frame task and the step metrics then share one ``mj_jacSite`` call.
    Callers must not modify a returned Jacobian.
    """

    def update(self, q: np.ndarray | None = None) -> None:
        """Run forward kinematics and forget cached Jacobians."""
        self._jac_cache: dict[tuple[str | int, str], np.ndarray] = {}
        super().update(q)

    def get_frame_jacobian(self, frame_name: str | int, frame_type: str) -> np.ndarray:
        """Body Jacobian of a frame (see ``mink.Configuration``), cached."""
        key = (frame_name, frame_type)
        jac = self._jac_cache.get(key)
        if jac is None:
            jac = super().get_frame_jacobian(frame_name, frame_type)
            self._jac_cache[key] = jac
        return jac
