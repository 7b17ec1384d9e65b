"""The fallback chain: a solve that does not reach an optimum is retried with other
settings of the same problem, each of which leaves the optimiser unchanged.

    solution = solve_with_fallback(problem, "auto", {"tol": 1e-8})

The first attempt is the caller's own set-up; the next ones are only tried after a
non-optimal status. The returned Solution names the attempt that gave it
(``Solution.attempt``) and lists every attempt tried with its status
(``Solution.attempts``); when none is optimal it is the last attempt's, with its status.
An attempt the back-end calls optimal is refuted (kept as "inaccurate") when an earlier
attempt reached an objective lower by more than the tolerance, at a point that satisfies
the constraints: measured on
method 2 after a 1 km origin shift, where Clarabel called "Solved" points whose objective
was 4-5 times that of its own numerical-error iterates. A solution whose forces are all
zero is flagged ``degenerate`` (a result of the method, e.g. method 1 with missing contacts).
Which attempt rescues which case was measured on Tables VII/VIII (see DEFAULT_CHAIN).
"""

from __future__ import annotations

import dataclasses
import logging
from dataclasses import dataclass, field
from typing import TYPE_CHECKING, Any

import numpy as np

from .problem import Problem
from .solution import Solution
from .solvers import DEFAULT_SOLVER, get_solver
from .solvers.auto import COMMON_OPTIONS, choose
from .solvers.common import pyramid_rows

if TYPE_CHECKING:
    from .solvers.ipm_ import ReuseCache

log = logging.getLogger(__name__)


@dataclass(frozen=True)
class Attempt:
    """One set-up: back-end keyword overrides, whether the problem is block-scaled
    (Problem.block_scaled: one scalar per norm, the optimiser unchanged), and the back-end
    (None: the caller's; another one gets only the caller's COMMON_OPTIONS)."""

    label: str
    options: dict[str, Any] = field(default_factory=dict)
    block_scaled: bool = False
    solver: str | None = None


#: Clarabel retries, in order. Clarabel bounds its equilibration to [1e-4, 1e4] by default,
#: while method 2's rows after a unit change or an origin shift are up to 1e6 apart: wider
#: bounds, then one scalar per norm block, then the auxiliary formulation with QDLDL.
#: Measured on the 591-sphere Table VII/VIII cases (seed 2022, replicate 0) that the
#: default left non-optimal: wide equilibration rescued method 2 with noise or missing
#: contacts after the origin shift (lambda = 1), with exact data at lambda = 10 and
#: Fig. 10's triaxial point; block scaling the withheld-stress cases of method 1;
#: aux/QDLDL method 2 after the unit change. Method 2 after the 1 km origin shift at
#: lambda = 0.1 and 10 stays non-optimal through the whole chain: there the objective at
#: the true forces (6e-8 N m, exact stresses) is 100 times below every attempt's, so the
#: interior point cannot reach that optimum in double precision.
CLARABEL_CHAIN: tuple[Attempt, ...] = (
    Attempt("wide equilibration", dict(equilibrate_max_scaling=1e8, equilibrate_min_scaling=1e-8,
                                       equilibrate_max_iter=50)),
    Attempt("block-scaled", block_scaled=True),
    Attempt("block-scaled, wide equilibration",
            dict(equilibrate_max_scaling=1e8, equilibrate_min_scaling=1e-8,
                 equilibrate_max_iter=50), block_scaled=True),
    Attempt("aux/qdldl", dict(formulation="aux", linear_solver="qdldl")),
)

#: back-end name -> its retries (a back-end absent here gets no retry). The structured
#: interior point falls back on Clarabel and its chain.
DEFAULT_CHAIN: dict[str, tuple[Attempt, ...]] = {
    "clarabel": CLARABEL_CHAIN,
    "ipm": (Attempt("clarabel", solver="clarabel"),
            *(dataclasses.replace(a, solver="clarabel") for a in CLARABEL_CHAIN)),
}


def run_attempt(problem: Problem, solver: str, options: dict[str, Any], attempt: Attempt,
                cache: ReuseCache | None = None) -> Solution:
    """One attempt; objective and residual norms always those of the original ``problem``.
    ``cache`` goes to the structured interior point ("ipm", or "auto" choosing it)."""
    if attempt.solver is not None and attempt.solver != solver:
        options = {k: v for k, v in options.items() if k in COMMON_OPTIONS}
        solver = attempt.solver
    solve = get_solver(solver)
    target = problem.block_scaled() if attempt.block_scaled else problem
    kept = {"cache": cache} if cache is not None and solver in ("ipm", "auto") else {}
    sol = solve(target, **{**options, **attempt.options}, **kept)
    if attempt.block_scaled:
        x = problem.unknowns(sol.forces_n)
        sol = dataclasses.replace(sol, objective=problem.objective_value(x),
                                  objective_terms=problem.residual_norms(x))
    return sol


