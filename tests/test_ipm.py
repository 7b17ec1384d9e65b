"""The structured interior point (harness.inference.solvers.ipm_): its cone algebra, and
agreement with Clarabel on the literal Eq. 12 (same optimum, same metrics)."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
from hypothesis import example, given, settings
from hypothesis import strategies as st

from harness.data.dataset import Dataset
from harness.inference import InferenceSettings, build_problem, infer, solve
from harness.inference.attempts import solve_with_fallback
from harness.inference.solvers import auto, cones, ipm_
from harness.data.perturbations import add_stress_noise

pytestmark = pytest.mark.skipif(not auto.mkl_available(), reason="MKL (pip install mkl) is not installed")

PACKING = Path(__file__).parents[1] / "datasets" / "uniaxial_E1GPa_P0.1MPa"


#: entries of a direction: zero, or of a size a solver meets (not 1e-300)
ENTRY = st.floats(-10, 10).filter(lambda v: v == 0 or abs(v) > 1e-6)


def _interior(draw, d: int) -> np.ndarray:
    body = np.array(draw(st.lists(st.floats(-10, 10), min_size=d - 1, max_size=d - 1)))
    return np.concatenate([[np.linalg.norm(body) + draw(st.floats(1e-3, 10))], body])


@st.composite
def cone_sizes(draw):
    """Cone starts of a product of 1 to 4 cones of sizes 1 (half-lines) to 6."""
    sizes = draw(st.lists(st.integers(1, 6), min_size=1, max_size=4))
    return np.concatenate([[0], np.cumsum(sizes)]).astype(np.int64)


@st.composite
def interior_points(draw, count: int):
    """(starts, count points inside every cone)."""
    starts = draw(cone_sizes())
    return starts, [np.concatenate([_interior(draw, int(b - a)) for a, b in zip(starts[:-1], starts[1:])])
                    for _ in range(count)]


@st.composite
def point_and_vector(draw):
    """(starts, a point inside every cone, a vector of the same size)."""
    starts, (x,) = draw(interior_points(1))
    return starts, x, np.array(draw(st.lists(ENTRY, min_size=len(x), max_size=len(x))))


def _close(a, b, rel=1e-8):
    return np.allclose(a, b, rtol=rel, atol=rel * max(1.0, float(np.abs(b).max())))


@settings(max_examples=200, deadline=None)
@given(interior_points(2))
def test_nesterov_todd_scaling_maps_both_points_to_the_same_lambda(case):
    starts, (s, y) = case
    eta, v = cones.nt_scaling(starts, s, y)
    W = lambda x, p: cones.scale(starts, eta, v, x, p)  # noqa: E731
    assert _close(W(y, 1), W(s, -1))
    assert _close(W(W(y, -1), 1), y, 1e-9)
    # the squared scaling in one pass equals two applications
    assert _close(W(y, 2), W(W(y, 1), 1))
    assert _close(W(y, -2), W(W(y, -1), -1))


@settings(max_examples=200, deadline=None)
@given(interior_points(2))
def test_friction_blocks_are_the_inverse_squared_scaling(case):
    starts, (s, y) = case
    if len(s) < 3:
        return
    starts3 = np.arange(0, 3 * (len(s) // 3) + 1, 3)  # the same entries, cut into 3-cones
    s, y = s[:starts3[-1]].copy(), y[:starts3[-1]].copy()
    cones.lift(starts3, s, 1e-3)
    cones.lift(starts3, y, 1e-3)
    eta, v = cones.nt_scaling(starts3, s, y)
    d = np.tile([0.3, 1.0, 1.0], len(eta))
    upper = cones.inverse_square_upper3(eta, v, d).reshape(-1, 6)
    for k in range(len(eta)):
        M = np.column_stack([cones.scale(starts3, eta, v, np.eye(len(s))[:, 3 * k + j], -2)[3 * k:3 * k + 3]
                             for j in range(3)])
        M = d[:3, None] * M * d[None, :3]
        assert _close(upper[k], M[np.triu_indices(3)])


@settings(max_examples=200, deadline=None)
@given(point_and_vector())
@example((np.array([0, 2]), np.array([2.0, 1.0]), np.array([np.nextafter(9.0, 0.0), -9.0])))  # along the boundary
def test_step_length_stops_on_the_boundary(case):
    starts, x, d = case
    alpha = cones.max_step(starts, x, d)
    scale = lambda p: max(1.0, float(np.abs(p).max()))  # noqa: E731
    if np.isinf(alpha):
        assert cones.min_eig(starts, x + 10.0 * d).min() >= -1e-9 * scale(x + 10 * d)
    else:
        edge = x + alpha * d
        assert abs(cones.min_eig(starts, edge).min()) <= 1e-7 * scale(edge)
        assert cones.min_eig(starts, x + 0.99 * alpha * d).min() > -1e-12 * scale(edge)


@settings(max_examples=100, deadline=None)
@given(point_and_vector())
def test_jordan_division_inverts_the_product(case):
    starts, lam, rhs = case
    x = cones.div(starts, lam, rhs)
    assert np.allclose(cones.prod(starts, lam, x), rhs, atol=1e-7 * max(1.0, np.abs(x).max() * np.abs(lam).max()))
    e = cones.identity(starts, len(lam))
    assert np.array_equal(cones.prod(starts, e, rhs), rhs)


def test_mkl_sparse_products_equal_scipys():
    import scipy.sparse as sp
    from harness.inference.solvers.mkl import SparseProduct

    rng = np.random.default_rng(5)
    A = sp.random(300, 200, density=0.05, format="csr", random_state=rng)
    x = rng.standard_normal(200)
    for threads in (1, 2):
        assert np.array_equal(SparseProduct(A, threads) @ x, A @ x)  # rows summed in order
    with pytest.raises(ValueError, match="takes a vector of 200"):
        SparseProduct(A) @ rng.standard_normal(300)


@pytest.fixture(scope="module")
def packing():
    exact = Dataset.load(PACKING)
    return exact, add_stress_noise(exact, 1.0, np.random.default_rng(0))


@pytest.mark.parametrize("method, lam, norm", [(3, 1.0, 2), (3, 100.0, 2), (3, 0.01, 2), (2, 1.0, 2),
                                              (3, 1.0, 1), (3, 100.0, 1), (2, 0.1, 1)])
def test_ipm_reaches_clarabels_optimum(packing, method, lam, norm):
    pb = build_problem(packing[1], method=method, lam=lam, norm=norm)
    ref = solve(pb, "clarabel", tol=1e-10)
    sol = solve(pb, "ipm")
    assert sol.status == "optimal"
    assert abs(sol.objective - ref.objective) <= 1e-7 * ref.objective
    assert sol.solver == "ipm" and sol.iterations < 40


def test_one_norm_normal_equations_are_the_newton_matrix(packing):
    """j = 1: the bounds eliminated (Schur complement) and put back must solve the full
    normal equations P + G' W^-2 G, at a point far from central (scalings 1e-8 to 1)."""
    pb = build_problem(packing[1], norm=1)
    newton, r = _ill_conditioned_newton(pb, single=False)
    assert isinstance(newton, ipm_._NewtonOneNorms) and len(r) == newton.ops.n_z
    newton.ops.p[:] = 0.5  # a quadratic term on every unknown, the bounds too
    newton = ipm_._newton(newton.ops, newton.factor, newton.W, 1e-16)
    dz = newton.solve_normal(r)
    assert np.linalg.norm(r - newton.matvec(dz)) <= 1e-9 * np.linalg.norm(r)
    # the slice selection of the optimal set is for j = 2 only
    with pytest.raises(ValueError, match="j = 2"):
        ipm_.least_norm_on_slice(pb, through=np.zeros(pb.n_unknowns), weight=1.0)


