"""QP solver backends for :class:`~controller.arm_qp.ArmQP`.

- ``daqp``: DAQP called directly (bounds as simple bounds).
- ``osqp``: one persistent ``osqp.OSQP`` per controller: the sparsity pattern fixed
  at setup, only values and bounds updated each step, warm-started from the last
  solution (through qpsolvers OSQP would be rebuilt every call). Each step calls the
  set-up object's compiled solver directly (see :class:`OsqpBackend`).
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

OSQP_INFTY = 1e30
"""OSQP's infinity: bounds beyond it are clipped to it (as ``OSQP.update`` does)."""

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

    def prepare(self, n: int, max_rows: int) -> None:
        """Get ready for QPs of ``n`` variables and up to ``max_rows`` rows (nothing to do
        for most backends).
        """


DAQP_SOFT = 8
"""DAQP's ``sense`` flag of a soft constraint (may be violated, as little as it can)."""


def _row_bounds(qp: ArmQP) -> tuple[np.ndarray, np.ndarray]:
    """DAQP's (upper, lower) of ``[x; G x]``: the simple bounds first, then the rows."""
    upper = np.concatenate([qp.ub, qp.h])
    lower = np.concatenate([qp.lb, np.full(len(qp.h), -1e30)])
    return upper, lower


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
            upper, lower = _row_bounds(qp)
        x, _, exitflag, _ = daqp.solve(qp.H, qp.c, A, upper, lower)
        return np.asarray(x) if exitflag > 0 else None


class DaqpSoftRows(DaqpBackend):
    """DAQP with the bounds hard and the ``G x <= h`` rows soft: where the rows cannot
    all hold within the bounds, the minimiser that violates them least. No rows: None.
    """

    name = "daqp-soft-rows"

    def _solve(self, qp: ArmQP) -> np.ndarray | None:
        if qp.G is None:
            return None
        sense = np.zeros(len(qp.c) + len(qp.h), dtype=np.int32)
        sense[len(qp.c) :] = DAQP_SOFT
        x, _, exitflag, _ = daqp.solve(qp.H, qp.c, qp.G, *_row_bounds(qp), sense)
        return np.asarray(x) if exitflag > 0 else None


def solve_soft_rows(qp: ArmQP) -> np.ndarray | None:
    """:class:`DaqpSoftRows` on ``qp`` (None on failure)."""
    return _SOFT_ROWS.solve(qp)


_SOFT_ROWS = DaqpSoftRows()


@dataclass
class _OsqpProblem:
    """One set-up OSQP solver for a given row count, with its CSC value orders."""

    solver: osqp.OSQP
    compiled: object
    """The solver's compiled core (osqp >= 1: ``OSQP._solver``, an ``OSQPSolver``)."""
    a_rows: np.ndarray
    a_cols: np.ndarray
    A: np.ndarray
    """Dense [I; G] buffer the values are read from."""
    Ax: np.ndarray
    """``A``'s values in CSC order (constant while there are no G rows)."""


def _placeholder_qp(n: int, m: int) -> ArmQP:
    """A QP of the given shape to set a solver up with (each step sends its own data)."""
    G = np.zeros((m, n)) if m else None
    h = np.ones(m) if m else None
    return ArmQP(np.eye(n), np.zeros(n), -np.ones(n), np.ones(n), G, h)


