"""Back-ends agree: Clarabel vs OSQP (squared + pyramid), Clarabel vs CVXPY (literal Eq. 12).

The noisy optimum is flat, so objective values and metrics are compared, not raw forces.
"""

from __future__ import annotations

import numpy as np
import pytest

from harness.inference import InferenceSettings, build_problem, infer, solve
from harness.data.perturbations import add_stress_noise

from .synthetic import lattice_packing


@pytest.fixture(scope="module")
def noisy():
    ds = lattice_packing(5, seed=21, mean_force_n=0.1)
    return add_stress_noise(ds, 1.0, np.random.default_rng(1))


@pytest.mark.parametrize("method", [1, 3])
def test_clarabel_and_osqp_agree_on_squared_pyramid(noisy, method):
    settings = dict(method=method, objective="squared", cone="pyramid", facets=6)
    a = infer(noisy, InferenceSettings(**settings))
    b = infer(noisy, InferenceSettings(**settings, solver="osqp", tol=1e-9))
    assert b.solution.status == "optimal"
    assert abs(a.solution.objective - b.solution.objective) <= 1e-5 * a.solution.objective
    assert abs(a.force_errors["all"].f_e - b.force_errors["all"].f_e) < 1e-3
    # theta_e is the loosest: near-zero tangential parts of weak contacts sit in a flat
    # valley of the objective (measured 0.4 deg apart for method 1 at equal objective)
    assert abs(a.force_errors["all"].theta_e - b.force_errors["all"].theta_e) < 1.0


def cvxpy_literal(pb):
    """Eq. 12 written directly in CVXPY (global forces, exact cones)."""
    cp = pytest.importorskip("cvxpy")
    x = cp.Variable(pb.n_unknowns)
    first = pb.first_unknown
    fr = np.flatnonzero(pb.frictional)
    cons = [x[first] >= 0]
    if len(fr):
        tang = cp.vstack([x[first[fr] + 1], x[first[fr] + 2]])
        cons.append(cp.SOC(cp.multiply(pb.mu[fr], x[first[fr]]), tang, axis=0))
    obj = pb.lam * cp.norm(pb.A_eq @ x, 2) + cp.norm(pb.A_st @ x - pb.b, 2)
    prob = cp.Problem(cp.Minimize(obj), cons)
    prob.solve(solver="CLARABEL")
    return prob, x.value


def test_clarabel_and_cvxpy_agree_on_literal_form(noisy):
    pb = build_problem(noisy)
    ours = solve(pb, tol=1e-9)
    prob, x = cvxpy_literal(pb)
    assert prob.status == "optimal"
    theirs = pb.objective_value(x)
    assert abs(ours.objective - theirs) <= 1e-6 * theirs
    from harness.inference.metrics import force_errors

    ea = force_errors(ours.forces_n, noisy.force_n, noisy.contact_normal)
    eb = force_errors(pb.forces(x), noisy.force_n, noisy.contact_normal)
    assert abs(ea.f_e - eb.f_e) < 1e-3 and abs(ea.theta_e - eb.theta_e) < 0.1


@pytest.mark.parametrize("formulation", ["aux", "direct"])
@pytest.mark.parametrize("kw", [dict(), dict(norm=1), dict(objective="squared"), dict(method=1)])
def test_clarabel_formulations_agree(noisy, formulation, kw):
    pb = build_problem(noisy, **kw)
    ref = solve(pb, formulation="aux", tol=1e-9)
    got = solve(pb, formulation=formulation, linear_solver="qdldl")
    assert got.status == "optimal"
    assert abs(got.objective - ref.objective) <= 1e-6 * ref.objective


def test_literal_optimum_is_a_weighted_squared_optimum(noisy):
    """KKT of Eq. 12: x* also minimises w ||A_eq x||^2 + ||A_st x - b||^2 (same cones) with
    w = lambda ||r_st*|| / ||r_eq*||, so the squared form with that weight reproduces the
    literal optimum (the basis of an outer-weight solution strategy)."""
    import dataclasses

    pb = build_problem(noisy)
    lit = solve(pb, tol=1e-10)
    eq, st_ = lit.objective_terms
    w = pb.lam * st_ / eq
    sq = solve(dataclasses.replace(pb, objective="squared", lam=w), tol=1e-10)
    x = pb.unknowns(sq.forces_n)
    assert abs(pb.objective_value(x) - lit.objective) <= 1e-6 * lit.objective