def test_the_norms_do_not_share_a_cache_entry(packing):
    cache = ipm_.ReuseCache()
    two = solve(build_problem(packing[1]), "ipm", threads=1, cache=cache)
    one_pb = build_problem(packing[1], norm=1)  # the same matrices, another problem
    one = solve(one_pb, "ipm", threads=1, cache=cache)
    ((ops, _),) = cache.kept()
    assert ops.norm == 1 and one.status == two.status == "optimal"
    assert one.objective == pytest.approx(solve(one_pb, "clarabel", tol=1e-10).objective, rel=1e-7)


def test_mixed_precision_reaches_the_same_optimum(packing):
    pb = build_problem(packing[1])
    double, mixed = solve(pb, "ipm"), solve(pb, "ipm", precision="mixed")
    assert mixed.status == "optimal" and "single precision" in mixed.formulation
    assert abs(mixed.objective - double.objective) <= 1e-8 * double.objective
    with pytest.raises(ValueError, match="precision"):
        solve(pb, "ipm", precision="half")


def test_ipm_recovers_exact_dem_forces(packing):
    exact = packing[0]
    res = infer(exact, InferenceSettings(solver="ipm"))
    assert res.solution.solver == "ipm" and res.solution.status == "optimal"
    assert res.metrics["f_e"] < 1e-5


