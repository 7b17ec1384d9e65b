"""OSQP back-end (ADMM, QP only): the squared objective with the pyramid cone."""

from __future__ import annotations

import logging
import time

import numpy as np
import scipy.sparse as sp

from ..problem import Problem
from ..solution import Solution
from .common import normal_rows, pyramid_rows

log = logging.getLogger(__name__)

_STATUS = {
    "solved": "optimal",
    "solved inaccurate": "inaccurate",
    "primal infeasible": "infeasible",
    "primal infeasible inaccurate": "infeasible",
    "dual infeasible": "unbounded",
    "dual infeasible inaccurate": "unbounded",
    "maximum iterations reached": "max_iter",
    "run time limit reached": "time_limit",
    "problem non convex": "failed",
    "unsolved": "failed",
}


def build(problem: Problem):
    """OSQP form (P, q, A, l, u) over z = [x, r1, r2] with r1 = A_eq x, r2 = A_st x - b
    (r1 absent for method 1, where A_eq x = 0 is a hard constraint)."""
    if problem.objective != "squared" or problem.cone != "pyramid":
        raise ValueError("OSQP solves only objective='squared' with cone='pyramid'")
    n_u, m1, m2 = problem.n_unknowns, problem.A_eq.shape[0], problem.A_st.shape[0]
    hard_eq = problem.method == 1
    k1 = 0 if hard_eq else m1
    n_z = n_u + k1 + m2
    diag = np.concatenate([np.zeros(n_u), np.full(k1, 2.0 * (problem.lam or 0.0)),
                           np.full(m2, 2.0)])
    P = sp.diags(diag, format="csc")
    q = np.zeros(n_z)

    def pad(M, col):
        M = sp.coo_matrix(M)
        return sp.csr_matrix((M.data, (M.row, M.col + col)), shape=(M.shape[0], n_z))

    rows, lo, hi = [], [], []
    if hard_eq:
        rows.append(pad(problem.A_eq, 0))
    else:
        rows.append(pad(problem.A_eq, 0) - pad(sp.identity(m1), n_u))
    lo.append(np.zeros(m1)); hi.append(np.zeros(m1))
    rows.append(pad(problem.A_st, 0) - pad(sp.identity(m2), n_u + k1))
    lo.append(problem.b); hi.append(problem.b)
    S = normal_rows(problem)
    rows.append(pad(S, 0)); lo.append(np.zeros(S.shape[0])); hi.append(np.full(S.shape[0], np.inf))
    G = pyramid_rows(problem)
    rows.append(pad(G, 0)); lo.append(np.full(G.shape[0], -np.inf)); hi.append(np.zeros(G.shape[0]))
    return P, q, sp.vstack(rows, format="csc"), np.concatenate(lo), np.concatenate(hi)


def solve(
    problem: Problem,
    *,
    tol: float = 1e-8,
    max_iter: int = 100_000,
    time_limit: float | None = None,
    verbose: bool = False,
    **options,
) -> Solution:
    """Solve with OSQP (polishing on). ``tol`` sets eps_abs and eps_rel; other keyword
    ``options`` go to OSQP.setup."""
    import osqp

    t0 = time.perf_counter()
    P, q, A, lo, hi = build(problem)
    settings = dict(eps_abs=tol, eps_rel=tol, max_iter=max_iter, polishing=True,
                    verbose=verbose, eps_prim_inf=1e-10, eps_dual_inf=1e-10)
    if time_limit is not None:
        settings["time_limit"] = time_limit
    settings.update(options)
    solver = osqp.OSQP()
    solver.setup(P, q, A, lo, hi, **settings)
    t1 = time.perf_counter()
    res = solver.solve(raise_error=False)
    t2 = time.perf_counter()
    native = str(res.info.status).lower()
    log.debug("osqp: %s in %d iterations, %.3f s", native, res.info.iter, t2 - t1)
    return Solution.from_unknowns(
        problem, res.x, native_status=native, status_map=_STATUS, iterations=res.info.iter,
        primal_residual=res.info.prim_res, dual_residual=res.info.dual_res,
        build_seconds=t1 - t0, solve_seconds=t2 - t1, solver="osqp",
        solver_version=osqp.__version__, formulation="aux")
