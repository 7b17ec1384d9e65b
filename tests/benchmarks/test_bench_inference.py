"""Timing of the literal Eq. 12 (norm form, exact cones) on a ~591-particle packing with
noisy stresses: our Clarabel back-end in several configurations against CVXPY.

Run with ``python -m pytest tests/benchmarks --benchmark-enable``; the default test run
has benchmarks disabled (pyproject addopts), where each case runs once as a check that
it still reaches the reference optimum.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from harness.dataset import Dataset
from harness.inference import build_problem, solve
from harness.perturbations import add_stress_noise

from ..synthetic import lattice_packing

REAL = Path(__file__).parents[2] / "datasets" / "uniaxial_0.1MPa"


@pytest.fixture(scope="module")
def problem():
    if (REAL / "dataset.json").is_file():
        ds = Dataset.load(REAL)
    else:  # 576 particles, ~1900 contacts: the size of the paper's packing
        ds = lattice_packing((8, 8, 9), seed=5, mean_force_n=0.1)
    ds = add_stress_noise(ds, 1.0, np.random.default_rng(0))
    return build_problem(ds)


@pytest.fixture(scope="module")
def reference(problem):
    ref = solve(problem, tol=1e-10, formulation="aux", linear_solver="qdldl", max_iter=400)
    assert ref.status in ("optimal", "inaccurate")
    return ref.objective


CONFIGS = {
    "default(direct,faer,1thread,step0.95)": dict(),
    "direct,faer,1thread,step0.99": dict(max_step_fraction=0.99),
    "direct,faer,2threads": dict(max_threads=2),
    "direct,qdldl": dict(linear_solver="qdldl"),
    "aux,faer,1thread": dict(formulation="aux"),
    "aux,qdldl": dict(formulation="aux", linear_solver="qdldl"),
    "direct,faer,tol1e-7": dict(tol=1e-7),
}


@pytest.mark.parametrize("name", list(CONFIGS))
def test_bench_clarabel(benchmark, problem, reference, name):
    benchmark.group = "literal eq12 ~591 particles"
    sol = benchmark.pedantic(solve, args=(problem,), kwargs=CONFIGS[name], rounds=3, iterations=1)
    benchmark.extra_info.update(iterations=sol.iterations, objective=sol.objective,
                                n_equations=problem.n_equations, n_unknowns=problem.n_unknowns)
    assert sol.status == "optimal"
    assert abs(sol.objective - reference) <= 1e-6 * reference


def _cvxpy(problem, **solver_kw):
    import cvxpy as cp

    x = cp.Variable(problem.n_unknowns)
    first, fr = problem.first_unknown, np.flatnonzero(problem.frictional)
    cons = [x[first] >= 0,
            cp.SOC(cp.multiply(problem.mu[fr], x[first[fr]]),
                   cp.vstack([x[first[fr] + 1], x[first[fr] + 2]]), axis=0)]
    obj = problem.lam * cp.norm(problem.A_eq @ x, 2) + cp.norm(problem.A_st @ x - problem.b, 2)
    cp.Problem(cp.Minimize(obj), cons).solve(solver="CLARABEL", **solver_kw)
    return problem.objective_value(x.value)


@pytest.mark.parametrize("name,kw", [("cvxpy+clarabel default", {}),
                                     ("cvxpy+clarabel qdldl", dict(direct_solve_method="qdldl")),
                                     ("cvxpy+clarabel faer 1thread",
                                      dict(direct_solve_method="faer", max_threads=1))])
def test_bench_cvxpy(benchmark, problem, reference, name, kw):
    pytest.importorskip("cvxpy")
    benchmark.group = "literal eq12 ~591 particles"
    obj = benchmark.pedantic(_cvxpy, args=(problem,), kwargs=kw, rounds=2, iterations=1)
    assert abs(obj - reference) <= 1e-6 * reference
