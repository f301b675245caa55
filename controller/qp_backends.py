"""QP solver backends for :class:`~controller.arm_qp.ArmQP`.

- ``daqp``: DAQP called directly (bounds as simple bounds).
- ``osqp``: one persistent ``osqp.OSQP`` per controller: the sparsity pattern fixed
  at setup, only values and bounds updated each step, warm-started from the last
  solution (through qpsolvers OSQP would be rebuilt every call).
- any other qpsolvers backend name (quadprog, proxqp, ...): through ``qpsolvers.solve_qp``.

Every backend returns the minimiser or None; solver exceptions become None.
"""

from __future__ import annotations

import daqp
import numpy as np
import osqp
import qpsolvers
from scipy import sparse

from .arm_qp import ArmQP
from .exceptions import InvalidParameterError

OSQP_SETTINGS = {
    "eps_abs": 1e-7,
    "eps_rel": 1e-7,
    "polishing": False,  # its C code prints on every call; tight eps suffice (tests)
    "max_iter": 4000,
    "verbose": False,
    "warm_starting": True,
    "check_termination": 5,
}
"""Tight enough that OSQP holds the joint limits to 1e-6 rad (tests)."""


class QPBackend:
    """Base: solve an ArmQP; None on failure."""

    name = "base"

    def reset(self) -> None:
        """Forget warm-start state."""

    def solve(self, qp: ArmQP) -> np.ndarray | None:
        """Solve; any solver exception or non-finite answer is a failure (None)."""
        try:
            x = self._solve(qp)
        except Exception:
            return None
        if x is None or not np.isfinite(x).all():
            return None
        return x

    def _solve(self, qp: ArmQP) -> np.ndarray | None:
        raise NotImplementedError


class DaqpBackend(QPBackend):
    """DAQP, a dual active-set solver; exact on these small dense QPs."""

    name = "daqp"

    def _solve(self, qp: ArmQP) -> np.ndarray | None:
        n = len(qp.c)
        if qp.G is None:
            A, upper, lower = np.zeros((0, n)), qp.ub, qp.lb
        else:
            A = qp.G
            upper = np.concatenate([qp.ub, qp.h])
            lower = np.concatenate([qp.lb, np.full(len(qp.h), -1e30)])
        x, _, exitflag, _ = daqp.solve(qp.H, qp.c, A, upper, lower)
        return np.asarray(x) if exitflag > 0 else None


class OsqpBackend(QPBackend):
    """A persistent, warm-started OSQP solver."""

    name = "osqp"

    def __init__(self, **settings: object) -> None:
        self.settings = {**OSQP_SETTINGS, **settings}
        self._solver = None
        self._shape: tuple[int, int] | None = None
        self.setups = 0

    def reset(self) -> None:
        """Drop the solver: the next solve sets it up again (cold start)."""
        self._solver = None
        self._shape = None

    def _setup(self, qp: ArmQP) -> None:
        n = len(qp.c)
        m_rows = 0 if qp.G is None else qp.G.shape[0]
        rows, cols = np.triu_indices(n)
        order = np.lexsort((rows, cols))  # CSC order: by column, then row
        self._p_rows, self._p_cols = rows[order], cols[order]
        P = sparse.csc_matrix(
            (qp.H[self._p_rows, self._p_cols], (self._p_rows, self._p_cols)), shape=(n, n)
        )
        A_dense = np.eye(n) if qp.G is None else np.vstack([np.eye(n), np.ones((m_rows, n))])
        A = sparse.csc_matrix(A_dense)
        self._a_rows, self._a_cols = A.nonzero()
        a_order = np.lexsort((self._a_rows, self._a_cols))
        self._a_rows, self._a_cols = self._a_rows[a_order], self._a_cols[a_order]
        lower, upper = self._bounds(qp)
        solver = osqp.OSQP()
        solver.setup(P, qp.c, A, lower, upper, **self.settings)
        if qp.G is not None:
            solver.update(Ax=self._a_values(qp))
        self._solver, self._shape = solver, (n, m_rows)
        self.setups += 1

    def _bounds(self, qp: ArmQP) -> tuple[np.ndarray, np.ndarray]:
        if qp.G is None:
            return qp.lb, qp.ub
        return (np.concatenate([qp.lb, np.full(len(qp.h), -np.inf)]), np.concatenate([qp.ub, qp.h]))

    def _a_values(self, qp: ArmQP) -> np.ndarray:
        n = len(qp.c)
        A = np.vstack([np.eye(n), qp.G])
        return A[self._a_rows, self._a_cols]

    def _solve(self, qp: ArmQP) -> np.ndarray | None:
        shape = (len(qp.c), 0 if qp.G is None else qp.G.shape[0])
        if self._solver is None or shape != self._shape:
            self._setup(qp)
        else:
            lower, upper = self._bounds(qp)
            kwargs = {"Px": qp.H[self._p_rows, self._p_cols], "q": qp.c, "l": lower, "u": upper}
            if qp.G is not None:
                kwargs["Ax"] = self._a_values(qp)
            self._solver.update(**kwargs)
        result = self._solver.solve(raise_error=False)
        status = result.info.status_val
        if status not in (1, 2):  # solved, solved inaccurate
            self._solver.warm_start(x=np.zeros(len(qp.c)))
            return None
        return result.x


class QpsolversBackend(QPBackend):
    """Any qpsolvers backend through ``qpsolvers.solve_qp``."""

    def __init__(self, solver: str, **settings: object) -> None:
        self.name = solver
        self.settings = settings

    def _solve(self, qp: ArmQP) -> np.ndarray | None:
        return qpsolvers.solve_qp(
            qp.H, qp.c, qp.G, qp.h, lb=qp.lb, ub=qp.ub, solver=self.name, **self.settings
        )


def make_backend(solver: str) -> QPBackend:
    """The backend for a solver name; lists the installed ones if it is unknown."""
    if solver not in qpsolvers.available_solvers:
        raise InvalidParameterError(
            f"QP solver {solver!r} is not installed; available: "
            f"{', '.join(sorted(qpsolvers.available_solvers))}"
        )
    if solver == "daqp":
        return DaqpBackend()
    if solver == "osqp":
        return OsqpBackend()
    return QpsolversBackend(solver)