def origin_form(pb, ds):
    """Method 1 as spec section 5 writes it: K_eq and K_st with lever arms from the origin."""
    import dataclasses

    import scipy.sparse as sp

    from harness.mechanics.operators import build_operators

    ops = build_operators(ds, lever="origin", kappa="unit")
    L = pb.length_scale_m
    return dataclasses.replace(pb, A_eq=sp.csr_matrix(ops.K_eq @ pb.basis) / L,
                               A_st=sp.csr_matrix(ops.K_st @ pb.basis) / L)


def test_method1_centred_form_has_the_origin_forms_optimum(noisy):
    """build_problem writes method 1 about the particle centres: the same feasible set
    (K_eq^o = T K_eq^c, T invertible) and, on it, the same objective. Checked at the
    optimum of each: both objectives agree, and each optimum is feasible for the other."""
    centred = build_problem(noisy, method=1)
    origin = origin_form(centred, noisy)
    a = solve(centred, tol=1e-10)
    b = solve(origin, tol=1e-10)
    assert a.status == b.status == "optimal"
    xa, xb = centred.unknowns(a.forces_n), centred.unknowns(b.forces_n)
    assert abs(origin.objective_value(xa) - b.objective) <= 1e-6 * b.objective
    assert abs(centred.objective_value(xb) - a.objective) <= 1e-6 * a.objective
    scale = np.linalg.norm(centred.A_eq @ xa) + np.linalg.norm(centred.A_st @ xa)
    assert np.linalg.norm(origin.A_eq @ xa) <= 1e-6 * scale


def test_method1_survives_an_origin_shift(noisy):
    """The -1 km shift that stopped the origin form with a numerical error: the centred
    form solves it to the unshifted optimum."""
    from harness.data.perturbations import shift_origin

    base = solve(build_problem(noisy, method=1))
    moved_ds = shift_origin(noisy, (-1000.0, -1000.0, -1000.0))
    moved = solve(build_problem(moved_ds, method=1))
    assert moved.status == "optimal"
    assert abs(moved.objective - base.objective) <= 1e-6 * base.objective
    assert solve(origin_form(build_problem(moved_ds, method=1), moved_ds)).status != "optimal"


@pytest.mark.parametrize("kw", [dict(), dict(norm=1), dict(objective="squared"), dict(method=1),
                                dict(method=2, lam=0.1)])
def test_block_scaling_leaves_the_optimiser_unchanged(noisy, kw):
    """One scalar per norm block (Problem.block_scaled) divides the objective by a constant:
    the optimum of the scaled problem, evaluated in the original, is the original optimum."""
    pb = build_problem(noisy, **kw)
    scaled = pb.block_scaled()
    assert scaled.A_eq.shape == pb.A_eq.shape and not np.allclose(scaled.b, pb.b)
    ref = solve(pb)
    got = solve(scaled)
    assert ref.status == got.status == "optimal"
    assert abs(pb.objective_value(pb.unknowns(got.forces_n)) - ref.objective) <= 1e-6 * ref.objective


def test_fallback_chain_records_the_attempt_that_succeeded(noisy):
    from harness.inference.attempts import Attempt, solve_with_fallback

    pb = build_problem(noisy)
    sol = solve_with_fallback(pb, options=dict(max_iter=3),
                              chain=(Attempt("more iterations", dict(max_iter=200)),))
    assert sol.status == "optimal" and sol.attempt == "more iterations"
    assert sol.attempts == ("as given: max_iter", "more iterations: optimal")
    ref = solve(pb)
    assert abs(sol.objective - ref.objective) <= 1e-7 * ref.objective
    assert sol.solve_seconds >= ref.solve_seconds * 0.1  # both attempts are timed
    alone = solve_with_fallback(pb, options=dict(max_iter=3), chain=())
    assert alone.status == "max_iter" and alone.attempts == ("as given: max_iter",)


def test_an_optimal_status_beaten_by_an_earlier_feasible_point_is_refuted(noisy):
    """A loose-tolerance 'optimal' whose objective a tight (but unfinished) earlier
    iterate beats is kept as inaccurate, with the reason in the attempts."""
    from harness.inference.attempts import Attempt, solve_with_fallback, violation

    pb = build_problem(noisy)
    # Clarabel, whose 13th iterate is still short of tol 1e-10 here (the ipm gets there)
    sol = solve_with_fallback(pb, "clarabel", options=dict(tol=1e-10, max_iter=13),
                              chain=(Attempt("loose", dict(tol=1e-1, max_iter=200)),))
    first = solve(pb, "clarabel", tol=1e-10, max_iter=13)
    assert first.status != "optimal" and violation(pb, pb.unknowns(first.forces_n)) <= 1e-7
    assert sol.status == "inaccurate" and "refuted" in sol.attempts[-1], sol.attempts


