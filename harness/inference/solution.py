"""The result of one solve, whatever the back-end, with a shared status vocabulary."""

from __future__ import annotations

from dataclasses import dataclass
from typing import TYPE_CHECKING, Literal, Mapping

import numpy as np

from ..errors import UserError

if TYPE_CHECKING:
    from .problem import Problem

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
    (N m)^2 for "squared"); residuals are the solver's own (scaled) measures.
    ``attempt``: the label of the attempt of the fallback chain that gave this solution
    (harness.inference.attempts; "" for a single solve); ``attempts``: every attempt
    tried, in order, as "label: status". ``degenerate``: the optimum is f = 0 although
    the stresses are not zero (e.g. method 1 with missing contacts, where only f = 0
    satisfies K_eq f = 0 within the cones): a result of the method, not a failed solve."""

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
    attempt: str = ""
    attempts: tuple[str, ...] = ()
    degenerate: bool = False

    @classmethod
    def from_unknowns(
        cls,
        problem: "Problem",
        x: np.ndarray | None,
        *,
        native_status: str,
        status_map: Mapping[str, Status],
        iterations: int,
        primal_residual: float,
        dual_residual: float,
        build_seconds: float,
        solve_seconds: float,
        solver: str,
        solver_version: str,
        formulation: str = "",
    ) -> "Solution":
        """The Solution of ``problem`` at scaled unknowns ``x`` (the back-end's answer; None
        or non-finite when it has none, which makes an "optimal" status "failed").
        ``status_map`` translates the back-end's ``native_status`` (unknown: "failed")."""
        status = status_map.get(native_status, "failed")
        x = None if x is None else np.asarray(x, float)[: problem.n_unknowns]
        if x is None or x.shape != (problem.n_unknowns,) or not np.all(np.isfinite(x)):
            x = np.full(problem.n_unknowns, np.nan)
            status = "failed" if status == "optimal" else status
        return cls(status=status, native_status=native_status, forces_n=problem.forces(x),
                   objective=problem.objective_value(x), objective_terms=problem.residual_norms(x),
                   iterations=int(iterations), primal_residual=float(primal_residual),
                   dual_residual=float(dual_residual), build_seconds=float(build_seconds),
                   solve_seconds=float(solve_seconds), solver=solver,
                   solver_version=solver_version, formulation=formulation)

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
