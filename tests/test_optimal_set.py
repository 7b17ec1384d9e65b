"""Whether the optimum pins the forces, and the known answer of exact stresses (spec 7a):
tested on the 80-sphere LIGGGHTS packing, with both solver back-ends."""

from __future__ import annotations

import numpy as np
import pytest
import scipy.sparse as sp

from harness.data.perturbations import add_stress_noise, drop_stresses, shift_origin
from harness.inference import InferenceSettings, infer
from harness.inference import optimal_set as osx
from harness.inference import solve
from harness.inference.problem import build_problem
from harness.inference.solvers import ipm_

from .datafiles import small_dataset

BACKENDS = ("ipm", "clarabel")


@pytest.fixture(scope="module")
def exact():
    return small_dataset()


def test_exact_stresses_are_certified_and_pinned_by_rank(exact):
    res = infer(exact, InferenceSettings(solver="clarabel"), require_optimal=False)
    os_ = res.optimal_set
    assert os_.certified and os_.identified and os_.identified_by == "rank"
    assert os_.true_objective <= osx.zero_level(res.problem)
    assert res.metrics["f_e"] < 1e-6


def test_half_the_stresses_withheld_is_still_pinned_but_nine_tenths_is_not(exact):
    half = drop_stresses(exact, n_p=0.5, rng=np.random.default_rng(1))
    most = drop_stresses(exact, n_p=0.9, rng=np.random.default_rng(1))
    assert osx.full_column_rank(build_problem(half))
    assert not osx.full_column_rank(build_problem(most))  # 556 unknowns, 528 equations


@pytest.fixture(scope="module")
def underdetermined(exact):
    """Exact stresses, 90 % withheld: the optimal set (objective 0) is a face."""
    ds = drop_stresses(exact, n_p=0.9, rng=np.random.default_rng(1))
    return {b: infer(ds, InferenceSettings(solver=b), truth=exact, require_optimal=False) for b in BACKENDS}


def test_a_face_of_optima_is_flagged_with_its_spread(underdetermined):
    for res in underdetermined.values():
        os_ = res.optimal_set
        assert res.solution.ok and os_.certified
        assert os_.identified is False and os_.identified_by == "second_stage"
        assert os_.moved > osx.MOVED_RELATIVE
        assert res.spread["f_e"] > 1e-3  # the solver's own point is elsewhere on the face


def test_two_back_ends_report_the_same_selection_of_a_face(underdetermined):
    """The documented selection (least-norm) is a property of the optimum: the
    solver-invariance tolerances hold where the solvers' own points do not."""
    ipm, cla = (underdetermined[b] for b in BACKENDS)
    assert abs(ipm.metrics["f_e"] - cla.metrics["f_e"]) <= 1e-4
    assert abs(ipm.metrics["theta_e_deg"] - cla.metrics["theta_e_deg"]) <= 0.05


def test_the_solver_selection_reports_the_back_ends_own_point(exact, underdetermined):
    ds = drop_stresses(exact, n_p=0.9, rng=np.random.default_rng(1))
    res = infer(ds, InferenceSettings(solver="clarabel", selection="solver"), truth=exact, require_optimal=False)
    np.testing.assert_array_equal(res.forces_n, res.solution.forces_n)
    chosen = underdetermined["clarabel"]
    assert abs(res.metrics["f_e"] - chosen.metrics["f_e"]) == pytest.approx(chosen.spread["f_e"], abs=1e-9)


def test_noise_with_more_equations_than_unknowns_is_pinned(exact):
    """The rule behind identified_by = "assumed": at a nonzero optimum with more equations
    than unknowns the second stage finds the solver's point again."""
    noisy = add_stress_noise(exact, scale=1.0, rng=np.random.default_rng(4))
    p = build_problem(noisy)
    res = infer(noisy, InferenceSettings(solver="clarabel"), truth=exact, require_optimal=False)
    assert res.optimal_set.identified_by == "assumed" and res.optimal_set.certified is False
    x = osx.least_norm_selection(p, res.solution.objective, 1e-8)
    moved = np.linalg.norm(p.forces(x) - res.solution.forces_n) / np.linalg.norm(res.solution.forces_n)
    assert moved <= osx.MOVED_RELATIVE


def test_a_point_the_true_forces_beat_is_not_optimal(exact):
    p = build_problem(exact)
    worse = 0.9 * exact.force_n  # feasible, objective far above the true forces' ~0
    objective = p.objective_value(p.unknowns(worse))
    certified, true_obj, refuted = osx.certify(p, objective, True, exact.force_n, 1e-8)
    assert certified and refuted.startswith("refuted") and true_obj < objective
    verdict = osx.examine(p, worse, objective, True, tol=1e-8, true_forces_n=exact.force_n)
    assert verdict.refuted and verdict.identified  # pinned by rank: the known answer is f_GT