#: an optimal attempt is refuted when an earlier, constraint-feasible attempt reached an
#: objective lower by more than this fraction of it and by more than the solve's
#: tolerance of the objective at f = 0 (:func:`margin`: an optimum certified to a gap of
#: tol may lie that far above the true one; near a zero optimum, exact stresses, 1e-14
#: against 1e-15 refutes nothing)
REFUTE_RELATIVE = 1e-6
#: the back-ends' default tolerance, for a caller that gives none
DEFAULT_TOL = 1e-8
#: constraint violation (scaled units, relative to max(1, max |x|)) below which an
#: attempt's point counts as feasible
FEASIBLE_VIOLATION = 1e-7
#: scaled unknowns (forces in units of the problem's force scale, a typical contact
#: force) below this are zero: the interior point ends 2e-8 to 5e-8 from the apex when
#: f = 0 is the optimum (measured on method 1 with 1 % of the contacts missing)
ZERO_FORCE_SCALED = 1e-6


def margin(problem: Problem, objective: float, tol: float) -> float:
    """How far above another point's objective a point may lie and still be optimal
    (physical units, those of ``objective``): the larger of REFUTE_RELATIVE of it and
    ``tol`` of the objective at f = 0 (the solver's tolerance on the problem's own scale,
    so the same in any unit of length). The one margin of the fallback chain's
    refutation and of the examination (harness.inference.optimal_set.certify)."""
    return max(REFUTE_RELATIVE * objective, tol * problem.objective_value(np.zeros(problem.n_unknowns)))


def violation(problem: Problem, x: np.ndarray) -> float:
    """Largest violation of the constraints (f_n >= 0, cones or pyramid, and K_eq f = 0
    for method 1) at scaled unknowns x, relative to max(1, max |x|); inf if x is not finite."""
    if not np.all(np.isfinite(x)):
        return np.inf
    first, fr = problem.first_unknown, np.flatnonzero(problem.frictional)
    v = [0.0, float(-x[first].min(initial=0.0))]
    if len(fr) and problem.cone == "soc":
        f = first[fr]
        v.append(float((np.hypot(x[f + 1], x[f + 2]) - problem.mu[fr] * x[f]).max()))
    elif len(fr):
        v.append(float((pyramid_rows(problem) @ x).max()))
    if problem.method == 1:
        v.append(float(np.abs(problem.A_eq @ x).max(initial=0.0)))
    return max(v) / max(1.0, float(np.abs(x).max(initial=0.0)))


def rounding_floor(problem: Problem) -> float:
    """The rounding error of the objective (scaled units) at forces of the problem's force
    scale: eps (lam || |A_eq| u || + || |A_st| u + |b| ||) with u one normal force of 1 per
    contact, the error of a single rounding per row (a lower estimate: the sums add more).
    Measured on the 591-sphere packings, method 2: <= 5e-10 as given and after the unit
    change, 6e-8 to 8e-7 after the 1 km origin shift (lever arms 3e6 particle radii)."""
    u = np.zeros(problem.n_unknowns)
    u[problem.first_unknown] = 1.0
    eps = float(np.finfo(float).eps)
    lam = 0.0 if problem.lam is None else problem.lam
    eq = np.linalg.norm(abs(problem.A_eq) @ u)
    st = np.linalg.norm(abs(problem.A_st) @ u + np.abs(problem.b))
    return eps * (lam * eq + st)


def _feasible_copy(problem: Problem, x: np.ndarray) -> np.ndarray | None:
    """x made feasible for methods 2 and 3 with exact cones (normal forces clipped at 0,
    tangential parts shrunk into the cone), x itself if it is feasible, else None."""
    if not np.all(np.isfinite(x)):
        return None
    if violation(problem, x) <= FEASIBLE_VIOLATION:
        return x
    if problem.method == 1 or problem.cone != "soc":
        return None
    y = x.copy()
    first = problem.first_unknown
    y[first] = np.maximum(y[first], 0.0)
    fr = np.flatnonzero(problem.frictional)
    f = first[fr]
    t = np.hypot(y[f + 1], y[f + 2])
    shrink = np.minimum(1.0, problem.mu[fr] * y[f] / np.maximum(t, np.finfo(float).tiny))
    y[f + 1] *= shrink
    y[f + 2] *= shrink
    return y


