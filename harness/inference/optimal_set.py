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

from .attempts import FEASIBLE_VIOLATION, margin, violation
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
#: weights of |x|^2 / n_c (scaled forces) tried in the ipm's exact-penalty slice selection:
#: on the 591-sphere packing with 80 % withheld 1 left the slice (|A (x - x0)| 1e-8 of |A x0|),
#: 1e-2 stayed on it and found the least-norm point within 1e-4 (relative) of Clarabel's
SLICE_WEIGHTS = (1e-2, 1e-3, 1e-4)
#: the selection's |A (x - x0)| at most this fraction of |A x0|: on the slice
SLICE_RELATIVE = 1e-9
#: the ipm's gap and feasibility tolerances in that selection: at 1e-10 its Newton equations
#: lost their accuracy before the gap closed on 591 spheres with 90 % withheld (the face is
#: degenerate), at 1e-9 it stopped optimal within 1e-5 (relative) of Clarabel's point
SLICE_TOL = 1e-9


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
    import scipy.sparse.linalg as spla  # ~0.25 s of import: only where the rank is tested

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
    is an equality-constrained QP: where the structured interior point solves the problem's
    form, as its exact penalty (:func:`ipm_.least_norm_on_slice`, kept when it lands on the
    slice), else, or failing that, Clarabel's solve of the QP itself.
    Otherwise (j = 1, or that solve failing) the regularised problem min objective(x) +
    eps |x|^2 (Clarabel): when its minimiser x* is optimal (objective within the margin),
    every y of the optimal set has |y| >= |x*| (compare the regularised objectives), so x*
    is the least-norm point; at a zero optimum the penalty is exact for any small eps (the
    objective grows linearly away from the face); eps shrinks by 100 until that holds
    (REGULARISATIONS). Failing that, the definition itself: min |x|^2 with the objective
    bounded (slow: the set is thin)."""
    bound = optimum + margin(problem, optimum, tol)
    if x_opt is not None and problem.norm == 2:
        for select in (_ipm_selection, lambda p, x0: _clarabel_selection(p, slice_through=x0)):
            x = select(problem, x_opt)
            if x is not None and problem.objective_value(x) <= bound:
                return x
    for eps in REGULARISATIONS:
        x = _clarabel_selection(problem, regularisation=eps)
        if x is not None and problem.objective_value(x) <= bound:
            return x
    return _clarabel_selection(problem, bound=bound)


def _ipm_selection(problem: Problem, x_opt: np.ndarray) -> np.ndarray | None:
    """The least-norm point of the slice through ``x_opt`` by the ipm's exact penalty (the
    first of SLICE_WEIGHTS whose optimum lies on the slice), or None (the form is not the
    ipm's, or no weight lands on the slice)."""
    from .solvers import ipm_

    if ipm_.supports(problem):
        return None
    A = sp.vstack([problem.A_eq, problem.A_st]).tocsr()
    on = SLICE_RELATIVE * float(np.linalg.norm(A @ x_opt))
    for weight in SLICE_WEIGHTS:
        status, x = ipm_.least_norm_on_slice(problem, through=x_opt, weight=weight / max(problem.n_contacts, 1),
                                             tol=SLICE_TOL, cache=ipm_.process_cache())
        if status == "optimal" and x is not None and float(np.linalg.norm(A @ (x - x_opt))) <= on:
            return x
        log.info("least-norm selection (ipm, weight %g): %s", weight, status)
    return None


class _Rows:
    """Rows of h - G z in a product of cones over z = (x, auxiliary variables), block by block."""

    def __init__(self, n_z: int):
        self.n_z, self.G, self.h, self.cones = n_z, [], [], []

    def add(self, G: sp.spmatrix, h: np.ndarray, cones: list) -> None:
        if G.shape[0]:
            self.G.append(sp.csr_matrix(G))
            self.h.append(np.asarray(h, float))
            self.cones.extend(cones)

    def at(self, M: sp.spmatrix, col: int = 0) -> sp.csr_matrix:
        """M placed at column ``col`` of a block of width n_z."""
        M = sp.coo_matrix(M)
        return sp.csr_matrix((M.data, (M.row, M.col + col)), shape=(M.shape[0], self.n_z))

    def unit(self, j: int) -> sp.csr_matrix:
        return sp.csr_matrix(([1.0], ([0], [j])), shape=(1, self.n_z))


def _feasible_set(rows: _Rows, problem: Problem) -> None:
    """f_n >= 0 and the friction cones (or pyramids); A_eq x = 0 for method 1."""
    import clarabel

    if problem.cone == "soc":
        C, frictionless = soc_rows(problem)
        S = normal_rows(problem)[frictionless]
        rows.add(rows.at(-S), np.zeros(S.shape[0]), [clarabel.NonnegativeConeT(S.shape[0])])
        rows.add(rows.at(-C), np.zeros(C.shape[0]), [clarabel.SecondOrderConeT(3)] * (C.shape[0] // 3))
    else:
        G = sp.vstack([-normal_rows(problem), pyramid_rows(problem)])
        rows.add(rows.at(G), np.zeros(G.shape[0]), [clarabel.NonnegativeConeT(G.shape[0])])
    if problem.method == 1:
        rows.add(rows.at(problem.A_eq), np.zeros(problem.A_eq.shape[0]), [clarabel.ZeroConeT(problem.A_eq.shape[0])])


def _n_auxiliary(problem: Problem) -> int:
    """Auxiliary variables of the objective: elementwise bounds t >= |r| (j = 1), one norm
    bound per term (j = 2), none for the squared objective."""
    eq_term = problem.method != 1
    if problem.norm == 1:
        return (problem.A_eq.shape[0] if eq_term else 0) + problem.A_st.shape[0]
    return 0 if problem.objective == "squared" else (2 if eq_term else 1)


def _objective(rows: _Rows, problem: Problem, bound: float | None) -> tuple[sp.csr_matrix, np.ndarray]:
    """Rows for the objective's auxiliary variables and (P, q) of the objective itself, or,
    with ``bound`` (scaled units), the objective bounded instead and (0, 0)."""
    import clarabel

    n, n_z = problem.n_unknowns, rows.n_z
    A1, A2, b = problem.A_eq, problem.A_st, problem.b
    m1, m2 = A1.shape[0], A2.shape[0]
    lam = 0.0 if problem.lam is None else problem.lam
    eq_term = problem.method != 1
    cost, P = np.zeros(n_z), sp.csr_matrix((n_z, n_z))
    if problem.norm == 1:
        k = n
        for A, rhs, w in ((A1, np.zeros(m1), lam), (A2, b, 1.0))[0 if eq_term else 1:]:
            T = rows.at(sp.identity(A.shape[0]), k)
            rows.add(sp.vstack([rows.at(A) - T, -rows.at(A) - T]), np.concatenate([rhs, -rhs]),
                     [clarabel.NonnegativeConeT(2 * A.shape[0])])
            cost[k:k + A.shape[0]] = w
            k += A.shape[0]
    elif problem.objective == "squared":
        M = sp.vstack([np.sqrt(lam) * A1, A2]) if eq_term else A2
        d = np.concatenate([np.zeros(m1), b]) if eq_term else b
        if bound is not None:
            rows.add(sp.vstack([sp.csr_matrix((1, n_z)), -rows.at(M)]), np.concatenate([[np.sqrt(bound)], -d]),
                     [clarabel.SecondOrderConeT(M.shape[0] + 1)])
            return sp.csr_matrix((n_z, n_z)), np.zeros(n_z)
        return sp.csr_matrix(2.0 * (M.T @ M)), -2.0 * (M.T @ d)  # no auxiliary variables
    else:
        if eq_term:
            rows.add(sp.vstack([-rows.unit(n), -rows.at(A1)]), np.zeros(m1 + 1), [clarabel.SecondOrderConeT(m1 + 1)])
        v = n + 1 if eq_term else n
        rows.add(sp.vstack([-rows.unit(v), -rows.at(A2)]), np.concatenate([[0.0], -b]),
                 [clarabel.SecondOrderConeT(m2 + 1)])
        cost[n], cost[v] = (lam, 1.0) if eq_term else (1.0, 1.0)
    if bound is not None:
        rows.add(sp.csr_matrix(cost), np.array([bound]), [clarabel.NonnegativeConeT(1)])
        return sp.csr_matrix((n_z, n_z)), np.zeros(n_z)
    return P, cost


def _clarabel_selection(problem: Problem, *, regularisation: float | None = None, bound: float | None = None,
                        slice_through: np.ndarray | None = None) -> np.ndarray | None:
    """Over the feasible set: min objective + regularisation |x|^2 / n_c (``regularisation``),
    min |x|^2 subject to objective <= bound (physical units, ``bound``), or min |x|^2 subject
    to A_eq x = A_eq x0 and A_st x = A_st x0 (``slice_through`` = x0); scaled unknowns."""
    import clarabel

    n = problem.n_unknowns
    if slice_through is not None:
        rows = _Rows(n)
        _feasible_set(rows, problem)
        A = sp.vstack([problem.A_eq, problem.A_st])
        rows.add(A, A @ slice_through, [clarabel.ZeroConeT(A.shape[0])])
        return _solve(rows, sp.identity(n, format="csc"), np.zeros(n), n)
    n_aux = _n_auxiliary(problem)
    rows = _Rows(n + n_aux)
    _feasible_set(rows, problem)
    scale = problem.force_scale_n * problem.length_scale_m
    scale = scale**2 if problem.objective == "squared" else scale
    P, q = _objective(rows, problem, None if bound is None else bound / scale)
    weight = np.ones(n) if bound is not None else np.full(n, 2.0 * regularisation / max(problem.n_contacts, 1))
    return _solve(rows, P + sp.diags(np.r_[weight, np.zeros(n_aux)]), q, n)


def _solve(rows: _Rows, P: sp.spmatrix, q: np.ndarray, n: int) -> np.ndarray | None:
    """Clarabel on min 1/2 z'Pz + q'z subject to ``rows``: the first n entries of z."""
    import clarabel

    settings = clarabel.DefaultSettings()
    settings.verbose = False
    settings.tol_gap_abs = settings.tol_gap_rel = settings.tol_feas = SELECTION_TOL
    G, h = sp.vstack(rows.G, format="csc"), np.concatenate(rows.h)
    result = clarabel.DefaultSolver(sp.triu(P, format="csc"), q, G, h, rows.cones, settings).solve()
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
