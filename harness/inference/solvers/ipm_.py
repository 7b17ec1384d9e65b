"""Structured interior point for the literal Eq. 12 (methods 2 and 3, exact cones).

    minimise  lam t1 + t2                              (j = 2)
    s.t.      (t1, A_eq x) and (t2, A_st x - b) in second-order cones of size m + 1,
    minimise  lam sum(t1) + sum(t2)                    (j = 1)
    s.t.      t1 -+ A_eq x >= 0 and t2 -+ (A_st x - b) >= 0 elementwise,
    and       (mu x_n, x_t1, x_t2) in a 3-dimensional cone per frictional contact,
              x_n >= 0 per frictionless contact.

A primal-dual path-following method with Nesterov-Todd scaling and Mehrotra's
predictor-corrector (the algorithm of CVXOPT's coneqp, L. Vandenberghe 2010), plus a
repeated corrector when the step is short (Carpenter, Lustig, Mulvey and Shanno 1993),
whose Newton step is solved on the normal equations in the unknowns alone. For j = 2

    G' W^-2 G = A_eq' A_eq / eta1^2 + A_st' A_st / eta2^2 + H + (rank 4),

where H is block diagonal (3 x 3 per contact) and the rank-4 term comes from the two large
cones (W^-2 = (I + rank 2) / eta^2 for a second-order cone). For j = 1 the bounds t are
eliminated exactly (each t_i meets only its own two half-lines, of scalings d+ and d-):

    A_eq' D1 A_eq + A_st' D2 A_st + H,   D = diag(4 d+ d- / (d+ + d-)),

the same pattern with other row weights. The sparse part keeps one
pattern, so its ordering and symbolic factorisation are done once; each iteration does one
numeric Cholesky factorisation (MKL Pardiso) and the rank-4 term by Sherman-Morrison-
Woodbury, with iterative refinement on the exact Newton equations. Large problems factor
in single precision, refined in double (by conjugate gradients preconditioned with the
factor once plain refinement stalls), and switch to double when that stops paying. The
cone algebra is in NumPy for small problems and compiled by numba for large ones or once a
process has used it enough (cones.py), and the products with G are MKL's. A
general conic solver (Clarabel) factors instead the KKT system, which keeps the 12 rows
per particle of the two large cones (j = 2) or 24 bounds per particle (j = 1) beside the
~7 unknowns per particle.

Other problem forms (method 1, the squared objective, pyramids) are refused with
ValueError: use Clarabel for them (the "auto" back-end does).
"""

from __future__ import annotations

import copy
import functools
import hashlib
import importlib.metadata
import logging
import time
from dataclasses import dataclass

import numpy as np
import scipy.sparse as sp
from threadpoolctl import ThreadpoolController

from ..problem import Problem
from ..solution import Solution
from . import cones
from .mkl import PardisoCholesky, PardisoError, SparseProduct

log = logging.getLogger(__name__)

_STATUS = {"optimal": "optimal", "max_iter": "max_iter", "time_limit": "time_limit",
           "numerical_error": "numerical_error"}


#: smallest eigenvalue of each cone's part of the starting s and y (scaled units): on 16
#: shipped-packing cases (2 packings, exact and noisy, methods 2/3, lambda 0.01-100) 0.1
#: took 232 iterations in all, 1 took 298, 10 took 389, 0.01 266, 0.4 243
#: (python /tmp floor sweep, 2026-12-13)
LIFT_FLOOR = 0.1
#: relative residual of the Newton equations at which refinement stops (relative to the
#: residuals the step removes): on 34 shipped-packing cases (exact and noisy, methods 2
#: and 3, lambda 0.01-100, 6 packings) 1e-6 and 1e-9 took the same iterations, objectives
#: equal to 7e-15 and forces to 3e-10 of the mean, 1e-6 in 8 % less time (14 % at 19,683
#: lattice particles, where a single-precision factor needs more refinement)
REFINE_TOL = 1e-6
#: most refinement steps per Newton solve (25 with a single-precision factor: no faster)
REFINE_STEPS = 5
#: relative residual and most steps of the conjugate gradients on the normal equations
#: preconditioned by a single-precision factor
CG_TOL = 1e-6
CG_STEPS = 30
#: double precision from the next iteration when an iteration's CG steps cost more than
#: a double factorisation would add: at 175,000 unknowns one CG step (a solve with the
#: factor, a product with G'W^-2G) took 52 ms, as long as 28 factorisation flops per
#: nonzero of the factor, and a double factorisation 0.75 times longer than a single
#: one (4.97 s against 2.84 s)
CG_STEP_COST = 28 / 0.75
#: a repeated corrector is tried when the combined step is shorter than this: on 18
#: noisy shipped-packing cases (6 packings, noise 0.1-3) it cut the iterations from 226
#: to 180 and the time by 9 %; tried at every step, 178 iterations, but on 16 cases with
#: exact and noisy stresses (methods 2 and 3, lambda 0.01-100) 203 iterations against
#: 199, one exact case taking 17 instead of 11; at 19,683 lattice particles 15 -> 11
CORRECTOR_BELOW = 0.95
#: factors of the regularisation tried in turn when a factorisation finds the matrix
#: indefinite (with the default 1e-16: 1e-16, 1e-12, 1e-8 of the largest diagonal entry)
REGULARIZATION_BUMPS = (1.0, 1e4, 1e8)
#: problems with at least this many unknowns factor in single precision by default and
#: keep nothing for the next solve
LARGE_UNKNOWNS = 20_000


