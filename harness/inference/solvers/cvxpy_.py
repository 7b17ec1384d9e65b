"""CVXPY back-end: every problem form written as a CVXPY model (a reference for the
back-end agreement and solver-invariance tests, and the peer of the speed benchmarks).

The model is the one a competent CVXPY user writes (../shared/spec/benchmarks.md): sparse
selection maps for f_n, f_t1, f_t2, one vectorised ``cp.SOC`` for all frictional contacts,
and the objective on the sparse operators, no per-contact Python expressions.
"""

from __future__ import annotations

import logging
import time
from typing import Any

import numpy as np
import scipy.sparse as sp

from ..problem import Problem
from ..solution import Solution
from .common import normal_rows, pyramid_rows

log = logging.getLogger(__name__)

_STATUS = {
    "optimal": "optimal",
    "optimal_inaccurate": "inaccurate",
    "infeasible": "infeasible",
    "infeasible_inaccurate": "infeasible",
    "unbounded": "unbounded",
    "unbounded_inaccurate": "unbounded",
    "user_limit": "max_iter",
    "solver_error": "numerical_error",
}


def _select(problem: Problem, component: int, contacts: np.ndarray) -> sp.csr_matrix:
    """(len(contacts), n_u) map picking local component ``component`` (0 = n, 1, 2 = t)."""
    cols = problem.first_unknown[contacts] + component
    return sp.csr_matrix((np.ones(len(contacts)), (np.arange(len(contacts)), cols)),
                         shape=(len(contacts), problem.n_unknowns))


def model(problem: Problem):
    """(cvxpy.Problem, x variable) for ``problem``."""
    import cvxpy as cp

    x = cp.Variable(problem.n_unknowns)
    cons = [normal_rows(problem) @ x >= 0]
    fr = np.flatnonzero(problem.frictional)
    if len(fr) and problem.cone == "soc":
        t = cp.vstack([_select(problem, 1, fr) @ x, _select(problem, 2, fr) @ x])
        cons.append(cp.SOC((sp.diags(problem.mu[fr]) @ _select(problem, 0, fr)) @ x, t, axis=0))
    elif len(fr):
        cons.append(pyramid_rows(problem) @ x <= 0)
    r_eq, r_st = problem.A_eq @ x, problem.A_st @ x - problem.b
    if problem.objective == "squared":
        eq, st = cp.sum_squares(r_eq), cp.sum_squares(r_st)
    else:
        eq, st = cp.norm(r_eq, problem.norm), cp.norm(r_st, problem.norm)
    if problem.method == 1:
        cons.append(r_eq == 0)
        obj = st
    else:
        obj = problem.lam * eq + st
    return cp.Problem(cp.Minimize(obj), cons), x


def solve(
    problem: Problem,
    *,
    tol: float = 1e-8,
    max_iter: int | None = None,
    solver: str = "CLARABEL",
    verbose: bool = False,
    **options: Any,
) -> Solution:
    """Solve through CVXPY with ``solver`` (a CVXPY solver name). ``tol`` sets Clarabel's
    gap and feasibility tolerances when the solver is Clarabel; other keyword ``options``
    go to ``cvxpy.Problem.solve`` (e.g. direct_solve_method="qdldl")."""
    import cvxpy as cp

    t0 = time.perf_counter()
    prob, x = model(problem)
    kw: dict[str, Any] = dict(options)
    if solver.upper() == "CLARABEL":
        kw.setdefault("tol_gap_abs", tol)
        kw.setdefault("tol_gap_rel", tol)
        kw.setdefault("tol_feas", tol)
        if max_iter is not None:
            kw.setdefault("max_iter", max_iter)
    t1 = time.perf_counter()
    try:
        prob.solve(solver=solver, verbose=verbose, **kw)
        native = str(prob.status)
    except cp.error.SolverError as err:
        log.debug("cvxpy %s: %s", solver, err)
        native = "solver_error"
    t2 = time.perf_counter()
    stats = prob.solver_stats
    iters = stats.num_iters if stats is not None and stats.num_iters is not None else 0
    return Solution.from_unknowns(
        problem, x.value, native_status=native, status_map=_STATUS, iterations=iters,
        primal_residual=np.nan, dual_residual=np.nan, build_seconds=t1 - t0,
        solve_seconds=t2 - t1, solver="cvxpy", solver_version=cp.__version__,
        formulation=solver.lower())
