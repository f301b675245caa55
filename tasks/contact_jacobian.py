r"""Contact normal Jacobian rows of many geom pairs at once.

mink's ``compute_contact_normal_jacobian`` builds one pair's row from two ``mj_jac``
calls, one at each witness point. ``mj_jac`` itself is a sum over the dofs that move
the body: with ``cdof = [a; l]`` (``mj_comPos``'s motion of each dof, angular then
linear, at the subtree centre of mass ``c`` of the body's root), the translational
column of dof ``d`` at a point ``p`` is ``l_d + a_d x (p - c)``, so along a normal ``n``

.. math::

    n^T J_p(p)_d = [(p - c) \times n;\; n]^T \, \mathrm{cdof}_d

for the dofs in the body's chain, 0 for the others. Every pair's row is then a few
batched products over all pairs at once, with no ``mj_jac`` call at all: the same row as
mink's up to rounding (tested to 1e-12).
"""

from __future__ import annotations

import mujoco
import numpy as np

MIN_NORM = mujoco.mjMINVAL
"""Below this witness-point separation the normal is (1, 0, 0), as ``mju_normalize3``."""


_CROSS_T = np.zeros((3, 9))
"""(a x b)_i = sum_jk a_j b_k eps_ijk: this times the outer product a b^T (flattened).
Two of each row's nine terms are +-1 times a product and the rest exact zeros, so the
result is the cross product's own ``a_j b_k - a_k b_j``, rounded once."""
for _i, _j, _k in ((0, 1, 2), (1, 2, 0), (2, 0, 1)):
    _CROSS_T[_i, 3 * _j + _k], _CROSS_T[_i, 3 * _k + _j] = 1.0, -1.0


class ContactRows:
    """Rows ``n^T (J(p2) - J(p1))`` of pairs of geoms, with ``n`` from ``p1`` to ``p2``."""

    def __init__(self, model: mujoco.MjModel):
        self.model = model
        self._chain = np.zeros((model.nbody, model.nv))
        """1 where dof d moves body b (the dofs of b and its ancestors; none for the world)."""
        for body in range(1, model.nbody):
            ancestor = body
            while ancestor > 0:
                first = model.body_dofadr[ancestor]
                self._chain[body, first : first + model.body_dofnum[ancestor]] = 1.0
                ancestor = model.body_parentid[ancestor]
        self._root = model.body_rootid.copy()
        roots = np.unique(self._root[1:])
        self._single_root = int(roots[0]) if len(roots) == 1 else None
        """The root of every moving body, where there is one (a single arm: each witness
        point's lever arm from one centre of mass, no gather per point; a world-side
        point's terms are zeroed by its empty chain either way)."""
        self._pair_chains = np.zeros((2, 0, model.nv))
        """Per registered pair (:meth:`add_pairs`): its two bodies' rows of ``_chain``."""
        self._pair_roots = np.zeros((2, 0), dtype=int)
        """Per registered pair: its two bodies' roots."""

    def add_pairs(self, bodies: np.ndarray) -> int:
        """Register pairs of bodies (n, 2) for :meth:`rows`; returns the number the
        first of them has there (the others follow in order).
        """
        bodies = np.asarray(bodies, dtype=int).reshape(-1, 2)
        first = self._pair_chains.shape[1]
        self._pair_chains = np.concatenate([self._pair_chains, self._chain[bodies.T]], axis=1)
        self._pair_roots = np.concatenate([self._pair_roots, self._root[bodies.T]], axis=1)
        return first

    def rows(
        self,
        data: mujoco.MjData,
        pairs: list[int],
        fromto: np.ndarray,
        sign: np.ndarray | float | None = None,
    ) -> np.ndarray:
        """(k, nv) rows of registered pairs (their numbers from :meth:`add_pairs`) at
        witness points ``fromto`` (k, 6): ``p1 = fromto[:, :3]`` on the pair's first body,
        ``p2 = fromto[:, 3:]`` on its second; each row times ``sign`` (k,) or one number,
        if given. ``data`` must hold ``mj_comPos``'s results.
        """
        # Coordinates as rows, points as columns (xyz x side x pair): every numpy call
        # runs over all points at once instead of 3 numbers at a time.
        k = len(fromto)
        points = np.empty((6, k))
        points[...] = fromto.T  # p1's xyz, then p2's
        normal = points[3:] - points[:3]  # (3, k)
        norm = np.sqrt(np.add.reduce(normal * normal, axis=0))
        if np.minimum.reduce(norm) < MIN_NORM:
            small = norm < MIN_NORM
            norm[small] = 1.0
            normal[:, small] = ((1.0,), (0.0,), (0.0,))
        if sign is not None:
            norm *= sign  # the row's sign, carried by its normal
        normal /= norm
        # Both sides' points as 2k columns (side 1's k, then side 2's): one 2-D product.
        weights = np.empty((6, 2, k))  # [r x n; n], in cdof's order (angular, linear)
        weights[3:] = normal[:, None, :]  # each normal twice
        if self._single_root is None:
            roots = self._pair_roots.take(pairs, axis=1)  # (2, k)
            centre = data.subtree_com[roots].transpose(2, 0, 1)
        else:
            centre = data.subtree_com[self._single_root][:, None, None]
        r = np.subtract(points.reshape(2, 3, k).transpose(1, 0, 2), centre, out=np.empty((3, 2, k)))
        weights = weights.reshape(6, 2 * k)
        outer = r.reshape(3, 1, 2 * k) * weights[None, 3:]  # r_i n_j: (3, 3, 2k)
        np.matmul(_CROSS_T, outer.reshape(9, 2 * k), out=weights[:3])
        terms = (weights.T @ data.cdof.T).reshape(2, k, -1)  # (2, k, nv)
        terms *= self._pair_chains.take(pairs, axis=1)  # only the dofs moving each point
        return terms[1] - terms[0]  # side 2's minus side 1's
