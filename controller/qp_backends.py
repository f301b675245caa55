"""QP solver backends for the mink problem: qpsolvers' generic path and persistent ones."""

from __future__ import annotations

import numpy as np
import qpsolvers

from .exceptions import InvalidParameterError

OSQP_SETTINGS = {"eps_abs": 1e-7, "eps_rel": 1e-7, "polishing": True, "max_iter": 20000}
"""OSQP tolerances tight enough to hold joint limits to ~1e-6 rad (see tests)."""


class QPBackend:
    """Solve a ``qpsolvers.Problem``; return the minimiser or None on failure."""

    name: str = "qpsolvers"

    def __init__(self, solver: str, **settings: object):
        if solver not in qpsolvers.available_solvers:
            raise InvalidParameterError(
                f"QP solver {solver!r} is not installed; available: "
                f"{', '.join(sorted(qpsolvers.available_solvers))}"
            )
        self.solver = solver
        self.settings = settings

    def reset(self) -> None:
        """Forget warm-start state."""

    def solve(self, problem: qpsolvers.Problem) -> np.ndarray | None:
        """Solve; any solver exception or non-finite answer is a failure (None)."""
        try:
            result = qpsolvers.solve_problem(problem, solver=self.solver, **self.settings)
        except Exception:
            return None
        if not result.found or result.x is None or not np.all(np.isfinite(result.x)):
            return None
        return result.x


def make_backend(solver: str) -> QPBackend:
    """Backend for a solver name ("osqp" gets tight tolerances)."""
    if solver == "osqp":
        return QPBackend(solver, **OSQP_SETTINGS)
    return QPBackend(solver)
