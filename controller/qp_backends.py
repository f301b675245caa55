"""QP solver backends for :class:`~controller.arm_qp.ArmQP`.

- ``daqp``: DAQP called directly (bounds as simple bounds).
- ``osqp``: one persistent ``osqp.OSQP`` per controller: the sparsity pattern fixed
  at setup, only values and bounds updated each step, warm-started from the last
  solution (through qpsolvers OSQP would be rebuilt every call).
- any other qpsolvers backend name (quadprog, proxqp, ...): through ``qpsolvers.solve_qp``.

Every backend returns the minimiser or None; solver exceptions become None.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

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
        if x is None or not math.isfinite(x @ x):  # any NaN or inf makes the sum so
            return None
        return x

    def _solve(self, qp: ArmQP) -> np.ndarray | None:
        raise NotImplementedError


class DaqpBackend(QPBackend):
    """DAQP, a dual active-set solver; exact on these small dense QPs."""

    name = "daqp"
    _no_rows: np.ndarray = np.zeros((0, 0))

    def _solve(self, qp: ArmQP) -> np.ndarray | None:
        n = len(qp.c)
        if qp.G is None:
            if self._no_rows.shape[1] != n:
                self._no_rows = np.zeros((0, n))
            A, upper, lower = self._no_rows, qp.ub, qp.lb
        else:
            A = qp.G
            upper = np.concatenate([qp.ub, qp.h])
            lower = np.concatenate([qp.lb, np.full(len(qp.h), -1e30)])
        x, _, exitflag, _ = daqp.solve(qp.H, qp.c, A, upper, lower)
        return np.asarray(x) if exitflag > 0 else None


@dataclass
class _OsqpProblem:
    """One set-up OSQP solver for a given row count, with its CSC value orders."""

    solver: osqp.OSQP
    a_rows: np.ndarray
    a_cols: np.ndarray
    A: np.ndarray
    """Dense [I; G] buffer the values are read from."""


class OsqpBackend(QPBackend):
    """Persistent, warm-started OSQP solvers, one per constraint row count.

    The row limits' rows (collision pairs in range) come and go, and OSQP's sparsity
    pattern is fixed at setup: each row count gets its own solver, set up the first time
    it occurs and afterwards only updated (a new setup at every change of the row count
    was the osqp variant's p99 of ~1.1 ms; one solver padded to the largest count made
    every solve slower). A switch between solvers warm-starts the new one from the last
    solution.
    """

    name = "osqp"

    def __init__(self, **settings: object) -> None:
        self.settings = {**OSQP_SETTINGS, **settings}
        self._problems: dict[tuple[int, int], _OsqpProblem] = {}
        self._last: tuple[int, int] | None = None
        self._x: np.ndarray | None = None
        self._cold: set[tuple[int, int]] = set()
        """Solvers whose next solve starts cold (after a reset)."""
        self._p_rows = self._p_cols = np.zeros(0, dtype=int)
        """CSC order of the Hessian's upper triangle (for the variable count set up)."""
        self.setups = 0

    def reset(self) -> None:
        """Forget the warm starts: each solver's next solve starts cold (the set-up
        solvers are kept: setting one up costs ~1 ms).
        """
        self._cold = set(self._problems)
        self._last = self._x = None

    def _setup(self, qp: ArmQP, n: int, m: int) -> _OsqpProblem:
        if len(self._p_rows) != n * (n + 1) // 2:
            rows, cols = np.triu_indices(n)
            order = np.lexsort((rows, cols))  # CSC order: by column, then row
            self._p_rows, self._p_cols = rows[order], cols[order]
        P = sparse.csc_matrix(
            (qp.H[self._p_rows, self._p_cols], (self._p_rows, self._p_cols)), shape=(n, n)
        )
        # The pattern from ones (a dense G may hold exact zeros that csc would drop).
        A = sparse.csc_matrix(np.vstack([np.eye(n), np.ones((m, n))]))
        a_rows, a_cols = A.nonzero()
        a_order = np.lexsort((a_rows, a_cols))
        problem = _OsqpProblem(
            osqp.OSQP(), a_rows[a_order], a_cols[a_order], np.vstack([np.eye(n), np.zeros((m, n))])
        )
        lower, upper = self._bounds(qp)
        problem.solver.setup(P, qp.c, A, lower, upper, **self.settings)
        self.setups += 1
        return problem

    @staticmethod
    def _bounds(qp: ArmQP) -> tuple[np.ndarray, np.ndarray]:
        if qp.G is None:
            return qp.lb, qp.ub
        return (np.concatenate([qp.lb, np.full(len(qp.h), -np.inf)]), np.concatenate([qp.ub, qp.h]))

    def _solve(self, qp: ArmQP) -> np.ndarray | None:
        n = len(qp.c)
        key = (n, 0 if qp.G is None else len(qp.h))
        problem = self._problems.get(key)
        if problem is None:
            problem = self._problems[key] = self._setup(qp, *key)
        if key[1]:
            problem.A[n:] = qp.G
        lower, upper = self._bounds(qp)
        problem.solver.update(
            Px=qp.H[self._p_rows, self._p_cols],
            q=qp.c,
            Ax=problem.A[problem.a_rows, problem.a_cols],
            l=lower,
            u=upper,
        )
        if key in self._cold:
            self._cold.discard(key)
            problem.solver.warm_start(x=np.zeros(n), y=np.zeros(n + key[1]))
        elif key != self._last and self._x is not None and len(self._x) == n:
            problem.solver.warm_start(x=self._x)
        self._last = key
        result = problem.solver.solve(raise_error=False)
        status = result.info.status_val
        if status not in (1, 2):  # solved, solved inaccurate
            problem.solver.warm_start(x=np.zeros(n))
            self._x = None
            return None
        self._x = result.x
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
