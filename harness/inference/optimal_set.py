"""What the optimum of one inference problem says about the forces (spec section 7a).

Two questions about a solve, answered from the problem itself, whatever back-end solved it:

- **Known answer.** When the true forces are feasible and their objective is at the
  zero level (exact stresses: the objective is non-negative, so they attain the optimum up
  to the DEM's equilibrium residual), the method's exact answer is known. A solver point
  whose objective exceeds the true forces' by more than the solve's tolerance is then
  not optimal, whatever its back-end said.
- **Identified.** The optimal set may be a face rather than a point (more unknowns than
  independent equations). At a zero optimum it is a point exactly when the stacked
  equations have full column rank (tested by the smallest eigenvalue of A^T A); otherwise,
  and wherever there are more unknowns than equations, a second stage selects the
  least-norm forces (smallest sum of |f|^2) on the optimal set and compares them with the
  solver's point. More equations than unknowns at a nonzero optimum is assumed to pin the
  forces (``identified_by = "assumed"``).
"""

from __future__ import annotations

import logging
from collections.abc import Callable
from dataclasses import dataclass
from typing import Literal

import numpy as np
import scipy.sparse as sp
import scipy.sparse.linalg as spla

from .attempts import FEASIBLE_VIOLATION, REFUTE_RELATIVE, violation
from .problem import Problem
from .solvers.common import normal_rows, pyramid_rows, soc_rows

log = logging.getLogger(__name__)

Selection = Literal["least_norm", "solver"]
#: how a point of a non-identified optimum is chosen, unless the settings say otherwise
DEFAULT_SELECTION: Selection = "least_norm"
#: the true forces' objective at most this fraction of the objective at f = 0 (||b||) counts as
#: the zero level: the DEM's accepted snapshots have |K_eq f| / |K_st f| <= 1e-6 (README)
ZERO_OBJECTIVE_RELATIVE = 1e-5
#: the forces moved by more than this (relative 2-norm) between two points of the optimal
#: set: the optimum does not pin them. Identified optima moved by at most ~1e-5 in the
#: measurements of tests/test_optimal_set.py, non-identified ones by 1e-2 to 1e-1.
MOVED_RELATIVE = 1e-3
#: Clarabel's gap and feasibility tolerances in the least-norm selection
SELECTION_TOL = 1e-9
#: the weights eps of the regularised selections tried, per contact and in scaled forces (a
#: typical |x|^2 per contact is O(1)): 1e-2 was exact at the zero optima measured
REGULARISATIONS = (1e-2, 1e-4)
#: smallest / largest eigenvalue of A^T A below this: the equations are rank deficient
RANK_RELATIVE = 1e-12


@dataclass(frozen=True)
class OptimalSet:
    """The verdict on one solve.

    ``identified``: the optimum pins the forces (None: could not be tested);
    ``identified_by``: "rank" (zero optimum, full column rank), "second_stage",
    "assumed" (more equations than unknowns, nonzero optimum) or why untested;
    ``moved``: relative 2-norm distance between the solver's forces and the least-norm
    selection (NaN when no second stage ran); ``selection_forces_n``: that selection
    (N_c, 3) in N, or None; ``certified``: the true forces attain the optimum (None: no
    ground truth); ``true_objective``: their objective in the problem's units."""

    identified: bool | None
    identified_by: str
    moved: float = float("nan")
    selection_forces_n: np.ndarray | None = None
    certified: bool | None = None
    true_objective: float = float("nan")
    #: why the solver's "optimal" point is not optimal (the true forces beat it), or ""
    refuted: str = ""

    def reported(self, solver_forces_n: np.ndarray, selection: Selection) -> tuple[np.ndarray, np.ndarray | None]:
        """(the forces to report, the other point of the optimal set or None): the
        least-norm selection where the optimum does not pin the forces and ``selection``
        asks for it, else the solver's point."""
        if self.identified is False and self.selection_forces_n is not None:
            if selection == "least_norm":
                return self.selection_forces_n, solver_forces_n
            return solver_forces_n, self.selection_forces_n
        return solver_forces_n, None

    def record(self) -> dict[str, object]:
        """The JSON-able fields (for a result's info and the tidy table)."""
        return {"identified": self.identified, "identified_by": self.identified_by,
                "optimum_moved": self.moved, "certified": self.certified,
                "true_objective": self.true_objective, "refuted_by_truth": self.refuted}


