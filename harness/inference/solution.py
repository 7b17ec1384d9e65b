"""The result of one solve, whatever the back-end, with a shared status vocabulary."""

from __future__ import annotations

from dataclasses import dataclass
from typing import Literal

import numpy as np

from ..errors import UserError

Status = Literal["optimal", "inaccurate", "infeasible", "unbounded", "max_iter",
                 "time_limit", "numerical_error", "failed"]
STATUSES: tuple[str, ...] = ("optimal", "inaccurate", "infeasible", "unbounded", "max_iter",
                             "time_limit", "numerical_error", "failed")


class InferenceError(UserError, RuntimeError):
    """A solve did not reach an optimum (the message names status and solver)."""


@dataclass(frozen=True)
class Solution:
    """One solve. ``forces_n`` (N_c, 3) in N; ``objective_terms`` = (||K_eq f||_j,
    ||K_st f - b_st||_j) in N m; ``objective`` in the problem's own form (N m, or
    (N m)^2 for "squared"); residuals are the solver's own (scaled) measures."""

    status: Status
    native_status: str
    forces_n: np.ndarray
    objective: float
    objective_terms: tuple[float, float]
    iterations: int
    primal_residual: float
    dual_residual: float
    build_seconds: float
    solve_seconds: float
    solver: str
    solver_version: str
    formulation: str = ""

    @property
    def ok(self) -> bool:
        return self.status == "optimal"

    def require_optimal(self) -> "Solution":
        """Return self if optimal, else raise InferenceError."""
        if not self.ok:
            raise InferenceError(f"{self.solver} {self.solver_version} did not converge: status "
                                 f"{self.status} ({self.native_status}) after {self.iterations} "
                                 "iterations")
        return self