def unsolvable(problem: Problem, points: list[np.ndarray], tol: float) -> str:
    """Why no attempt can certify an optimum of ``problem`` in double precision, or "".

    The back-ends stop at a gap below tol x max(1, |objective|) (scaled units). The
    optimum is at most the objective of any feasible point: of x = 0 and of each of
    ``points`` made feasible (_feasible_copy). When the objective's rounding error at the
    problem's force scale (rounding_floor) exceeds tol x max(1, that bound), the gap the
    back-ends test is below the error of the objective itself: an "optimal" status would
    certify nothing. Only the literal sum of 2-norms is judged (the form measured)."""
    if problem.objective != "norm" or problem.norm != 2:
        return ""
    scale = problem.force_scale_n * problem.length_scale_m
    best = problem.objective_value(np.zeros(problem.n_unknowns)) / scale
    for x in points:
        y = _feasible_copy(problem, x)
        if y is not None:
            best = min(best, problem.objective_value(y) / scale)
    floor = rounding_floor(problem)
    if floor <= tol * max(1.0, best):
        return ""
    return (f"not solvable in double precision: the objective's rounding error at the force scale, {floor:.1e}, "
            f"exceeds the tolerance {tol:g} x max(1, {best:.2e}) of a feasible point's objective (scaled units)")


def _refuted(problem: Problem, sol: Solution, earlier: list[tuple[str, Solution]], tol: float) -> str:
    """The label of an earlier feasible attempt whose objective beats ``sol``'s by more
    than :func:`margin`, or ""."""
    allowed = margin(problem, sol.objective, tol)
    for label, other in earlier:
        x = problem.unknowns(other.forces_n)
        if violation(problem, x) <= FEASIBLE_VIOLATION and other.objective < sol.objective - allowed:
            return label
    return ""


def solve_with_fallback(
    problem: Problem,
    solver: str = DEFAULT_SOLVER,
    options: dict[str, Any] | None = None,
    chain: tuple[Attempt, ...] | None = None,
    *,
    cache: ReuseCache | None = None,
) -> Solution:
    """Solve with the caller's set-up, then each attempt of ``chain`` (default: the
    back-end's DEFAULT_CHAIN entry) until one is optimal, or until ``unsolvable`` says no
    attempt can certify an optimum. ``solve_seconds`` of the result covers every attempt
    (its ``build_seconds`` the last one's); ``cache``: the ipm's (ipm_.ReuseCache)."""
    options = dict(options or {})
    if solver == "auto":
        solver = choose(problem, options)
    chain = DEFAULT_CHAIN.get(solver, ()) if chain is None else chain
    tried: list[str] = []
    earlier: list[tuple[str, Solution]] = []
    sol, label = None, ""
    seconds = 0.0
    tol = float(options.get("tol", DEFAULT_TOL))
    for i, attempt in enumerate((Attempt("as given"), *chain)):
        if i and (why := unsolvable(problem, [problem.unknowns(s.forces_n) for _, s in earlier], tol)):
            tried.append(f"stopped: {why}")
            break
        sol, label = run_attempt(problem, solver, options, attempt, cache), attempt.label
        seconds += sol.build_seconds + sol.solve_seconds
        tried.append(f"{attempt.label}: {sol.status}")
        if sol.ok:
            beaten_by = _refuted(problem, sol, earlier, tol)
            if not beaten_by:
                break
            # the back-end called optimal a point that a feasible earlier point beats
            tried[-1] += f" (refuted: {beaten_by!r} reached a lower objective)"
            sol = dataclasses.replace(sol, status="inaccurate")
        log.info("%s attempt %r: %s (%s); trying the next", solver, attempt.label, sol.status,
                 sol.native_status)
        earlier.append((attempt.label, sol))
    assert sol is not None
    x = problem.unknowns(sol.forces_n)
    degenerate = bool(sol.ok and np.abs(x).max(initial=0.0) <= ZERO_FORCE_SCALED
                      and np.abs(problem.b).max(initial=0.0) > 0)
    # the time of every attempt: a retry is part of the cost of this point
    return dataclasses.replace(sol, attempt=label, attempts=tuple(tried),
                               solve_seconds=seconds - sol.build_seconds, degenerate=degenerate)
