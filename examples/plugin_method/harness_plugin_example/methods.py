"""Two inference methods written against the harness's method interface:
``method(measured: Dataset, settings: dict) -> harness.inference.methods.MethodResult``."""

from __future__ import annotations

import time

import numpy as np
import scipy.sparse as sp
from scipy.sparse.linalg import lsqr

from harness.inference import build_problem
from harness.inference.methods import MethodResult


def unconstrained_lsq(measured, settings: dict) -> MethodResult:
    """Least squares without friction cones or f_n >= 0: min lam |K_eq f|^2 + |K_st f - b|^2
    (method 3's matrices; settings: ``lam`` (default 1), ``atol`` of LSQR (default 1e-12))."""
    lam = float(settings.get("lam", 1.0))
    t0 = time.perf_counter()
    # the harness builds K_eq, K_st, b in scaled local unknowns; a frictionless contact has only f_n
    problem = build_problem(measured, method=3, lam=lam)
    A = sp.vstack([np.sqrt(lam) * problem.A_eq, problem.A_st]).tocsr()
    rhs = np.concatenate([np.zeros(problem.A_eq.shape[0]), problem.b])
    tol = float(settings.get("atol", 1e-12))
    sol = lsqr(A, rhs, atol=tol, btol=tol, iter_lim=20 * A.shape[1])
    x, istop, iterations = sol[0], sol[1], sol[2]
    status = "optimal" if istop in (1, 2, 4, 5) else "max_iter" if istop == 7 else "numerical_error"
    return MethodResult(problem.forces(x), status, time.perf_counter() - t0, int(iterations),
                        {"solver": "scipy lsqr", "istop": int(istop)})


def cvxpy_eq12(measured, settings: dict) -> MethodResult:
    """Eq. 12 (method 3, j = 2) in CVXPY with exact second-order cones: minimise
    lam |K_eq f| + |K_st f - b| s.t. |f_t| <= mu f_n; settings: ``lam`` (default 1),
    ``solver`` (CVXPY's name, default CLARABEL)."""
    import cvxpy as cp

    lam = float(settings.get("lam", 1.0))
    problem = build_problem(measured, method=3, lam=lam)
    x = cp.Variable(problem.n_unknowns)
    first = problem.first_unknown
    fr = np.flatnonzero(problem.frictional)
    cons = [x[first] >= 0]
    if len(fr):
        cons.append(cp.SOC(problem.mu[fr] * x[first[fr]], cp.vstack([x[first[fr] + 1], x[first[fr] + 2]]), axis=0))
    objective = lam * cp.norm(problem.A_eq @ x) + cp.norm(problem.A_st @ x - problem.b)
    prob = cp.Problem(cp.Minimize(objective), cons)
    t0 = time.perf_counter()
    prob.solve(solver=settings.get("solver", "CLARABEL"))
    elapsed = time.perf_counter() - t0
    status = {"optimal": "optimal", "optimal_inaccurate": "inaccurate", "infeasible": "infeasible",
              "unbounded": "unbounded"}.get(prob.status, "failed")
    forces = problem.forces(x.value) if x.value is not None else np.full((measured.n_contacts, 3), np.nan)
    return MethodResult(forces, status, elapsed, None, {"solver": f"cvxpy {cp.__version__}", "native_status": prob.status})