def zero_level(problem: Problem) -> float:
    """The objective below which a point is at the zero optimum: ZERO_OBJECTIVE_RELATIVE of
    the objective at f = 0 (physical units of the problem's objective)."""
    return ZERO_OBJECTIVE_RELATIVE * problem.objective_value(np.zeros(problem.n_unknowns))


def margin(problem: Problem, objective: float, tol: float) -> float:
    """How far above another point's objective a point may lie and still be optimal: the
    larger of REFUTE_RELATIVE of its objective and ``tol`` of the objective at f = 0 (the
    solver's tolerance on the problem's own scale, so the same in any unit of length)."""
    return max(REFUTE_RELATIVE * objective, tol * problem.objective_value(np.zeros(problem.n_unknowns)))


def certify(problem: Problem, objective: float, optimal: bool, true_forces_n: np.ndarray, tol: float,
            centred: Problem | None = None) -> tuple[bool, float, str]:
    """(certified, objective of the true forces, why the solver's point is refuted or "").

    Certified: the true forces are feasible and at the zero level of ``centred`` (default
    ``problem``): a problem with the same zero set about the particle centres, since after
    an origin shift the lever arms multiply the DEM's force residual by 1e6 in the
    problem's own objective. A point called optimal is refuted when its ``objective``
    exceeds the true forces' by more than :func:`margin`."""
    centred = centred or problem
    forces = np.nan_to_num(true_forces_n)
    x = problem.unknowns(forces)
    true_obj = problem.objective_value(x)
    feasible = violation(problem, x) <= FEASIBLE_VIOLATION
    certified = bool(feasible and centred.objective_value(centred.unknowns(forces)) <= zero_level(centred))
    refuted = ""
    if feasible and optimal and objective > true_obj + margin(problem, objective, tol):
        refuted = f"refuted: the true forces reach objective {true_obj:.3g} against {objective:.3g}"
    return certified, true_obj, refuted


def full_column_rank(problem: Problem) -> bool:
    """Whether the stacked equations [A_eq; A_st] have full column rank: the smallest
    eigenvalue of A^T A (inverse iteration on a sparse LU factor) above RANK_RELATIVE of the
    largest. Row operations and row scalings keep the rank, so a problem with the same
    contacts and stress rows but lever arms about the particle centres gives the answer of
    an origin-shifted one without its conditioning."""
    A = sp.vstack([problem.A_eq, problem.A_st]).tocsc()
    if A.shape[0] < A.shape[1]:
        return False
    AtA = (A.T @ A).tocsc()
    top = float(spla.eigsh(AtA, k=1, which="LA", return_eigenvectors=False, tol=1e-3)[0])
    shift = 1e-3 * RANK_RELATIVE * top
    try:
        lu = spla.splu(AtA + shift * sp.identity(AtA.shape[0], format="csc"),
                       permc_spec="MMD_AT_PLUS_A", options={"SymmetricMode": True})
    except RuntimeError:  # exactly singular
        return False
    v = np.random.default_rng(0).standard_normal(AtA.shape[0])
    low = np.inf
    for _ in range(20):
        v = lu.solve(v / np.linalg.norm(v))
        low, previous = 1.0 / np.linalg.norm(v), low
        if abs(low - previous) <= 1e-2 * low or low < RANK_RELATIVE * top:
            break
    return bool(low - shift > RANK_RELATIVE * top)


def least_norm_selection(problem: Problem, optimum: float, tol: float,
                         x_opt: np.ndarray | None = None) -> np.ndarray | None:
    """Scaled unknowns of the least-norm point of the optimal set {x feasible, objective <=
    optimum + margin}, or None when no solve reaches it.

    For j = 2 (sum of norms or squared), given an optimal point ``x_opt``: every optimal
    point has the same residuals (the squared objective is strictly convex in them; a sum of
    2-norms could only trade them along their own rays, and at a zero optimum they vanish),
    so the optimal set is the slice {x feasible : A x = A x_opt}, and its least-norm point
    is an equality-constrained QP that an interior point solves in the usual ~20 iterations.
    Otherwise (j = 1, or that solve failing) the regularised problem min objective(x) +
    eps |x|^2 (Clarabel): when its minimiser x* is optimal (objective within the margin),
    every y of the optimal set has |y| >= |x*| (compare the regularised objectives), so x*
    is the least-norm point; at a zero optimum the penalty is exact for any small eps (the
    objective grows linearly away from the face); eps shrinks by 100 until that holds
    (REGULARISATIONS). Failing that, the definition itself: min |x|^2 with the objective
    bounded (slow: the set is thin)."""
    bound = optimum + margin(problem, optimum, tol)
    if x_opt is not None and problem.norm == 2:
        x = _clarabel_selection(problem, slice_through=x_opt)
        if x is not None and problem.objective_value(x) <= bound:
            return x
    for eps in REGULARISATIONS:
        x = _clarabel_selection(problem, regularisation=eps)
        if x is not None and problem.objective_value(x) <= bound:
            return x
    return _clarabel_selection(problem, bound=bound)