def test_the_known_answer_survives_an_origin_shift(exact):
    """Method 2 after a 1 km origin shift: the rank test runs on the centred problem (same
    rank, sane conditioning), so the cell's exact answer is known whatever the solve gives."""
    shifted = shift_origin(exact)
    res = infer(shifted, InferenceSettings(method=2, solver="clarabel"), require_optimal=False)
    assert res.optimal_set.certified and res.optimal_set.identified
    assert res.optimal_set.identified_by == "rank"


def test_selection_is_a_checked_setting():
    with pytest.raises(Exception, match="selection = 'closest'"):
        InferenceSettings(selection="closest")
    assert InferenceSettings().selection == osx.DEFAULT_SELECTION == "least_norm"


@pytest.mark.parametrize("form", [{"norm": 1}, {"objective": "squared"}, {"method": 1}, {"cone": "pyramid"}])
def test_every_eq12_form_has_a_least_norm_selection(exact, form):
    """The selection is on the optimal set of the form solved: its objective is the optimum's."""
    ds = drop_stresses(exact, n_p=0.9, rng=np.random.default_rng(1))
    res = infer(ds, InferenceSettings(solver="clarabel", **form), truth=exact, require_optimal=False)
    os_ = res.optimal_set
    assert res.solution.ok and os_.identified_by == "second_stage" and os_.selection_forces_n is not None
    p = res.problem
    chosen = p.objective_value(p.unknowns(os_.selection_forces_n))
    assert chosen <= res.solution.objective + osx.margin(p, res.solution.objective, 1e-8)
    assert np.linalg.norm(os_.selection_forces_n) <= np.linalg.norm(res.solution.forces_n) * (1 + 1e-6)



@pytest.fixture(scope="module", params=["exact", "noisy"])
def face(request, exact):
    """(problem, the ipm's point) on a face of optima: 90 % of the stresses withheld, exact
    (zero optimum) or under the paper's noise (a nonzero optimum; 556 unknowns, 528 equations)."""
    ds = exact if request.param == "exact" else add_stress_noise(exact, scale=1.0, rng=np.random.default_rng(4))
    p = build_problem(drop_stresses(ds, n_p=0.9, rng=np.random.default_rng(1)))
    sol = solve(p, "ipm")
    assert sol.status == "optimal"
    return p, p.unknowns(sol.forces_n)


def test_the_ipm_selection_moves_along_a_face_of_exact_optima(exact):
    ds = drop_stresses(exact, n_p=0.9, rng=np.random.default_rng(1))
    p = build_problem(ds)
    x0 = p.unknowns(solve(p, "ipm").forces_n)
    fast = osx._ipm_selection(p, x0)
    assert np.linalg.norm(p.forces(fast) - p.forces(x0)) > osx.MOVED_RELATIVE * np.linalg.norm(p.forces(x0))


def _off_slice(p, x, x0):
    A = sp.vstack([p.A_eq, p.A_st])
    return np.linalg.norm(A @ (x - x0)) / np.linalg.norm(A @ x0)


def test_the_ipm_finds_clarabels_least_norm_point_of_the_slice(face):
    """The exact-penalty selection in the ipm and Clarabel's equality-constrained QP: the
    same point of {x feasible : A x = A x0}, the ipm's not farther from the origin."""
    p, x0 = face
    fast, ref = osx._ipm_selection(p, x0), osx._clarabel_selection(p, slice_through=x0)
    assert fast is not None and _off_slice(p, fast, x0) <= osx.SLICE_RELATIVE
    assert fast @ fast <= (ref @ ref) * (1 + 1e-6)
    assert np.linalg.norm(fast - ref) <= 1e-4 * np.linalg.norm(ref)


def test_a_selection_that_leaves_the_slice_is_not_kept(face, monkeypatch):
    """Too large a weight on |x|^2 makes the penalty inexact: the minimiser trades residual
    for norm, and the check on |A (x - x0)| refuses it."""
    p, x0 = face
    status, x = ipm_.least_norm_on_slice(p, through=x0, weight=1e3 / p.n_contacts, tol=osx.SLICE_TOL)
    assert status == "optimal" and _off_slice(p, x, x0) > osx.SLICE_RELATIVE
    monkeypatch.setattr(osx, "SLICE_WEIGHTS", (1e3,))
    assert osx._ipm_selection(p, x0) is None
