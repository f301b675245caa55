r"""Contact normal Jacobian rows of many geom pairs at once.

mink's ``compute_contact_normal_jacobian`` builds one pair's row from two ``mj_jac``
calls, one at each witness point. A point Jacobian is linear in the point: for a body
``b`` with origin ``x_b`` and a point ``p`` attached to it,

.. math::

    J_p(p) = J_p(x_b) - [p - x_b]_\times J_r

(``mj_jac``'s columns are ``axis x (p - anchor)`` and ``axis``), so

.. math::

    n^T J_p(p) = n^T J_p(x_b) + ((p - x_b) \times n)^T J_r .

With the translational and rotational Jacobians of each body involved computed once,
every pair's row is a few batched products: the same row as mink's up to rounding
(tested to 1e-12), in one ``mj_jacBody`` per body instead of two ``mj_jac`` per pair.
"""

from __future__ import annotations

import mujoco
import numpy as np

MIN_NORM = mujoco.mjMINVAL
"""Below this witness-point separation the normal is (1, 0, 0), as ``mju_normalize3``."""


_CROSS = np.zeros((9, 3))
"""(a x b)_i = sum_jk a_j b_k eps_ijk: the outer product a b^T (flattened) times this."""
for _i, _j, _k in ((0, 1, 2), (1, 2, 0), (2, 0, 1)):
    _CROSS[3 * _j + _k, _i], _CROSS[3 * _k + _j, _i] = 1.0, -1.0
_SIDE_SIGN = np.array([-1.0, 1.0])[None, :, None]
"""Row = side 2's term minus side 1's."""


class ContactRows:
    """Rows ``n^T (J(p2) - J(p1))`` of pairs of geoms, with ``n`` from ``p1`` to ``p2``.

    The body Jacobians are kept for the configuration they were computed at (the limits
    of one robot share one instance: a body in pairs of both, or a re-solve within the
    step, costs no second ``mj_jac``).
    """

    def __init__(self, model: mujoco.MjModel, bodies: np.ndarray):
        """``bodies``: every body whose geoms may appear in a pair (world included)."""
        self.model = model
        bodies = np.unique(np.asarray(bodies, dtype=int))
        self._row_of = np.full(model.nbody, -1)
        self._row_of[bodies] = np.arange(len(bodies))
        self._jac = np.empty((len(bodies), 6, model.nv))
        """Per body: [jacp; jacr] at the body's origin."""
        self._views = {int(b): (self._jac[i, :3], self._jac[i, 3:]) for i, b in enumerate(bodies)}
        self._fresh = np.zeros(len(bodies), dtype=bool)
        """Which rows of ``_jac`` hold the Jacobian at ``_qpos`` of ``_data``."""
        self._data: mujoco.MjData | None = None
        self._qpos = b""

    def rows(
        self,
        data: mujoco.MjData,
        bodies: np.ndarray,
        fromto: np.ndarray,
        sign: np.ndarray | None = None,
    ) -> np.ndarray:
        """(k, nv) rows for witness points ``fromto`` (k, 6): ``p1 = fromto[:, :3]`` on a
        geom of body ``bodies[:, 0]``, ``p2 = fromto[:, 3:]`` on one of ``bodies[:, 1]``;
        each row times ``sign`` (k,) if given.
        """
        model, jac, xpos = self.model, self._jac, data.xpos
        qpos = data.qpos.tobytes()
        if data is not self._data or qpos != self._qpos:
            self._data, self._qpos = data, qpos
            self._fresh[:] = False
        at = self._row_of[bodies]  # (k, 2) rows of _jac
        fresh = self._fresh
        if not fresh[at].all():
            views = self._views
            for b in set(bodies[~fresh[at]].tolist()):
                mujoco.mj_jacBody(model, data, *views[b], b)  # at xpos[b]
            fresh[at] = True
        k = len(fromto)
        points = fromto.reshape(k, 2, 3)
        normal = points[:, 1] - points[:, 0]
        norm = np.sqrt((normal * normal).sum(axis=1))
        small = norm < MIN_NORM
        if small.any():
            norm[small] = 1.0
            normal[small] = (1.0, 0.0, 0.0)
        if sign is not None:
            norm *= sign  # the row's sign, carried by its normal
        normal /= norm[:, None]
        r = points - xpos[bodies]  # (k, 2, 3): witness point from its body's origin
        n = normal[:, None, :] * _SIDE_SIGN  # (k, 2, 3): row = side 2's term - side 1's
        weights = np.empty((k, 2, 6))
        weights[:, :, :3] = n
        weights[:, :, 3:] = (r[..., :, None] * n[..., None, :]).reshape(k, 2, 9) @ _CROSS  # r x n
        stacked = jac[at].reshape(k, 12, -1)
        return (weights.reshape(k, 1, 12) @ stacked).reshape(k, -1)