class OsqpBackend(QPBackend):
    """Persistent, warm-started OSQP solvers, one per constraint row count.

    The row limits' rows (collision pairs in range) come and go, and OSQP's sparsity
    pattern is fixed at setup: each row count gets its own solver, set up the first time
    it occurs and afterwards only updated (a new setup at every change of the row count
    was the osqp variant's p99 of ~1.1 ms; one solver padded to the largest count made
    every solve slower). A switch between solvers warm-starts the new one from the last
    solution.

    Per step the backend calls the set-up solver's compiled core (``update_data_vec``,
    ``update_data_mat``, ``solve``, ``solution.x``, ``info.status_val``), the calls
    ``OSQP.update`` and ``OSQP.solve`` make, without their Python bookkeeping (the
    caches for OSQP's derivatives, a namespace of every info field, per call): 13 us of
    a 35 us solve on the Panda, for the same iterates (bit-identical steps). ``A``'s values
    are sent every step even without collision rows: OSQP rescales ``P`` and ``A``
    together on an update.
    """

    name = "osqp"

    def __init__(self, **settings: object) -> None:
        self.settings = {**OSQP_SETTINGS, **settings}
        self._problems: dict[tuple[int, int], _OsqpProblem] = {}
        self._last: tuple[int, int] | None = None
        self._x: np.ndarray | None = None
        self._cold: set[tuple[int, int]] = set()
        """Solvers whose next solve starts cold (after a reset)."""
        self._used: set[tuple[int, int]] = set()
        """Solvers that have solved (a solver set up but never used holds no warm start)."""
        self._p_rows = self._p_cols = np.zeros(0, dtype=int)
        """CSC order of the Hessian's upper triangle (for the variable count set up)."""
        self.setups = 0

    def reset(self) -> None:
        """Forget the warm starts: each solver's next solve starts cold (the set-up
        solvers are kept: setting one up costs ~1 ms).
        """
        self._cold = set(self._used)
        self._last = self._x = None

    def prepare(self, n: int, max_rows: int) -> None:
        """Set up the solvers for 0 to ``max_rows`` rows now (about 0.6 ms each), not at a
        count's first step: measured on the Panda's bench stream, the first step at each
        new count of collision rows took 0.6-0.8 ms instead of 40-90 us.
        """
        for m in range(max_rows + 1):
            if (n, m) not in self._problems:
                self._problems[(n, m)] = self._setup(_placeholder_qp(n, m), n, m)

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
        solver = osqp.OSQP()
        lower, upper = self._bounds(qp)
        solver.setup(P, qp.c, A, lower, upper, **self.settings)
        self.setups += 1
        a_rows, a_cols = a_rows[a_order], a_cols[a_order]
        A_dense = np.vstack([np.eye(n), np.zeros((m, n))])
        return _OsqpProblem(
            solver, solver._solver, a_rows, a_cols, A_dense, A_dense[a_rows, a_cols]
        )

    @staticmethod
    def _bounds(qp: ArmQP) -> tuple[np.ndarray, np.ndarray]:
        """(lower, upper) of ``[x; G x]``, clipped to OSQP's infinity."""
        if qp.G is None:
            lower, upper = qp.lb, qp.ub
        else:
            lower = np.concatenate([qp.lb, np.full(len(qp.h), -np.inf)])
            upper = np.concatenate([qp.ub, qp.h])
        return np.maximum(lower, -OSQP_INFTY), np.minimum(upper, OSQP_INFTY)

    def _solve(self, qp: ArmQP) -> np.ndarray | None:
        n = len(qp.c)
        key = (n, 0 if qp.G is None else len(qp.h))
        problem = self._problems.get(key)
        if problem is None:
            problem = self._problems[key] = self._setup(qp, *key)
        compiled = problem.compiled
        lower, upper = self._bounds(qp)
        compiled.update_data_vec(q=qp.c, l=lower, u=upper)
        if key[1]:
            problem.A[n:] = qp.G
            problem.Ax = problem.A[problem.a_rows, problem.a_cols]
        compiled.update_data_mat(
            P_x=qp.H[self._p_rows, self._p_cols], P_i=None, A_x=problem.Ax, A_i=None
        )
        if key in self._cold:
            self._cold.discard(key)
            problem.solver.warm_start(x=np.zeros(n), y=np.zeros(n + key[1]))
        elif key != self._last and self._x is not None and len(self._x) == n:
            problem.solver.warm_start(x=self._x)
        self._last = key
        self._used.add(key)
        compiled.solve()
        if compiled.info.status_val not in (1, 2):  # solved, solved inaccurate
            problem.solver.warm_start(x=np.zeros(n))
            self._x = None
            return None
        self._x = x = compiled.solution.x
        return x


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
