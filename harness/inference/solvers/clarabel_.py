"""Clarabel back-end (interior point; SOCP, LP and QP with cones): every problem form."""

from __future__ import annotations

import logging
import time

import numpy as np
import scipy.sparse as sp

from ..problem import Problem
from ..solution import Solution
from .common import normal_rows, pyramid_rows, soc_rows

log = logging.getLogger(__name__)

_STATUS = {
    "Solved": "optimal",
    "AlmostSolved": "inaccurate",
    "PrimalInfeasible": "infeasible",
    "AlmostPrimalInfeasible": "infeasible",
    "DualInfeasible": "unbounded",
    "AlmostDualInfeasible": "unbounded",
    "MaxIterations": "max_iter",
    "MaxTime": "time_limit",
    "NumericalError": "numerical_error",
    "InsufficientProgress": "numerical_error",
}

FORMULATIONS = ("aux", "direct")


class _Blocks:
    """Rows of s = h - G z in a product cone, appended block by block."""

    def __init__(self, n_z: int):
        self.n_z, self.G, self.h, self.cones = n_z, [], [], []

    def add(self, G: sp.spmatrix, h: np.ndarray, cone) -> None:
        self.G.append(sp.csr_matrix(G))
        self.h.append(np.asarray(h, float))
        if isinstance(cone, list):
            self.cones.extend(cone)
        else:
            self.cones.append(cone)

    def pad(self, M: sp.spmatrix, col: int) -> sp.csr_matrix:
        """M placed at column offset col of a row block of width n_z."""
        M = sp.coo_matrix(M)
        return sp.csr_matrix((M.data, (M.row, M.col + col)), shape=(M.shape[0], self.n_z))

    def matrices(self):
        return sp.vstack(self.G, format="csc"), np.concatenate(self.h)


