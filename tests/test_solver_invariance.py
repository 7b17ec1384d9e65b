"""Solver invariance: every reported metric is a property of the optimum, not of the
solver that reached it (benchmark-validity issue, section 1).

One noisy problem (uniaxial E = 1 GPa, 0.1 MPa, 591 spheres, stress noise x 1, seed 0)
solved by four set-ups that stop at different iterates of the same optimum: Clarabel
with the auxiliary-residual formulation and QDLDL, Clarabel "direct" with faer, and the
CVXPY model (its own conic form, Clarabel inside), and the structured interior point
(normal equations, MKL Pardiso). Under noise the literal Eq. 12 zeroes
~3.5 % of the contacts exactly, and the direction of those zero vectors is the solver's
noise: with theta_e over every contact whose true force is non-zero (the rule before
spec section 7 changed), these three set-ups gave 13.24, 13.31 and 12.07 deg at equal
f_e (0.233065) and objectives 3e-9 apart (measured; the strong-network variants moved by
1e-4 deg). With the rule of section 7 all three give 10.3078 deg, zeroed_fraction 0.0353.
"""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest

from harness.data.dataset import Dataset
from harness.inference import InferenceSettings, infer
from harness.data.perturbations import add_stress_noise

#: a shipped dataset (its absence is an error, not a skip)
PACKING = Path(__file__).parents[1] / "datasets" / "uniaxial_E1GPa_P0.1MPa"
#: the solver-invariance tolerances (../shared/spec/benchmarks.md)
DEG_TOL = 0.05
FRACTION_TOL = 1e-4

SETUPS = {
    "ipm (the default)": InferenceSettings(solver="ipm"),
    "clarabel aux/qdldl": InferenceSettings(solver_options=(("formulation", "aux"),
                                                            ("linear_solver", "qdldl"))),
    "clarabel direct/faer": InferenceSettings(solver_options=(("formulation", "direct"),
                                                              ("linear_solver", "faer"))),
    "cvxpy (clarabel/qdldl)": InferenceSettings(solver="cvxpy", solver_options=(
        ("direct_solve_method", "qdldl"),)),
}


def reported_metrics(result) -> dict[str, float]:
    """Every metric infer() reports: each registered metric (harness.inference.metrics), by name."""
    return dict(result.metrics)


@pytest.fixture(scope="module")
def results():
    pytest.importorskip("cvxpy")
    ds = Dataset.load(PACKING)
    noisy = add_stress_noise(ds, 1.0, np.random.default_rng(0))
    out = {}
    for name, settings in SETUPS.items():
        res = infer(noisy, settings, truth=ds)
        assert res.solution.status == "optimal", name
        out[name] = res
    return out


def test_the_setups_reach_the_same_optimum(results):
    objectives = [r.solution.objective for r in results.values()]
    assert max(objectives) - min(objectives) <= 1e-7 * min(objectives)


def test_every_reported_metric_is_solver_invariant(results):
    metrics = {name: reported_metrics(r) for name, r in results.items()}
    ref_name, ref = next(iter(metrics.items()))
    assert ref["zeroed_fraction"] > 0.01  # the case the rule is for: zeroed contacts
    for name, got in metrics.items():
        assert got.keys() == ref.keys()
        for key, value in got.items():
            tol = DEG_TOL if "theta" in key else FRACTION_TOL
            if math.isnan(ref[key]):
                assert math.isnan(value), (name, key)
            else:
                assert abs(value - ref[key]) <= tol, (name, key, value, ref_name, ref[key])