def supports(problem: Problem) -> str:
    """Why this back-end cannot solve ``problem`` ("" when it can): the forms it declares
    at registration (harness.inference.solvers.FORMS)."""
    from . import unsupported

    return unsupported("ipm", problem)


class _Layout:
    """Where each cone lives in s-space: the objective's cones (j = 2: two large cones;
    j = 1: 2 m1 + 2 m2 half-lines, the bounds t1 - A_eq x, t1 + A_eq x, t2 - r2, t2 + r2),
    n0 half-lines (the frictionless normal forces), nf 3-cones; ``starts`` for the cone
    algebra (harness.inference.solvers.cones)."""

    def __init__(self, m1: int, m2: int, n0: int, nf: int, norm: int = 2):
        self.norm = norm
        if norm == 2:
            self.k1 = slice(0, 1 + m1)
            self.k2 = slice(1 + m1, 2 + m1 + m2)
            objective_starts, n_objective = [0, self.k2.start], 2
        else:
            self.k1 = slice(0, 2 * m1)             # t1 - A_eq x, then t1 + A_eq x
            self.k2 = slice(2 * m1, 2 * (m1 + m2))  # t2 - r2, then t2 + r2
            objective_starts, n_objective = np.arange(self.k2.stop), self.k2.stop
        self.nn = slice(self.k2.stop, self.k2.stop + n0)
        self.soc = slice(self.nn.stop, self.nn.stop + 3 * nf)
        self.size = self.soc.stop
        self.starts = np.concatenate([objective_starts, np.arange(self.nn.start, self.nn.stop),
                                      np.arange(self.soc.start, self.size + 1, 3)]).astype(np.int64)
        self.degree = len(self.starts) - 1
        self.e = cones.identity(self.starts, self.size)
        #: cone numbers of the half-lines and of the 3-cones
        self.nn_cones = slice(n_objective, n_objective + n0)
        self.soc_cones = slice(n_objective + n0, self.degree)

    def prod(self, u: np.ndarray, v: np.ndarray) -> np.ndarray:
        return cones.prod(self.starts, u, v)

    def div(self, lam: np.ndarray, b: np.ndarray) -> np.ndarray:
        return cones.div(self.starts, lam, b)

    def step(self, x: np.ndarray, d: np.ndarray) -> float:
        return cones.max_step(self.starts, x, d)

    def lift(self, x: np.ndarray, floor: float = 1.0) -> None:
        cones.lift(self.starts, x, floor)


@dataclass
class _Scaling:
    """Nesterov-Todd scaling W = eta (2 v v' - J) of every cone (v' J v = 1)."""

    lay: _Layout
    eta: np.ndarray  # one per cone
    v: np.ndarray    # the size of s

    @classmethod
    def of(cls, lay: _Layout, s: np.ndarray, y: np.ndarray) -> "_Scaling":
        return cls(lay, *cones.nt_scaling(lay.starts, s, y))

    @classmethod
    def identity(cls, lay: _Layout) -> "_Scaling":
        return cls(lay, np.ones(lay.degree), lay.e.copy())

    def apply(self, x: np.ndarray, inverse: bool = False) -> np.ndarray:
        """W x, or W^-1 x."""
        return cones.scale(self.lay.starts, self.eta, self.v, x, -1 if inverse else 1)

    def apply2(self, x: np.ndarray, inverse: bool = False) -> np.ndarray:
        """W^2 x, or W^-2 x."""
        return cones.scale(self.lay.starts, self.eta, self.v, x, -2 if inverse else 2)

    def friction_blocks(self, dmu: np.ndarray) -> np.ndarray:
        """Upper triangles (6 entries each) of Dmu W^-2 Dmu of the 3-cones."""
        lay = self.lay
        return cones.inverse_square_upper3(self.eta[lay.soc_cones], self.v[lay.soc], dmu)

    def large_cone(self, k: int) -> tuple[float, np.ndarray]:
        """(eta, v) of large cone k (0: equilibrium, 1: stresses)."""
        return float(self.eta[k]), self.v[(self.lay.k1, self.lay.k2)[k]]