def _friction(blocks: _Blocks, problem: Problem) -> None:
    import clarabel

    if problem.cone == "soc":
        C, frictionless = soc_rows(problem)
        S = normal_rows(problem)[frictionless]
        if S.shape[0]:
            blocks.add(blocks.pad(-S, 0), np.zeros(S.shape[0]), clarabel.NonnegativeConeT(S.shape[0]))
        if C.shape[0]:
            blocks.add(blocks.pad(-C, 0), np.zeros(C.shape[0]),
                       [clarabel.SecondOrderConeT(3)] * (C.shape[0] // 3))
    else:
        G = sp.vstack([-normal_rows(problem), pyramid_rows(problem)])
        blocks.add(blocks.pad(G, 0), np.zeros(G.shape[0]), clarabel.NonnegativeConeT(G.shape[0]))


def _residual_equalities(blocks: _Blocks, problem: Problem, off1: int, off2: int) -> None:
    """"aux" rows: r1 = A_eq x at off1 (or A_eq x = 0 for method 1), r2 = A_st x - b at off2."""
    import clarabel

    A1, A2 = problem.A_eq, problem.A_st
    m1, m2 = A1.shape[0], A2.shape[0]
    if problem.method == 1:
        blocks.add(blocks.pad(A1, 0), np.zeros(m1), clarabel.ZeroConeT(m1))
    else:
        blocks.add(blocks.pad(A1, 0) - blocks.pad(sp.identity(m1, format="csr"), off1), np.zeros(m1),
                   clarabel.ZeroConeT(m1))
    blocks.add(blocks.pad(A2, 0) - blocks.pad(sp.identity(m2, format="csr"), off2), problem.b,
               clarabel.ZeroConeT(m2))


def _norm_cone(blocks: _Blocks, t: int, M: sp.spmatrix, c: np.ndarray) -> None:
    """Second-order cone z[t] >= |M z - c| (M already padded to all of z)."""
    import clarabel

    e = sp.csr_matrix(([-1.0], ([0], [t])), shape=(1, blocks.n_z))
    blocks.add(sp.vstack([e, -M]), np.concatenate([[0.0], -c]), clarabel.SecondOrderConeT(1 + M.shape[0]))


def build(problem: Problem, formulation: str = "aux"):
    """Clarabel standard form (P, q, A, b, cones, n_z): min z'Pz/2 + q'z, b - A z in K.
    z starts with the n_u unknowns x. "aux" adds residual variables r1 = A_eq x,
    r2 = A_st x - b as equalities; "direct" puts A_eq, A_st into the cones/objective."""
    import clarabel

    if formulation not in FORMULATIONS:
        raise ValueError(f"formulation must be one of {FORMULATIONS}, not {formulation!r}")
    n_u, m1, m2 = problem.n_unknowns, problem.A_eq.shape[0], problem.A_st.shape[0]
    A1, A2, b = problem.A_eq, problem.A_st, problem.b
    lam = problem.lam
    hard_eq = problem.method == 1
    direct = formulation == "direct" and problem.norm != 1  # the 1-norm needs its epigraph variables
    # aux layout: x, then r1 (absent for method 1), then r2
    off1, off2 = n_u, n_u + (0 if hard_eq else m1)

    if problem.objective == "squared":
        if direct:
            n_z = n_u
            H = 2.0 * (A2.T @ A2)
            if not hard_eq:
                H = H + 2.0 * lam * (A1.T @ A1)
            P = sp.triu(H, format="csc")
            q = -2.0 * (A2.T @ b)
            blocks = _Blocks(n_z)
            if hard_eq:
                blocks.add(blocks.pad(A1, 0), np.zeros(m1), clarabel.ZeroConeT(m1))
        else:
            n_z = off2 + m2
            diag = np.zeros(n_z)
            diag[off2:] = 2.0
            diag[off1:off2] = 2.0 * lam
            P = sp.diags(diag, format="csc")
            q = np.zeros(n_z)
            blocks = _Blocks(n_z)
            _residual_equalities(blocks, problem, off1, off2)
    elif problem.norm == 1:
        # epigraph variables w >= |r| elementwise
        I1, I2 = sp.identity(m1, format="csr"), sp.identity(m2, format="csr")
        n_z = off2 + m2
        q = np.zeros(n_z)
        q[off2:] = 1.0
        P = sp.csc_matrix((n_z, n_z))
        blocks = _Blocks(n_z)
        if hard_eq:
            blocks.add(blocks.pad(A1, 0), np.zeros(m1), clarabel.ZeroConeT(m1))
        else:
            q[off1:off2] = lam
            G = sp.vstack([blocks.pad(A1, 0) - blocks.pad(I1, off1),
                           -blocks.pad(A1, 0) - blocks.pad(I1, off1)])
            blocks.add(G, np.zeros(2 * m1), clarabel.NonnegativeConeT(2 * m1))
        G = sp.vstack([blocks.pad(A2, 0) - blocks.pad(I2, off2),
                       -blocks.pad(A2, 0) - blocks.pad(I2, off2)])
        blocks.add(G, np.concatenate([b, -b]), clarabel.NonnegativeConeT(2 * m2))
    else:  # sum of 2-norms: epigraph scalars t1 >= |r1|, t2 >= |r2|
        first_t = n_u if direct else off2 + m2
        t1, t2 = first_t, first_t + (0 if hard_eq else 1)
        n_z = t2 + 1
        q = np.zeros(n_z)
        q[t2] = 1.0
        blocks = _Blocks(n_z)
        if direct:
            if hard_eq:
                blocks.add(blocks.pad(A1, 0), np.zeros(m1), clarabel.ZeroConeT(m1))
            r1, r2, c2 = blocks.pad(A1, 0), blocks.pad(A2, 0), b
        else:
            _residual_equalities(blocks, problem, off1, off2)
            r1 = None if hard_eq else blocks.pad(sp.identity(m1, format="csr"), off1)
            r2, c2 = blocks.pad(sp.identity(m2, format="csr"), off2), np.zeros(m2)
        if not hard_eq:
            q[t1] = lam
            _norm_cone(blocks, t1, r1, np.zeros(m1))
        _norm_cone(blocks, t2, r2, c2)
        P = sp.csc_matrix((n_z, n_z))
    _friction(blocks, problem)
    A, h = blocks.matrices()
    return P, q, A, h, blocks.cones, n_z


def solve(
    problem: Problem,
    *,
    tol: float = 1e-8,
    max_iter: int = 200,
    time_limit: float | None = None,
    formulation: str = "direct",
    linear_solver: str = "qdldl",
    max_threads: int = 1,
    max_step_fraction: float = 0.95,
    verbose: bool = False,
    **options,
) -> Solution:
    """Solve with Clarabel. ``tol`` sets tol_gap_abs/rel and tol_feas; ``linear_solver``
    is Clarabel's direct_solve_method ("qdldl", "faer", ...). Defaults measured fastest on
    the 591-sphere benchmark (python -m tests.benchmarks.compare, three same-run
    comparisons on 2026-12-13): "direct" formulation with QDLDL, 1.12-1.20x faster than faer
    on one thread (faer on 2 threads 3x slower); a step fraction of 0.95 instead of
    Clarabel's 0.99 cut the iterations of noisy literal solves from 18-19 to 14-15. Other keyword ``options`` are set on
    clarabel.DefaultSettings by name."""
    import clarabel

    t0 = time.perf_counter()
    P, q, A, h, cones, n_z = build(problem, formulation)
    settings = clarabel.DefaultSettings()
    settings.verbose = verbose
    settings.tol_gap_abs = settings.tol_gap_rel = settings.tol_feas = tol
    settings.max_iter = max_iter
    if time_limit is not None:
        settings.time_limit = time_limit
    settings.direct_solve_method = linear_solver
    settings.max_threads = max_threads
    settings.max_step_fraction = max_step_fraction
    for key, value in options.items():
        if not hasattr(settings, key):
            raise ValueError(f"clarabel has no setting {key!r}")
        setattr(settings, key, value)
    solver = clarabel.DefaultSolver(P, q, A, h, cones, settings)
    t1 = time.perf_counter()
    res = solver.solve()
    t2 = time.perf_counter()
    native = str(res.status)
    log.debug("clarabel %s: %s in %d iterations, %.3f s", formulation, native, res.iterations, t2 - t1)
    return Solution.from_unknowns(
        problem, np.asarray(res.x), native_status=native, status_map=_STATUS,
        iterations=res.iterations, primal_residual=res.r_prim, dual_residual=res.r_dual,
        build_seconds=t1 - t0, solve_seconds=t2 - t1, solver="clarabel",
        solver_version=clarabel.__version__, formulation=f"{formulation}/{linear_solver}")