def test_auto_uses_ipm_where_it_applies_and_clarabel_elsewhere(packing):
    noisy = packing[1]
    assert auto.choose(build_problem(noisy)) == "ipm"
    assert auto.choose(build_problem(noisy, norm=1)) == "ipm"
    for kw in (dict(method=1), dict(objective="squared"), dict(cone="pyramid")):
        pb = build_problem(noisy, **kw)
        assert ipm_.supports(pb)
        assert auto.choose(pb) == "clarabel"
        with pytest.raises(ValueError, match="use clarabel"):
            ipm_.solve(pb)
    # an option only Clarabel takes names Clarabel
    assert auto.choose(build_problem(noisy), {"linear_solver": "faer"}) == "clarabel"
    assert infer(noisy, InferenceSettings(method=1), truth=packing[0]).solution.solver == "clarabel"


def test_a_failed_ipm_solve_falls_back_on_clarabel(packing):
    pb = build_problem(packing[1])
    sol = solve_with_fallback(pb, "auto", {"max_iter": 3})
    # three iterations stop the ipm; Clarabel's chain gets only the common options, so it
    # also stops: every attempt is recorded, none is called optimal
    assert sol.attempts[0] == "as given: max_iter"
    assert sol.attempts[1].startswith("clarabel: ")
    sol = solve_with_fallback(pb, "ipm", {"step_fraction": 1e-12})
    assert sol.attempts[0].startswith("as given: ") and not sol.attempts[0].endswith("optimal")
    assert sol.attempts[1] == "clarabel: optimal" and sol.solver == "clarabel" and sol.ok


def test_repeated_correctors_reach_the_same_optimum_in_fewer_iterations(packing):
    pb = build_problem(packing[1])
    plain, corrected = solve(pb, "ipm", correctors=0), solve(pb, "ipm", correctors=1)
    assert plain.status == corrected.status == "optimal"
    assert abs(corrected.objective - plain.objective) <= 1e-7 * plain.objective
    assert corrected.iterations < plain.iterations


def _ill_conditioned_newton(pb, single: bool):
    """The normal equations at a point whose cones are 1e-8 to 1 from their boundaries."""
    ops = ipm_._Operators(pb)
    lay, rng = ops.lay, np.random.default_rng(3)

    def near_boundary() -> np.ndarray:
        v = rng.standard_normal(lay.size)
        v[lay.starts[:-1]] += 10.0 ** rng.uniform(-8, 0, lay.degree) - cones.min_eig(lay.starts, v)
        return v
    W = ipm_._Scaling.of(lay, near_boundary(), near_boundary())
    factor = ipm_.PardisoCholesky(ops.pattern, single=single)
    return ipm_._newton(ops, factor, W, 1e-16), rng.standard_normal(ops.n_z)


def test_conjugate_gradients_refine_what_a_single_precision_factor_cannot(packing):
    pb = build_problem(packing[1])
    newton, r = _ill_conditioned_newton(pb, single=True)
    scale = np.linalg.norm(r)
    plain = np.linalg.norm(r - newton.matvec(newton.approx(r))) / scale
    cg = np.linalg.norm(r - newton.matvec(newton.cg_normal(r))) / scale
    assert plain > 1e-4                     # the single-precision factor alone is far off
    assert cg <= 10 * ipm_.CG_TOL and newton.cg_steps > 0
    double, _ = _ill_conditioned_newton(pb, single=False)
    assert np.allclose(newton.cg_normal(r), double.solve_normal(r), rtol=0, atol=1e-4 * np.abs(
        double.solve_normal(r)).max())


