"""Back-ends agree: Clarabel vs OSQP (squared + pyramid), Clarabel vs CVXPY (literal Eq. 12).

The noisy optimum is flat, so objective values and metrics are compared, not raw forces.
"""

from __future__ import annotations

import numpy as np
import pytest

from harness.inference import InferenceSettings, build_problem, infer, solve
from harness.perturbations import add_stress_noise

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
    from harness.metrics import force_errors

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