def test_a_lower_objective_refutes_only_beyond_the_tolerance(noisy):
    """An earlier point lower by less than the solve's tolerance does not refute an
    optimum (near a zero optimum every objective is within tol of it)."""
    import dataclasses

    from harness.inference.attempts import _refuted

    pb = build_problem(noisy)
    sol = solve(pb, "clarabel")
    near_zero = dataclasses.replace(sol, objective=7e-14)
    lower = [("as given", dataclasses.replace(sol, objective=1e-15))]
    assert _refuted(pb, near_zero, lower, tol=1e-8) == ""
    assert _refuted(pb, near_zero, lower, tol=1e-16) == "as given"
    clearly_lower = [("as given", dataclasses.replace(sol, objective=sol.objective * 0.9))]
    assert _refuted(pb, sol, clearly_lower, tol=1e-8) == "as given"


def test_refutation_does_not_depend_on_the_unit_of_length(noisy):
    """The same two points, the objective in N m or in N um (x 1e6 for the moments, the
    stress rows' unit too): the margin is the solver's tolerance of the objective at
    f = 0, so the verdict is the same (an absolute margin of tol in N m was not)."""
    import dataclasses

    from harness.data.perturbations import apply_chain
    from harness.inference.attempts import _refuted

    metres = build_problem(noisy, method=2, lam=1.0)
    micrometres = build_problem(apply_chain(noisy, [("unit_change", {"metres_per_unit": 1e-6})], seed=0),
                                method=2, lam=1.0)
    verdicts = []
    for pb in (metres, micrometres):
        sol = solve(pb, "clarabel")
        at_zero = pb.objective_value(np.zeros(pb.n_unknowns))
        for mine, other in ((1e-7, 0.5e-7), (1e-7, 0.95e-7), (1e-3, 0.5e-3)):
            lower = [("as given", dataclasses.replace(sol, objective=other * at_zero))]
            verdicts.append(_refuted(pb, dataclasses.replace(sol, objective=mine * at_zero), lower, tol=1e-8))
    assert verdicts[:3] == verdicts[3:] == ["as given", "", "as given"]


def test_a_zero_optimum_is_flagged_degenerate(noisy):
    """A method-1 problem whose only feasible point is f = 0 (here: the hard constraint
    says the normal forces, all >= 0, sum to zero) is optimal and flagged degenerate."""
    import dataclasses

    import scipy.sparse as sp

    from harness.inference.attempts import solve_with_fallback

    pb = build_problem(noisy, method=1)
    ones = sp.csr_matrix(np.ones((1, pb.n_contacts)))
    A_eq = sp.csr_matrix((ones @ sp.csr_matrix(
        (np.ones(pb.n_contacts), (np.arange(pb.n_contacts), pb.first_unknown)),
        shape=(pb.n_contacts, pb.n_unknowns))))
    zero_only = dataclasses.replace(pb, A_eq=A_eq)
    sol = solve_with_fallback(zero_only)
    assert sol.status == "optimal" and sol.degenerate
    assert not solve_with_fallback(pb).degenerate


def test_a_problem_beyond_double_precision_stops_the_chain_with_its_reason():
    """Method 2 after a 1 km origin shift, exact stresses: the objective's rounding error
    at the force scale is above the tolerance of any gap near the optimum, so the chain
    stops after the first attempt and says why; unshifted, the same check passes."""
    from harness.data.perturbations import shift_origin
    from harness.inference.attempts import rounding_floor, solve_with_fallback, unsolvable

    ds = lattice_packing(5, seed=21, mean_force_n=0.1)
    here = build_problem(ds, method=2, lam=10.0)
    moved = build_problem(shift_origin(ds, (-1000.0, -1000.0, -1000.0)), method=2, lam=10.0)
    assert rounding_floor(here) < 1e-9 < 1e-8 < rounding_floor(moved)
    assert unsolvable(here, [here.unknowns(ds.force_n)], 1e-8) == ""
    assert "not solvable in double precision" in unsolvable(moved, [moved.unknowns(ds.force_n)], 1e-8)
    # x = 0 alone bounds the optimum only by |b|: a tolerance relative to that is reachable
    assert unsolvable(moved, [], 1e-8) == ""
    sol = solve_with_fallback(moved, "clarabel")
    assert sol.status != "optimal" and sol.attempt == "as given", sol.attempts
    assert len(sol.attempts) == 2 and sol.attempts[-1].startswith("stopped: not solvable"), sol.attempts
