"""What the benchmarks time: the benchmark problem, our set-ups and the CVXPY peers.

The problem is a shipped dataset (default the paper's 591-sphere uniaxial packing at
0.1 MPa, E = 1 GPa) with stress noise x 1, seeded; a missing dataset is an error, never
a silent fallback. Two environment variables make a change timeable without editing:

    HARNESS_BENCH_DATASET=uniaxial_N2500_E1GPa_P0.1MPa
    HARNESS_BENCH_SETTINGS='{"solver": "clarabel", "solver_options": {"linear_solver": "faer"}}'

HARNESS_BENCH_SETTINGS holds InferenceSettings fields (JSON); it is timed as the set-up
"candidate" beside the built-in ones.
"""

from __future__ import annotations

import json
import os
from pathlib import Path
from typing import Any, Callable

import numpy as np
import scipy.sparse as sp

from harness.data.conventions import tangent_frames
from harness.data.dataset import Dataset
from harness.errors import UserError
from harness.inference import InferenceSettings, Problem, build_problem, solve
from harness.inference.api import solve_settings
from harness.inference.solvers import cvxpy_
from harness.mechanics.operators import build_operators
from harness.data.perturbations import add_stress_noise

DATASETS = Path(__file__).parents[2] / "datasets"
DEFAULT_DATASET = "uniaxial_E1GPa_P0.1MPa"


def benchmark_dataset() -> tuple[Dataset, Dataset, str]:
    """(exact, noisy, name) of the benchmark dataset; UserError naming the path when it
    is missing."""
    name = os.environ.get("HARNESS_BENCH_DATASET", DEFAULT_DATASET)
    path = Path(name) if Path(name).is_dir() else DATASETS / name
    if not (path / "dataset.json").is_file():
        raise UserError(f"benchmark dataset {path} not found (HARNESS_BENCH_DATASET={name!r}); "
                        f"shipped: {', '.join(sorted(p.name for p in DATASETS.glob('*/')))}")
    exact = Dataset.load(path)
    return exact, add_stress_noise(exact, 1.0, np.random.default_rng(0)), path.name


def candidate_settings() -> InferenceSettings | None:
    """InferenceSettings from HARNESS_BENCH_SETTINGS, or None."""
    raw = os.environ.get("HARNESS_BENCH_SETTINGS")
    if not raw:
        return None
    try:
        fields = json.loads(raw)
        fields["solver_options"] = tuple(dict(fields.get("solver_options", {})).items())
        return InferenceSettings(**fields)
    except (ValueError, TypeError) as err:
        raise UserError(f"HARNESS_BENCH_SETTINGS={raw!r}: {err}") from None


def settings_problem(ds: Dataset, s: InferenceSettings) -> Problem:
    return build_problem(ds, method=s.method, norm=s.norm, lam=s.lam, objective=s.objective,
                         cone=s.cone, facets=s.facets)


#: our set-ups on the literal Eq. 12: name -> (back-end, its keyword arguments). The
#: Clarabel variants measured and rejected earlier (aux formulation, step 0.99, 2 faer
#: threads) are in results/inference_scaling/README.md.
OURS: dict[str, tuple[str, dict[str, Any]]] = {
    "ours: default (auto = ipm, normal equations, Pardiso)": ("auto", dict()),
    "ours: clarabel, direct, qdldl": ("clarabel", dict()),
    "ours: clarabel, direct, faer 1 thread": ("clarabel", dict(linear_solver="faer")),
}


def cvxpy_local(problem: Problem, **kw) -> float:
    """The harness's CVXPY model (local unknowns, sparse selection maps); its objective."""
    sol = cvxpy_.solve(problem, **kw)
    return problem.objective_value(problem.unknowns(sol.forces_n))


def cvxpy_global_model(ds: Dataset, problem: Problem):
    """The formulation of ../shared/spec/benchmarks.md: global forces f, sparse normal and
    tangent maps N, T1, T2, one vectorised SOC for the frictional contacts, N f >= 0 and
    zero tangents for the frictionless walls, lam |K_eq f| + |K_st f - b| (the operators
    divided by the problem's length and force scales, a scalar that only conditions)."""
    import cvxpy as cp

    ops = build_operators(ds, lever="centre", kappa="coordination")
    L, F = problem.length_scale_m, problem.force_scale_n
    n = ds.contact_normal
    t1, t2 = tangent_frames(n)
    n_c = ds.n_contacts

    def rows(vectors: np.ndarray, sel: np.ndarray) -> sp.csr_matrix:
        idx = np.flatnonzero(sel)
        r = np.repeat(np.arange(len(idx)), 3)
        c = (3 * idx[:, None] + np.arange(3)).ravel()
        return sp.csr_matrix((vectors[idx].ravel(), (r, c)), shape=(len(idx), 3 * n_c))

    fr = problem.frictional
    f = cp.Variable(3 * n_c)
    mu = problem.mu[fr]
    cons = [cp.SOC(sp.diags(mu) @ rows(n, fr) @ f, cp.vstack([rows(t1, fr) @ f, rows(t2, fr) @ f]),
                   axis=0)]
    if (~fr).any():
        cons += [rows(n, ~fr) @ f >= 0, rows(t1, ~fr) @ f == 0, rows(t2, ~fr) @ f == 0]
    obj = (problem.lam * cp.norm(ops.K_eq / L @ f) + cp.norm(ops.K_st / L @ f - ops.b_st / (F * L)))
    return cp.Problem(cp.Minimize(obj), cons), f


def cvxpy_global(ds: Dataset, problem: Problem, **kw) -> float:
    """Build and solve the benchmarks.md model (compile included); the objective of
    ``problem`` at its answer."""
    prob, f = cvxpy_global_model(ds, problem)
    prob.solve(solver="CLARABEL", **kw)
    return problem.objective_value(problem.unknowns(f.value.reshape(-1, 3) * problem.force_scale_n))


#: CVXPY peers: name -> (which model, Problem.solve keyword arguments)
CVXPY: dict[str, tuple[str, dict[str, Any]]] = {
    "cvxpy: global f (benchmarks.md), qdldl": ("global", dict(direct_solve_method="qdldl")),
    "cvxpy: global f (benchmarks.md), faer 1 thread": (
        "global", dict(direct_solve_method="faer", max_threads=1)),
    "cvxpy: local x, qdldl": ("local", dict(direct_solve_method="qdldl")),
    "cvxpy: local x, faer 1 thread": ("local", dict(direct_solve_method="faer", max_threads=1)),
    "cvxpy: local x, Clarabel defaults": ("local", dict()),
}


def timed_setups(exact: Dataset, noisy: Dataset, name: str = "") -> dict[str, Callable[[], float]]:
    """name -> a call that solves the benchmark problem and returns its objective (N m)."""
    problem = build_problem(noisy)
    out: dict[str, Callable[[], float]] = {}
    for name, (solver, kw) in OURS.items():
        out[name] = lambda solver=solver, kw=kw: solve(problem, solver, **kw).require_optimal().objective
    cand = candidate_settings()
    if cand is not None:
        cp_problem = settings_problem(noisy, cand)
        out["candidate"] = lambda: solve(cp_problem, cand.solver,
                                         **solve_settings(cand)).require_optimal().objective
    for name, (model, kw) in CVXPY.items():
        if model == "global":
            out[name] = lambda kw=kw: cvxpy_global(noisy, problem, **kw)
        else:
            out[name] = lambda kw=kw: cvxpy_local(problem, **kw)
    return out