def _clarabel_selection(problem: Problem, *, regularisation: float | None = None, bound: float | None = None,
                        slice_through: np.ndarray | None = None) -> np.ndarray | None:
    """Over the feasible set: min objective + regularisation |x|^2 / n_c (``regularisation``),
    min |x|^2 subject to objective <= bound (physical units, ``bound``), or min |x|^2 subject
    to A_eq x = A_eq x0 and A_st x = A_st x0 (``slice_through`` = x0); scaled unknowns."""
    import clarabel

    scale = problem.force_scale_n * problem.length_scale_m
    scale = scale**2 if problem.objective == "squared" else scale
    n = problem.n_unknowns
    A1, A2, b = problem.A_eq, problem.A_st, problem.b
    m1, m2 = A1.shape[0], A2.shape[0]
    lam = 0.0 if problem.lam is None else problem.lam
    eq_term = problem.method != 1
    if slice_through is not None:
        n_aux = 0
    elif problem.norm == 1:
        n_aux = (m1 if eq_term else 0) + m2  # t >= |residual|, elementwise
    elif problem.objective == "squared":
        n_aux = 0
    else:
        n_aux = 2 if eq_term else 1
    n_z = n + n_aux
    G_rows, h_rows, cones = [], [], []

    def add(G: sp.spmatrix, h: np.ndarray, cone: list) -> None:
        if G.shape[0]:
            G_rows.append(sp.csr_matrix(G))
            h_rows.append(np.asarray(h, float))
            cones.extend(cone)

    def at(M: sp.spmatrix, col: int = 0) -> sp.csr_matrix:
        M = sp.coo_matrix(M)
        return sp.csr_matrix((M.data, (M.row, M.col + col)), shape=(M.shape[0], n_z))

    def e(j: int) -> sp.csr_matrix:
        return sp.csr_matrix(([1.0], ([0], [j])), shape=(1, n_z))

    if problem.cone == "soc":
        C, frictionless = soc_rows(problem)
        S = normal_rows(problem)[frictionless]
        add(at(-S), np.zeros(S.shape[0]), [clarabel.NonnegativeConeT(S.shape[0])])
        add(at(-C), np.zeros(C.shape[0]), [clarabel.SecondOrderConeT(3)] * (C.shape[0] // 3))
    else:
        G = sp.vstack([-normal_rows(problem), pyramid_rows(problem)])
        add(at(G), np.zeros(G.shape[0]), [clarabel.NonnegativeConeT(G.shape[0])])
    if slice_through is not None:
        A = sp.vstack([A1, A2])
        return _solve(sp.vstack(G_rows + [sp.csr_matrix(A)], format="csc"),
                      np.concatenate(h_rows + [A @ slice_through]), [*cones, clarabel.ZeroConeT(A.shape[0])],
                      sp.identity(n, format="csc"), np.zeros(n), n)
    if not eq_term:
        add(at(A1), np.zeros(m1), [clarabel.ZeroConeT(m1)])
    cost = np.zeros(n_z)  # the objective, linear in the auxiliary variables
    P = sp.csr_matrix((n_z, n_z))
    if problem.norm == 1:
        k = n
        for A, rhs, w in ((A1, np.zeros(m1), lam), (A2, b, 1.0))[0 if eq_term else 1:]:
            m = A.shape[0]
            T = at(sp.identity(m), k)
            add(sp.vstack([at(A) - T, -at(A) - T]), np.concatenate([rhs, -rhs]), [clarabel.NonnegativeConeT(2 * m)])
            cost[k:k + m] = w
            k += m
    elif problem.objective == "squared":
        M = sp.vstack([np.sqrt(lam) * A1, A2]) if eq_term else A2
        d = np.concatenate([np.zeros(m1), b]) if eq_term else b
        if bound is not None:
            add(sp.vstack([sp.csr_matrix((1, n_z)), -at(M)]), np.concatenate([[np.sqrt(bound / scale)], -d]),
                [clarabel.SecondOrderConeT(M.shape[0] + 1)])
        else:
            P = sp.csr_matrix(2.0 * (M.T @ M))  # n_z = n: no auxiliary variables
            cost[:n] = -2.0 * (M.T @ d)
    else:
        if eq_term:
            add(sp.vstack([-e(n), -at(A1)]), np.zeros(m1 + 1), [clarabel.SecondOrderConeT(m1 + 1)])
        v = n + 1 if eq_term else n
        add(sp.vstack([-e(v), -at(A2)]), np.concatenate([[0.0], -b]), [clarabel.SecondOrderConeT(m2 + 1)])
        cost[n], cost[v] = (lam, 1.0) if eq_term else (1.0, 1.0)
    if bound is not None:
        if problem.norm == 1 or problem.objective != "squared":
            add(sp.csr_matrix(cost), np.array([bound / scale]), [clarabel.NonnegativeConeT(1)])
        P, q = sp.diags(np.r_[np.ones(n), np.zeros(n_aux)]), np.zeros(n_z)
    else:
        P = P + sp.diags(np.r_[np.full(n, 2.0 * regularisation / max(problem.n_contacts, 1)), np.zeros(n_aux)])
        q = cost
    return _solve(sp.vstack(G_rows, format="csc"), np.concatenate(h_rows), cones, P, q, n)


def _solve(G: sp.spmatrix, h: np.ndarray, cones: list, P: sp.spmatrix, q: np.ndarray, n: int) -> np.ndarray | None:
    """Clarabel on min 1/2 z'Pz + q'z subject to h - G z in ``cones``: the first n entries of z."""
    import clarabel

    settings = clarabel.DefaultSettings()
    settings.verbose = False
    settings.tol_gap_abs = settings.tol_gap_rel = settings.tol_feas = SELECTION_TOL
    result = clarabel.DefaultSolver(sp.triu(P, format="csc"), q, sp.csc_matrix(G), h, cones, settings).solve()
    if str(result.status) not in ("Solved", "AlmostSolved"):
        log.info("least-norm selection: %s", result.status)
        return None
    return np.asarray(result.x[:n])


def examine(problem: Problem, forces_n: np.ndarray, objective: float, optimal: bool, *, tol: float,
            true_forces_n: np.ndarray | None = None,
            centred: Callable[[], Problem] | None = None) -> OptimalSet:
    """Certify a solve against the true forces (when given) and test whether its optimum
    pins the forces. ``forces_n``, ``objective`` and ``optimal``: the solver's point, its
    objective (the problem's units) and whether the back-end called it optimal;
    ``centred``: makes the problem with the same contacts and rows about the particle
    centres (method 3's; the zero level and the rank test are taken on it, since an origin
    shift changes neither but ruins the conditioning); default ``problem`` itself."""
    made: list[Problem] = []

    def about_centres() -> Problem:
        if not made:
            made.append(centred() if centred else problem)
        return made[0]

    certified, true_obj, refuted = None, float("nan"), ""
    if true_forces_n is not None:
        certified, true_obj, refuted = certify(problem, objective, optimal, true_forces_n, tol, about_centres())
    known = {"certified": certified, "true_objective": true_obj, "refuted": refuted}
    more_unknowns = problem.n_unknowns > problem.n_equations
    at_zero = bool(certified) or bool(optimal and objective <= zero_level(problem))
    if at_zero and not more_unknowns and full_column_rank(about_centres()):
        return OptimalSet(True, "rank", **known)
    if not optimal or refuted:
        return OptimalSet(None, "not tested: the solve is not optimal", **known)
    if not at_zero and not more_unknowns:
        return OptimalSet(True, "assumed", **known)
    x = least_norm_selection(problem, objective, tol, x_opt=problem.unknowns(forces_n))
    if x is None:
        return OptimalSet(None, "not tested: the least-norm selection failed", **known)
    chosen = problem.forces(x)
    moved = float(np.linalg.norm(chosen - forces_n) / max(np.linalg.norm(forces_n), 1e-300))
    return OptimalSet(moved <= MOVED_RELATIVE, "second_stage", moved, chosen, **known)