class _Operators:
    """G, G' and the pattern of the normal equations of one Problem (z = (x, t): t the two
    epigraph scalars for j = 2, one bound per residual row for j = 1); products on
    ``threads`` MKL threads (0: MKL's default)."""

    def __init__(self, problem: Problem, threads: int = 0):
        self.n = n = problem.n_unknowns
        self.norm = problem.norm
        self.A1, self.A2 = problem.A_eq.tocsr(), problem.A_st.tocsr()
        self.A1T, self.A2T = self.A1.T.tocsr(), self.A2.T.tocsr()
        m1, m2 = self.A1.shape[0], self.A2.shape[0]
        self.n_z = n + (2 if self.norm == 2 else m1 + m2)
        fr = problem.frictional
        first = problem.first_unknown
        self.nn_cols = first[~fr]
        self.soc_cols = (first[fr][:, None] + np.arange(3)).ravel()
        self.mu = np.asarray(problem.mu[fr], float)
        self.dmu = np.stack([self.mu, np.ones_like(self.mu), np.ones_like(self.mu)], 1).ravel()
        self.lay = _Layout(m1, m2, len(self.nn_cols), len(self.mu), self.norm)

        def select(cols, weights):
            return sp.csr_matrix((weights, (np.arange(len(cols)), cols)), shape=(len(cols), self.n_z))

        cones_rows = [-select(self.nn_cols, np.ones(len(self.nn_cols))), -select(self.soc_cols, self.dmu)]
        if self.norm == 2:
            # G z = -(t1, A1 x, t2, A2 x, x_n of the frictionless, Dmu x of the frictional)
            pad = sp.csr_matrix((m1, 2)), sp.csr_matrix((m2, 2))
            objective_rows = [-select([n], [1.0]), -sp.hstack([self.A1, pad[0]]), -select([n + 1], [1.0]),
                              -sp.hstack([self.A2, pad[1]])]
        else:
            # s = t1 - A1 x, t1 + A1 x, t2 - (A2 x - b), t2 + (A2 x - b): G z = (+-A x - t)
            t1 = sp.hstack([sp.csr_matrix((m1, n)), sp.identity(m1), sp.csr_matrix((m1, m2))])
            t2 = sp.hstack([sp.csr_matrix((m2, n + m1)), sp.identity(m2)])
            x1 = sp.hstack([self.A1, sp.csr_matrix((m1, m1 + m2))])
            x2 = sp.hstack([self.A2, sp.csr_matrix((m2, m1 + m2))])
            objective_rows = [x1 - t1, -x1 - t1, x2 - t2, -x2 - t2]
        Gm = sp.vstack([*objective_rows, *cones_rows], format="csr")
        self._G, self._GT = SparseProduct(Gm, threads), SparseProduct(Gm.T.tocsr(), threads)
        self._pattern()
        self._set_data(problem)

    def _set_data(self, problem: Problem) -> None:
        n, lay = self.n, self.lay
        self.lam = float(problem.lam)
        #: diagonal of the objective's quadratic term 1/2 z' P z (zero: the literal Eq. 12)
        self.p = np.zeros(self.n_z)
        self.c = np.zeros(self.n_z)
        if self.norm == 2:
            self.c[n], self.c[n + 1] = self.lam, 1.0
        else:
            m1 = self.A1.shape[0]
            self.c[n:n + m1], self.c[n + m1:] = self.lam, 1.0
        self.h = np.zeros(lay.size)
        self.set_offsets(np.zeros(self.A1.shape[0]), problem.b)

    def set_offsets(self, r1: np.ndarray, r2: np.ndarray) -> None:
        """The objective's residuals are A_eq x - r1 and A_st x - r2 (Eq. 12: r1 = 0, r2 = b)."""
        lay, h = self.lay, self.h
        if self.norm == 2:
            h[lay.k1.start + 1:lay.k1.stop] = -r1
            h[lay.k2.start + 1:lay.k2.stop] = -r2
        else:
            h[lay.k1] = np.concatenate([r1, -r1])
            h[lay.k2] = np.concatenate([r2, -r2])

    def for_problem(self, problem: Problem) -> "_Operators":
        """These operators (shared) with the weight lambda and the stresses b of
        ``problem``, which has the same matrices."""
        ops = copy.copy(self)
        ops._set_data(problem)
        return ops

    def G(self, z: np.ndarray) -> np.ndarray:
        return self._G @ z

    def GT(self, y: np.ndarray) -> np.ndarray:
        return self._GT @ y

    def _pattern(self) -> None:
        """Upper-triangle CSR pattern of A1'A1 + A2'A2 + the 3x3 blocks, and where each
        part's values go in it: for j = 2 the values of A1'A1 and A2'A2 (p1, p2), for j = 1
        the matrices E1, E2 with E w = the values of A' diag(w) A."""
        n = self.n
        if self.norm == 2:
            products = [sp.triu(AT @ A, format="coo") for A, AT in ((self.A1, self.A1T), (self.A2, self.A2T))]
            terms = [(P.row.astype(np.int64) * n + P.col, P.data, None) for P in products]
        else:
            terms = [_row_pairs(A, n) for A in (self.A1, self.A2)]
        blk = self.soc_cols.reshape(-1, 3)
        iu, ju = np.triu_indices(3)
        b_rows = np.concatenate([blk[:, iu].ravel(), self.nn_cols])
        b_cols = np.concatenate([blk[:, ju].ravel(), self.nn_cols])
        diag = np.arange(n)
        keys = [terms[0][0], terms[1][0], b_rows.astype(np.int64) * n + b_cols, diag.astype(np.int64) * (n + 1)]
        allkeys = np.sort(np.concatenate(keys))
        # duplicates dropped by hand: np.unique (NumPy 2.4, hash-based) took 2.8 s here at
        # 175,000 unknowns, sort and compare 0.3 s
        allkeys = allkeys[np.concatenate([[True], allkeys[1:] != allkeys[:-1]])]
        rows, cols = allkeys // n, allkeys % n
        self.pattern = sp.csr_matrix((np.ones(len(allkeys)), (rows, cols)), shape=(n, n))
        self.pattern.sort_indices()
        # CSR order of a row-major sorted unique key list is the key order itself
        positions = [np.searchsorted(allkeys, k) for k in keys]
        if self.norm == 2:
            self.p1, self.p2 = np.zeros(len(allkeys)), np.zeros(len(allkeys))
            for into, pos, (_, values, _) in zip((self.p1, self.p2), positions, terms):
                np.add.at(into, pos, values)
        else:
            self.E1, self.E2 = (
                SparseProduct(sp.csr_matrix((values, (pos, row)), shape=(len(allkeys), A.shape[0])), self._G.threads)
                for pos, (_, values, row), A in zip(positions, terms, (self.A1, self.A2)))
        self.blk_pos = positions[2]
        self.diag_pos = positions[3]