def test_a_sweep_reuses_the_structure_and_reaches_the_cold_optimum(packing):
    exact = packing[0]
    a, b = (build_problem(add_stress_noise(exact, 1.0, np.random.default_rng(k))) for k in (1, 2))
    cache = ipm_.ReuseCache()
    # one thread, as in a sweep's workers: Pardiso is then deterministic, so the reuse
    # must give the very same forces (on two threads the last digits vary under load)
    cold = solve(b, "ipm", threads=1)  # no cache: nothing kept anywhere
    solve(a, "ipm", threads=1, cache=cache)
    ((ops, factor),) = cache.kept()
    warm = solve(b, "ipm", threads=1, cache=cache)  # same matrices, other stresses: operators and analysis reused
    ((ops_after, factor_after),) = cache.kept()
    assert factor_after is factor and ops_after.A1 is ops.A1
    np.testing.assert_array_equal(warm.forces_n, cold.forces_n)
    solve(build_problem(packing[1], method=2), "auto", threads=1, cache=cache)  # other matrices: built anew
    ((_, factor_other),) = cache.kept()
    assert factor_other is not factor
    # a method-1 problem through "auto" goes to Clarabel, which gets no cache
    assert solve(build_problem(packing[1], method=1), "auto", cache=cache).solver == "clarabel"


def test_a_degenerate_exact_problem_is_solved(monkeypatch):
    """Fig. 10's triaxial point at n_p = 0.8 (exact stresses: the optimum is 0, every cone at
    its apex): rounding made one late normal matrix indefinite, and the ipm stopped at
    numerical_error until a factorisation that fails was retried with a larger shift."""
    from harness.data.perturbations import apply_chain

    exact = Dataset.load(PACKING.parent / "triaxial_E1GPa_P0.1MPa")
    pb = build_problem(apply_chain(exact, [("missing_stresses", {"n_p": 0.8})], 2022, 3))
    sol = solve(pb, "ipm", threads=1)
    assert sol.status == "optimal" and sol.objective < 1e-12


def test_an_indefinite_factorisation_is_retried_with_a_larger_shift(packing, monkeypatch):
    pb = build_problem(packing[1])
    newton, _ = _ill_conditioned_newton(pb, single=False)
    ops, W, factor = newton.ops, newton.W, newton.factor
    diagonals = []
    real = type(factor).factor

    def failing_first(self, values):
        diagonals.append(float(values[ops.diag_pos].max()))
        if len(diagonals) == 1:
            raise ipm_.PardisoError("Pardiso phase 22 returned error -4")
        real(self, values)
    monkeypatch.setattr(type(factor), "factor", failing_first)
    ipm_._newton(ops, factor, W, 1e-6)
    assert len(diagonals) == 2 and diagonals[1] > diagonals[0]
    def always_failing(self, values):
        raise ipm_.PardisoError("Pardiso phase 22 returned error -4")
    monkeypatch.setattr(type(factor), "factor", always_failing)
    with pytest.raises(ipm_.PardisoError):  # every shift tried: the caller's status says so
        ipm_._newton(ops, factor, W, 1e-6)


def test_the_slice_through_a_pinned_optimum_is_that_point(packing):
    """Exact stresses on the 591-sphere packing pin the forces (full column rank): the slice
    {x feasible : A x = A x0} is the point x0 itself, whatever the weight on |x|^2."""
    pb = build_problem(packing[0])
    x0 = pb.unknowns(solve(pb, "ipm").forces_n)
    for weight in (1e-2, 1.0):
        status, x = ipm_.least_norm_on_slice(pb, through=x0, weight=weight / pb.n_contacts, tol=1e-9)
        assert status == "optimal"
        assert np.linalg.norm(x - x0) <= 1e-5 * np.linalg.norm(x0)
