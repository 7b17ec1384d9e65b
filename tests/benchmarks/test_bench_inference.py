"""Timing of the literal Eq. 12 (norm form, exact cones) on the benchmark problem
(tests/benchmarks/setups.py: a shipped dataset with stress noise, 591 spheres by
default): our set-ups (the default ipm, Clarabel) against the CVXPY peers at their best.

    python3 -m pytest tests/benchmarks --benchmarks --benchmark-enable -n 0

Without --benchmark-enable each case runs once, as a check that it reaches the reference
optimum. For same-run ratios use ``python -m tests.benchmarks.compare``.
"""

from __future__ import annotations

import pytest

from harness.inference import build_problem, solve

from .setups import CVXPY, OURS, benchmark_dataset, timed_setups


@pytest.fixture(scope="module")
def problem_data():
    return benchmark_dataset()  # a missing dataset is an error, not a fallback


@pytest.fixture(scope="module")
def reference(problem_data):
    ref = solve(build_problem(problem_data[1]), "clarabel", tol=1e-10, formulation="aux",
                linear_solver="qdldl", max_iter=400)
    assert ref.status in ("optimal", "inaccurate")
    return ref.objective


@pytest.fixture(scope="module")
def setups(problem_data):
    pytest.importorskip("cvxpy")
    return timed_setups(*problem_data)


NAMES = list(OURS) + list(CVXPY)


@pytest.mark.parametrize("name", NAMES + ["candidate"])
def test_bench(benchmark, setups, reference, name):
    if name not in setups:
        pytest.skip("no HARNESS_BENCH_SETTINGS given")
    benchmark.group = "literal eq12, benchmark dataset"
    objective = benchmark.pedantic(setups[name], rounds=3, iterations=1)
    if name != "candidate":  # a candidate may solve another problem (method, norm, ...)
        assert abs(objective - reference) <= 1e-7 * reference