def _row_pairs(A: sp.csr_matrix, n: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(key i n + j, a_ri a_rj, r) of every pair i <= j of non-zeros of each row r of A: the
    terms of A' diag(w) A's upper triangle (keys row-major), each to be weighted by w_r."""
    A = sp.csr_matrix(A)
    A.sum_duplicates()
    A.sort_indices()
    row = np.repeat(np.arange(A.shape[0]), np.diff(A.indptr))
    counts = A.indptr[1:][row] - np.arange(A.nnz)  # partners at or after each non-zero
    first = np.repeat(np.arange(A.nnz), counts)
    second = first + np.arange(len(first)) - np.repeat(np.cumsum(counts) - counts, counts)
    keys = A.indices[first].astype(np.int64) * n + A.indices[second]
    return keys, A.data[first] * A.data[second], row[first]


class _Newton:
    """The normal equations (P + G' W^-2 G) of one iteration, factored, and solves with
    them: the sparse matrix in ``ops.pattern`` (its values from the subclass) factored with
    a diagonal shift, the rest by ``approx``."""

    def __init__(self, ops: _Operators, factor: PardisoCholesky, W: _Scaling, reg: float, values: np.ndarray):
        self.ops, self.W, lay = ops, W, ops.lay
        self.residual = 0.0  # relative residual of the last solve's Newton equations
        self.cg_steps = 0    # conjugate-gradient steps taken
        # 3x3 blocks Dmu W^-2 Dmu of the friction cones, W^-2 of the half-lines
        hv = np.concatenate([W.friction_blocks(ops.dmu), 1.0 / W.eta[lay.nn_cones] ** 2])
        values[ops.blk_pos] += hv  # the contacts' blocks do not overlap
        diagonal = values[ops.diag_pos] + ops.p[:ops.n]  # a copy (fancy index): only the diagonal is shifted
        scale = max(1.0, float(diagonal.max(initial=1.0)))
        for bump in REGULARIZATION_BUMPS:
            # near a degenerate optimum (all cones at their apex) rounding can leave the
            # matrix indefinite: a larger diagonal shift, which the refinement on the exact
            # Newton equations takes out again
            values[ops.diag_pos] = diagonal + bump * reg * scale
            try:
                factor.factor(values)
                break
            except PardisoError:
                if bump == REGULARIZATION_BUMPS[-1]:
                    raise
        self.factor = factor

    def approx(self, r: np.ndarray) -> np.ndarray:
        """The factored (regularised) normal equations solved for ``r``."""
        raise NotImplementedError

    def matvec(self, dz: np.ndarray) -> np.ndarray:
        """(P + G' W^-2 G) dz, exactly (no regularisation)."""
        return self.ops.GT(self.W.apply2(self.ops.G(dz), True)) + self.ops.p * dz

    def solve_normal(self, r: np.ndarray, refine: int = 3) -> np.ndarray:
        """The normal equations solved for ``r``, refined ``refine`` times."""
        dz = self.approx(r)
        scale = max(float(np.abs(r).max()), 1e-300)
        for _ in range(refine):
            res = r - self.matvec(dz)
            if float(np.abs(res).max()) <= 1e-14 * scale:
                break
            dz += self.approx(res)
        return dz

    def cg_normal(self, r: np.ndarray) -> np.ndarray:
        """The normal equations solved for ``r`` by conjugate gradients preconditioned with
        the factor, to CG_TOL relative: with a single-precision factor, plain refinement
        stops converging near the optimum (its rate is |I - M_single^-1 M|), CG does not."""
        dz = self.approx(r)
        res = r - self.matvec(dz)
        stop = CG_TOL * float(np.linalg.norm(r))
        z = self.approx(res)
        p, rz = z, float(res @ z)
        for _ in range(CG_STEPS):
            if float(np.linalg.norm(res)) <= stop or rz <= 0.0:
                break
            self.cg_steps += 1
            Ap = self.matvec(p)
            a = rz / float(p @ Ap)
            dz += a * p
            res -= a * Ap
            z = self.approx(res)
            rz, rz_old = float(res @ z), rz
            p = z + (rz / rz_old) * p
        return dz

    def solve(self, lam: np.ndarray, bx: np.ndarray, bz: np.ndarray, bs: np.ndarray):
        """(dz, ds, dy) with P dz + G' dy = bx, G dz + ds = bz, lam o (W dy + W^-1 ds) = bs,
        refined on the first two equations (the third holds by construction): the normal
        equations alone lose the accuracy of dy = W^-2 (G dz - ...) where W^-2 is large,
        near the optimum."""
        ops = self.ops
        dz, ds, dy, Gdz = self._solve_once(lam, bx, bz, bs)
        scale = max(float(np.abs(bx).max()), float(np.abs(bz).max()), 1e-300)
        cg, previous = False, np.inf
        for _ in range(REFINE_STEPS + 1):
            r1 = bx - ops.GT(dy) - ops.p * dz
            r2 = bz - Gdz - ds
            self.residual = max(float(np.abs(r1).max()), float(np.abs(r2).max())) / scale
            if self.residual <= REFINE_TOL:
                break
            # a single-precision factor whose refinement gains less than a digit a step:
            # conjugate gradients inside
            cg = cg or (self.factor.single and self.residual > 0.1 * previous)
            previous = self.residual
            cz, cs, cy, Gcz = self._solve_once(lam, r1, r2, np.zeros_like(bs), cg)
            dz, ds, dy, Gdz = dz + cz, ds + cs, dy + cy, Gdz + Gcz
        return dz, ds, dy

    def _solve_once(self, lam, bx, bz, bs, cg=False):
        """(dz, ds, dy, G dz) from one solve of the normal equations."""
        ops, W = self.ops, self.W
        t = ops.lay.div(lam, bs)                   # W dy + W^-1 ds = t
        Wt = W.apply(t)
        bz2 = bz - Wt                              # G dz - W^2 dy = bz2
        rhs = bx + ops.GT(W.apply2(bz2, True))
        dz = self.cg_normal(rhs) if cg else self.approx(rhs)
        Gdz = ops.G(dz)
        dy = W.apply2(Gdz - bz2, True)
        ds = Wt - W.apply2(dy)
        return dz, ds, dy, Gdz


class _NewtonTwoNorms(_Newton):
    """j = 2: the sparse part A1'A1 / eta1^2 + A2'A2 / eta2^2 + H, the rank-4 term of the
    two large cones by Sherman-Morrison-Woodbury."""

    def __init__(self, ops: _Operators, factor: PardisoCholesky, W: _Scaling, reg: float):
        n = ops.n
        e1, e2 = 1.0 / W.eta[0] ** 2, 1.0 / W.eta[1] ** 2
        super().__init__(ops, factor, W, reg, e1 * ops.p1 + e2 * ops.p2)
        self.dt = np.array([e1, e2]) + ops.p[n:]
        # rank-4 term U C U' from the two large cones: U's columns are G' u and G' v of
        # each (u = J v), whose x parts are opposite, so two sparse solves give M^-1 U
        self.U, cinv = np.zeros((n + 2, 4)), np.zeros((4, 4))
        for k, A_T in enumerate((ops.A1T, ops.A2T)):
            eta, v = W.large_cone(k)
            a = A_T @ v[1:]
            self.U[:n, 2 * k], self.U[:n, 2 * k + 1] = a, -a  # -A' u[1:] and -A' v[1:]
            self.U[n + k, 2 * k:2 * k + 2] = -v[0]           # -u0 = -v0
            cinv[2 * k:2 * k + 2, 2 * k:2 * k + 2] = eta ** 2 * np.array([[0.0, -0.5], [-0.5, -float(v @ v)]])
        X = factor.solve(self.U[:n, ::2])
        self.Q = np.empty_like(self.U)
        self.Q[:n, ::2], self.Q[:n, 1::2] = X, -X
        self.Q[n:] = self.U[n:] / self.dt[:, None]
        self.cap = np.linalg.inv(cinv + self.U.T @ self.Q)

    def approx(self, r: np.ndarray) -> np.ndarray:
        """The factored (regularised) normal equations solved for ``r``, the rank-4 term by
        Sherman-Morrison-Woodbury."""
        n = self.ops.n
        y = np.empty_like(r)
        y[:n] = self.factor.solve(r[:n])
        y[n:] = r[n:] / self.dt
        return y - self.Q @ (self.cap @ (self.U.T @ y))


class _NewtonOneNorms(_Newton):
    """j = 1: each bound t_i meets only its own half-lines t_i - a_i'x (scaling d+) and
    t_i + a_i'x (d-), so the t block is diagonal, D_t = d+ + d- (+ P), coupled to x by
    A' diag(d- - d+), and eliminating it leaves A1' D1 A1 + A2' D2 A2 + H with
    D = (4 d+ d- + (d+ + d-) P_t) / D_t, the Schur complement."""

    def __init__(self, ops: _Operators, factor: PardisoCholesky, W: _Scaling, reg: float):
        n, m1 = ops.n, ops.A1.shape[0]
        m2 = ops.A2.shape[0]
        d = 1.0 / W.eta[:ops.lay.k2.stop] ** 2  # the objective's half-lines come first
        plus = np.concatenate([d[:m1], d[2 * m1:2 * m1 + m2]])
        minus = np.concatenate([d[m1:2 * m1], d[2 * m1 + m2:]])
        p_t = ops.p[n:]
        self.dt = plus + minus + p_t
        self.g = minus - plus
        w = (4.0 * plus * minus + (plus + minus) * p_t) / self.dt
        super().__init__(ops, factor, W, reg, ops.E1 @ w[:m1] + ops.E2 @ w[m1:])

    def approx(self, r: np.ndarray) -> np.ndarray:
        """The factored (regularised) normal equations solved for ``r``: x from the Schur
        complement, then the bounds."""
        ops, n, m1 = self.ops, self.ops.n, self.ops.A1.shape[0]
        gt = self.g * r[n:] / self.dt
        dx = self.factor.solve(r[:n] - ops.A1T @ gt[:m1] - ops.A2T @ gt[m1:])
        out = np.empty_like(r)
        out[:n] = dx
        out[n:] = (r[n:] - self.g * np.concatenate([ops.A1 @ dx, ops.A2 @ dx])) / self.dt
        return out


def _newton(ops: _Operators, factor: PardisoCholesky, W: _Scaling, reg: float) -> _Newton:
    """The normal equations of one iteration for the problem's norm j."""
    return (_NewtonTwoNorms if ops.norm == 2 else _NewtonOneNorms)(ops, factor, W, reg)


def _predictor(ops: _Operators, factor: PardisoCholesky, W: _Scaling, regularization: float,
               lam: np.ndarray, rx: np.ndarray, rz: np.ndarray, lam2: np.ndarray):
    """(factor, Newton system, affine-scaling direction) of one iteration: a single-
    precision factor whose factorisation fails (rounding made the matrix indefinite) or
    whose refinement no longer reaches REFINE_TOL is replaced by a double one."""
    if factor.single:
        try:
            newton = _newton(ops, factor, W, regularization)
            direction = newton.solve(lam, -rx, -rz, -lam2)
            if newton.residual <= REFINE_TOL:
                return factor, newton, direction
        except PardisoError as err:
            log.debug("ipm: single precision: %s", err)
        factor = PardisoCholesky(ops.pattern, threads=factor.threads)
    newton = _newton(ops, factor, W, regularization)
    return factor, newton, newton.solve(lam, -rx, -rz, -lam2)


def _initial_point(ops: _Operators, factor: PardisoCholesky):
    """CVXOPT's: min |s| s.t. G z + s = h; min |y| s.t. G' y + c = 0; then each cone's
    part shifted inside (one shift for all cones, CVXOPT's, gave a duality gap 1000 times
    the optimum and 6 more iterations on the 591-sphere packing)."""
    lay = ops.lay
    newton = _newton(ops, factor, _Scaling.identity(lay), 0.0)
    z = newton.solve_normal(ops.GT(ops.h))   # G'G z = G' h
    s = ops.h - ops.G(z)
    y = ops.G(newton.solve_normal(-ops.c))          # y = G (G'G)^-1 (-c)
    lay.lift(s, LIFT_FLOOR)
    lay.lift(y, LIFT_FLOOR)
    return z, s, y


class ReuseCache:
    """The operators and the symbolic factorisation of the last problem solved, for the next
    solve of a problem with the same matrices (a sweep's noise draws: only lambda and the
    stresses differ). The caller owns it and passes it to every solve that may share
    them (as CVXPY's ``solver_cache``); one problem's structure is kept at a time (its
    factor's memory stays allocated)."""

    def __init__(self) -> None:
        self._kept: dict[tuple, tuple[_Operators, PardisoCholesky]] = {}

    def take(self, key: tuple) -> tuple[_Operators | None, PardisoCholesky | None]:
        """The kept (operators, factor) for ``key``, removed while in use, or (None, None)."""
        return self._kept.pop(key, (None, None))

    def keep(self, key: tuple, ops: _Operators, factor: PardisoCholesky) -> None:
        self._kept.clear()
        self._kept[key] = (ops, factor)

    def kept(self) -> list[tuple[_Operators, PardisoCholesky]]:
        """What is kept now (at most one pair)."""
        return list(self._kept.values())

    def clear(self) -> None:
        self._kept.clear()


@functools.lru_cache(maxsize=1)
def process_cache() -> ReuseCache:
    """The ReuseCache of this process: a sweep's points in one worker share it (its noise
    draws of one packing keep the matrices, so the factorisation's analysis), and the
    examination of an optimum reuses its solve's."""
    return ReuseCache()


def _fingerprint(problem: Problem) -> str:
    """Hash of what the operators and the factor's pattern depend on: the norm j, the two
    matrices, the unknowns' layout and the friction coefficients (not lambda, not the
    stresses)."""
    h = hashlib.blake2b(digest_size=16)
    h.update(f"j={problem.norm}".encode())
    for A in (problem.A_eq, problem.A_st):
        A = sp.csr_matrix(A)
        h.update(repr(A.shape).encode())
        for part in (A.indptr, A.indices, A.data):
            h.update(np.ascontiguousarray(part).tobytes())
    for part in (problem.first_unknown, problem.frictional, problem.mu):
        h.update(np.ascontiguousarray(part).tobytes())
    return h.hexdigest()


@functools.lru_cache(maxsize=1)
def _thread_pools() -> ThreadpoolController:
    """The loaded thread pools, found once (threadpool_limits looks them up at every call:
    1-15 ms, against 0.1 ms for a kept controller)."""
    return ThreadpoolController()


def _solver_environment(fn):
    """Run ``fn`` with NumPy's BLAS on one thread (its products here are small, and on two
    threads OpenBLAS spent 2.4 times the CPU time of one: 0.68 s against 1.65 s on the
    591-sphere problem, measured beside a two-worker job) and without NumPy's warnings
    for invalid values: an iterate that leaves its cones ends as a "numerical_error"
    status, which the caller reports and falls back from."""
    @functools.wraps(fn)
    def wrapper(problem: Problem, **options) -> Solution:
        with _thread_pools().limit(limits=1, user_api="blas"), np.errstate(invalid="ignore", divide="ignore",
                                                                       over="ignore"):
            return fn(problem, **options)
    return wrapper


@dataclass
class _Iterate:
    """Where the iterations stopped: status, iterations, the point (z, s, y), the last
    residuals and step, and the factor in use (single precision may have given way)."""

    status: str
    it: int
    z: np.ndarray
    pres: float
    dres: float
    factor: PardisoCholesky
    switched_at: int | None


def _residuals(ops: _Operators, z: np.ndarray, s: np.ndarray, y: np.ndarray):
    """(rx, rz, pres, dres, gap, pcost, dcost) at (z, s, y): the residuals of P z + G' y + c = 0
    and G z + s = h, relative as Clarabel measures them, and the duality gap s'y."""
    c, h = ops.c, ops.h
    Gz, GTy, Pz = ops.G(z), ops.GT(y), ops.p * z
    rz, rx = Gz + s - h, GTy + c + Pz
    quadratic = 0.5 * float(z @ Pz)
    pcost, dcost = float(c @ z) + quadratic, float(-h @ y) - quadratic
    gap = float(s @ y)
    pres = float(np.abs(rz).max()) / max(1.0, float(np.abs(h).max() + np.abs(z).max() + np.abs(s).max()))
    dres = float(np.abs(rx).max()) / max(1.0, float(np.abs(c).max() + np.abs(GTy).max() + np.abs(Pz).max()))
    return rx, rz, pres, dres, gap, pcost, dcost


def _direction(ops: _Operators, newton: _Newton, W: _Scaling, lam: np.ndarray, lam2: np.ndarray,
               rx: np.ndarray, rz: np.ndarray, affine, gap: float, s: np.ndarray, y: np.ndarray,
               correctors: int):
    """(dz, ds, dy, step, sigma): Mehrotra's combined direction from the affine one, then up
    to ``correctors`` repeated correctors while the step is short and grows."""
    lay = ops.lay
    dz_a, ds_a, dy_a = affine
    alpha_a = min(1.0, lay.step(s, ds_a), lay.step(y, dy_a))
    mu = gap / lay.degree
    # Mehrotra's centring from the affine step's gap ((1 - alpha_a)^3 measured no better)
    sigma = max(0.0, min(1.0, float((s + alpha_a * ds_a) @ (y + alpha_a * dy_a)) / gap)) ** 3
    # corrector: centring and the second-order term
    cross = lay.prod(W.apply(ds_a, True), W.apply(dy_a))
    bs = -lam2 - cross + sigma * mu * lay.e
    dz, ds, dy = newton.solve(lam, -(1 - sigma) * rx, -(1 - sigma) * rz, bs)
    step = min(lay.step(s, ds), lay.step(y, dy))
    for _ in range(correctors if step < CORRECTOR_BELOW else 0):
        # repeated corrector (Carpenter, Lustig, Mulvey and Shanno 1993): the
        # second-order term of the last direction, kept while the step grows
        cross = lay.prod(W.apply(ds, True), W.apply(dy))
        bs = -lam2 - cross + sigma * mu * lay.e
        d = newton.solve(lam, -(1 - sigma) * rx, -(1 - sigma) * rz, bs)
        longer = min(lay.step(s, d[1]), lay.step(y, d[2]))
        if not longer > step:
            break
        (dz, ds, dy), step = d, longer
    return dz, ds, dy, step, sigma


def _iterate(ops: _Operators, factor: PardisoCholesky, *, tol: float, max_iter: int,
             time_limit: float | None, step_fraction: float, regularization: float,
             threads: int, correctors: int, verbose: bool) -> _Iterate:
    """The predictor-corrector iterations from CVXOPT's initial point (see solve)."""
    lay = ops.lay
    t1 = time.perf_counter()
    status, it, switched_at = "max_iter", 0, None
    z, s, y = _initial_point(ops, factor)
    double_next = False
    pres = dres = np.inf
    alpha = sigma = 0.0
    try:
        for it in range(max_iter + 1):
            rx, rz, pres, dres, gap, pcost, dcost = _residuals(ops, z, s, y)
            gap_abs = abs(pcost - dcost)
            gap_rel = gap_abs / max(1.0, min(abs(pcost), abs(dcost)))
            if verbose:
                print(f"{it:3d} alpha {alpha:.3f} sigma {sigma:.2e} pcost {pcost:.9e} dcost {dcost:.9e} gap {gap:.2e} pres {pres:.2e} dres {dres:.2e}")
            if pres <= tol and dres <= tol and (gap_abs <= tol or gap_rel <= tol):
                status = "optimal"
                break
            if it == max_iter:
                break
            if time_limit is not None and time.perf_counter() - t1 > time_limit:
                status = "time_limit"
                break
            W = _Scaling.of(lay, s, y)
            lam = W.apply(y)
            lam2 = lay.prod(lam, lam)
            single = factor.single
            if single and double_next:
                factor = PardisoCholesky(ops.pattern, threads=threads)
            factor, newton, affine = _predictor(ops, factor, W, regularization, lam, rx, rz, lam2)
            if single and not factor.single:
                switched_at = it  # double from now on
            dz, ds, dy, step, sigma = _direction(ops, newton, W, lam, lam2, rx, rz, affine, gap, s, y, correctors)
            alpha = min(1.0, step_fraction * step)
            if verbose:
                print(f"    Newton residual {newton.residual:.1e}, {newton.cg_steps} CG steps")
            # the refinement now costs more than double precision would: double next time
            double_next = newton.cg_steps * CG_STEP_COST * factor.factor_nnz > 1e6 * factor.factor_mflop
            if not alpha > 1e-10:
                status = "numerical_error"
                break
            z, s, y = z + alpha * dz, s + alpha * ds, y + alpha * dy
    except (PardisoError, np.linalg.LinAlgError, FloatingPointError) as err:
        log.debug("ipm: %s", err)
        status = "numerical_error"
    return _Iterate(status, it, z, pres, dres, factor, switched_at)


def _structure(problem: Problem, cache: ReuseCache | None, threads: int,
               precision: str) -> tuple[tuple | None, _Operators, PardisoCholesky]:
    """(cache key, operators, factor) for ``problem``: taken from ``cache`` when they fit its
    matrices (then set to its lambda and stresses), else built. Problems of LARGE_UNKNOWNS
    unknowns or more are not cached (key None)."""
    small = problem.n_unknowns < LARGE_UNKNOWNS
    key = (_fingerprint(problem), threads, precision) if cache is not None and small else None
    ops, factor = cache.take(key) if key is not None else (None, None)
    if ops is not None:
        return key, ops.for_problem(problem), factor
    ops = _Operators(problem, threads)
    return key, ops, PardisoCholesky(ops.pattern, threads=threads, single=precision == "mixed")


def _keep(cache: ReuseCache | None, key: tuple | None, ops: _Operators, factor: PardisoCholesky,
          precision: str) -> None:
    """Keep ``ops`` and ``factor`` in ``cache`` under ``key``, unless a mixed-precision
    solve gave way to a double factor (the next solve starts single again)."""
    if key is not None and factor.single == (precision == "mixed"):
        cache.keep(key, ops, factor)


@_solver_environment
def solve(
    problem: Problem,
    *,
    tol: float = 1e-8,
    max_iter: int = 100,
    time_limit: float | None = None,
    step_fraction: float = 0.95,
    regularization: float = 1e-16,
    threads: int | None = None,
    precision: str | None = None,
    correctors: int = 1,
    cache: ReuseCache | None = None,
    verbose: bool = False,
) -> Solution:
    """Solve the literal Eq. 12 (see the module docstring). ``tol``: relative duality gap
    and feasibility (Clarabel's criteria); ``threads``: Pardiso's threads (None or 0: MKL's
    default, every core, or MKL_NUM_THREADS, which a sweep's process pool sets to 1 per
    worker; measured on the idle machine, 2 threads took 0.31 s on the 591-sphere
    problem against 0.37 s for 1); ``precision`` "mixed": factor in single
    precision, refined in double (by conjugate gradients once plain refinement stalls),
    until the refinement no longer reaches REFINE_TOL or costs more than a double
    factorisation, then in double; "double" throughout; None: "mixed" from
    LARGE_UNKNOWNS unknowns, else "double"; ``correctors``: most repeated correctors
    per iteration (tried when the step is shorter than CORRECTOR_BELOW); ``cache``: below
    LARGE_UNKNOWNS unknowns, take the operators and the symbolic factorisation from it
    when they fit this problem's matrices and keep this problem's there (None: nothing
    kept). ValueError for a problem form this back-end does not solve."""
    why = supports(problem)
    if why:
        raise ValueError(f"the ipm back-end does not solve {why}; use clarabel")
    if precision not in (None, "double", "mixed"):
        raise ValueError(f"precision must be 'double' or 'mixed', not {precision!r}")
    t0 = time.perf_counter()
    threads = threads or 0
    precision = precision or ("double" if problem.n_unknowns < LARGE_UNKNOWNS else "mixed")
    key, ops, factor = _structure(problem, cache, threads, precision)
    t1 = time.perf_counter()
    run = _iterate(ops, factor, tol=tol, max_iter=max_iter, time_limit=time_limit, step_fraction=step_fraction,
                   regularization=regularization, threads=threads, correctors=correctors, verbose=verbose)
    t2 = time.perf_counter()
    _keep(cache, key, ops, run.factor, precision)
    x = run.z[: ops.n] if np.all(np.isfinite(run.z)) else None
    log.debug("ipm: %s in %d iterations, %.3f s", run.status, run.it, t2 - t1)
    return Solution.from_unknowns(
        problem, x, native_status=run.status, status_map=_STATUS, iterations=run.it,
        primal_residual=run.pres, dual_residual=run.dres, build_seconds=t1 - t0, solve_seconds=t2 - t1,
        solver="ipm", solver_version=f"harness ipm, MKL Pardiso {_mkl_version()}",
        formulation=_formulation(run.factor, precision, run.switched_at))


@_solver_environment
def least_norm_on_slice(problem: Problem, *, through: np.ndarray, weight: float, tol: float = 1e-10,
                        max_iter: int = 100, time_limit: float | None = None, threads: int | None = None,
                        cache: ReuseCache | None = None) -> tuple[str, np.ndarray | None]:
    """(status, scaled unknowns) of min weight/2 |x|^2 + lam |A_eq (x - x0)| + |A_st (x - x0)|
    over the friction cones, x0 = ``through``: the exact penalty form of the least-norm point
    of the slice {x feasible : A x = A x0} (the norms vanish on the slice and grow linearly
    off it, so for a small enough ``weight`` the minimiser lies on the slice; the caller
    checks that it does). The operators and symbolic factorisation are those of the problem
    (taken from and kept in ``cache`` like :func:`solve`). j = 2 only (ValueError else)."""
    if problem.norm != 2 or supports(problem):
        raise ValueError("the slice selection is for the ipm's j = 2 problems")
    threads = threads or 0
    key, ops, factor = _structure(problem, cache, threads, "double")
    ops.set_offsets(ops.A1 @ through, ops.A2 @ through)
    ops.p[: ops.n] = weight
    run = _iterate(ops, factor, tol=tol, max_iter=max_iter, time_limit=time_limit, step_fraction=0.95,
                   regularization=1e-16, threads=threads, correctors=1, verbose=False)
    _keep(cache, key, ops, run.factor, "double")  # the next user resets lambda, b and P (for_problem)
    x = run.z[: ops.n] if np.all(np.isfinite(run.z)) else None
    log.debug("ipm least-norm selection: %s in %d iterations", run.status, run.it)
    return run.status, x


def _formulation(factor: PardisoCholesky, precision: str, switched_at: int | None) -> str:
    return (f"normal equations, {factor.factor_nnz} in the factor, {factor.factor_mflop} Mflop per factorisation"
            + ("" if precision == "double" else
               f", single precision until iteration {switched_at}" if switched_at is not None
               else ", single precision throughout"))


def _mkl_version() -> str:
    try:
        return importlib.metadata.version("mkl")
    except importlib.metadata.PackageNotFoundError:
        return "(system)"
