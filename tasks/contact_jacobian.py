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

import math

import mujoco
import numpy as np

from .jit import compiled, fmuladd

MIN_NORM = mujoco.mjMINVAL
"""Below this witness-point separation the normal is (1, 0, 0), as ``mju_normalize3``."""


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
        self._root = model.body_rootid.astype(np.intp)
        roots = np.unique(self._root[1:])
        self._single_root = int(roots[0]) if len(roots) == 1 else None
        """The root of every moving body, where there is one (a single arm: each witness
        point's lever arm from one centre of mass, no gather per point; a world-side
        point's terms are zeroed by its empty chain either way)."""
        self._pair_chains = np.zeros((2, 0, model.nv))
        """Per registered pair (:meth:`add_pairs`): its two bodies' rows of ``_chain``."""
        self._pair_roots = np.zeros((2, 0), dtype=np.intp)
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
        pairs: np.ndarray | list[int],
        fromto: np.ndarray,
        sign: np.ndarray | None = None,
    ) -> np.ndarray:
        """(k, nv) rows of registered pairs (their numbers from :meth:`add_pairs`) at
        witness points ``fromto`` (k, 6): ``p1 = fromto[:, :3]`` on the pair's first body,
        ``p2 = fromto[:, 3:]`` on its second; each row times ``sign`` (k,), or (1,) for
        all, if given. ``data`` must hold ``mj_comPos``'s results.
        """
        signs = _NO_SIGN if sign is None else sign
        root = -1 if self._single_root is None else self._single_root
        out = np.empty((len(fromto), self.model.nv))
        _rows(
            fromto,
            signs,
            data.subtree_com,
            root,
            self._pair_roots,
            data.cdof,
            self._pair_chains,
            np.asarray(pairs, dtype=np.intp),  # no copy of an intp array (the limits pass one)
            out,
        )
        return out


_NO_SIGN = np.ones(1)


@compiled(
    "void(float64[:, :], float64[:], float64[:, :], intp, intp[:, :], float64[:, :],"
    " float64[:, :, :], intp[:], float64[:, :])"
)
def _rows(fromto, signs, com, root, roots, cdof, chains, pairs, out):
    """The rows of :meth:`ContactRows.rows` into ``out`` (k, nv): per pair, the unit
    normal from ``p1`` to ``p2`` times its sign (``signs`` (k,) or (1,)), then per side
    the weights ``[r x n; n]`` (``r`` from the root's centre of mass ``com[root]``, or
    each body's root's ``roots``) dotted with each dof's ``cdof``, only for the dofs of
    its ``chains``; side 2's minus side 1's.
    """
    nv = cdof.shape[0]
    for p in range(fromto.shape[0]):
        pair = pairs[p]
        n0 = fromto[p, 3] - fromto[p, 0]
        n1 = fromto[p, 4] - fromto[p, 1]
        n2 = fromto[p, 5] - fromto[p, 2]
        norm = math.sqrt(n0 * n0 + n1 * n1 + n2 * n2)
        if norm < MIN_NORM:
            norm, n0, n1, n2 = 1.0, 1.0, 0.0, 0.0
        norm *= signs[p if signs.shape[0] > 1 else 0]
        n0 /= norm
        n1 /= norm
        n2 /= norm
        for side in range(2):
            body_root = root if root >= 0 else roots[side, pair]
            r0 = fromto[p, 3 * side] - com[body_root, 0]
            r1 = fromto[p, 3 * side + 1] - com[body_root, 1]
            r2 = fromto[p, 3 * side + 2] - com[body_root, 2]
            w0 = r1 * n2 - r2 * n1
            w1 = r2 * n0 - r0 * n2
            w2 = r0 * n1 - r1 * n0
            for d in range(nv):
                # In cdof's order (angular, then linear), accumulated as BLAS does.
                t = fmuladd(w0, cdof[d, 0], 0.0)
                t = fmuladd(w1, cdof[d, 1], t)
                t = fmuladd(w2, cdof[d, 2], t)
                t = fmuladd(n0, cdof[d, 3], t)
                t = fmuladd(n1, cdof[d, 4], t)
                t = fmuladd(n2, cdof[d, 5], t)
                t *= chains[side, pair, d]  # only the dofs moving this point
                if side == 0:
                    out[p, d] = t
                else:
                    out[p, d] = t - out[p, d]
