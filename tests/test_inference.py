"""Exact recovery, problem checks, statuses and the CLI of the inference engine."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

from harness.data.dataset import Dataset
from harness.inference import (InferenceError, InferenceSettings, build_problem, get_solver, infer,
                               solve)
from harness.inference.solvers import SolverNotAvailable
from harness.errors import UserError

from .synthetic import lattice_packing

REPO = Path(__file__).parents[1]
DATASETS = sorted(p for p in (Path(__file__).parents[1] / "datasets").glob("*/") if
                  (p / "dataset.json").is_file())


@pytest.fixture(scope="module")
def packing():
    return lattice_packing(5, seed=11, mean_force_n=0.1)


def rel(a, b):
    return np.linalg.norm(a - b) / np.linalg.norm(b)


@pytest.mark.parametrize("kw", [
    dict(),
    dict(norm=1),
    dict(objective="squared"),
    dict(cone="pyramid", facets=8),
    dict(method=2, lam=1.0),
    dict(method=1),
])
def test_exact_stresses_recover_ground_truth(packing, kw):
    result = infer(packing, InferenceSettings(**kw))
    assert result.solution.status == "optimal"
    assert rel(result.forces_n, packing.force_n) < 1e-5
    assert result.force_errors["all"].f_e < 1e-5


@pytest.mark.parametrize("folder", DATASETS or [pytest.param(None, marks=pytest.mark.skip(
    reason="no datasets/*/ shipped yet"))], ids=lambda p: getattr(p, "name", "none"))
def test_exact_recovery_on_shipped_datasets(folder):
    ds = Dataset.load(folder)
    from harness.mechanics.operators import stresses_from_forces

    ds = ds.replace(stress_pa=stresses_from_forces(ds, ds.force_n))  # exact stresses
    pb = build_problem(ds)
    if pb.n_unknowns > pb.n_equations:
        pytest.skip(f"{pb.n_unknowns} unknowns > {pb.n_equations} equations: exact stresses do not pin "
                    "the forces (see test_exact_stresses_do_not_pin_an_underdetermined_packing)")
    # tolerance 1e-7: at 1e-8 Clarabel stops AlmostSolved on some of these zero-optimum problems
    # (triaxial E = 10 GPa, 1 and 50 MPa), at 1e-10 on most
    result = infer(ds, InferenceSettings(tol=1e-7))
    assert result.solution.status == "optimal"
    assert rel(result.forces_n, ds.force_n) < 1e-5


@pytest.mark.skipif(not (REPO / "datasets" / "triaxial_E1GPa_P50MPa").is_dir(), reason="dataset not shipped")
def test_exact_stresses_do_not_pin_an_underdetermined_packing():
    # at P/E = 0.05 the triaxial packing has 8.8 contacts per particle: 7609 unknowns for
    # 7092 equations. Another force set satisfies every equation as well as f_GT does.
    from harness.mechanics.operators import stresses_from_forces

    ds = Dataset.load(REPO / "datasets" / "triaxial_E1GPa_P50MPa")
    ds = ds.replace(stress_pa=stresses_from_forces(ds, ds.force_n))
    pb = build_problem(ds)
    assert pb.n_unknowns > pb.n_equations
    # the solver's own point (examine=False: the least-norm second stage takes ~50 s at this size;
    # tests/test_optimal_set.py tests the examination on the 80-sphere packing)
    result = infer(ds, InferenceSettings(objective="squared"), examine=False)
    assert result.solution.status == "optimal"
    # both residuals within the solver's tolerance of |b|, yet forces 4 % away from f_GT
    scale = pb.force_scale_n * pb.length_scale_m * np.linalg.norm(pb.b)
    assert max(pb.residual_norms(pb.unknowns(result.forces_n))) < 1e-4 * scale
    assert rel(result.forces_n, ds.force_n) > 1e-2


@pytest.mark.skipif(not (REPO / "datasets" / "triaxial_E1GPa_P50MPa").is_dir(), reason="dataset not shipped")
def test_cli_warns_when_the_forces_are_not_pinned(capsys):
    from harness.cli.main import main

    main(["infer", "triaxial_E1GPa_P50MPa", "--json", "--tol", "1e-7", "--no-examine"])
    captured = capsys.readouterr()
    report = json.loads(captured.out)
    assert report["underdetermined"] is True and "identified" not in report  # --no-examine: not examined
    assert "7609 unknowns > 7092 equations" in captured.err


def test_frictionless_contacts_carry_only_a_normal_force(packing):
    pb = build_problem(packing)
    n_wall = int(packing.is_wall_contact.sum())
    assert pb.n_unknowns == 3 * packing.n_contacts - 2 * n_wall
    f = solve(pb).forces_n
    wall = packing.is_wall_contact
    tang = f[wall] - np.einsum("ij,ij->i", f[wall], packing.contact_normal[wall])[:, None] \
        * packing.contact_normal[wall]
    assert np.abs(tang).max() < 1e-12 * np.abs(f).max()


def test_noisy_solution_respects_the_cones(packing):
    rng = np.random.default_rng(0)
    from harness.data.perturbations import add_stress_noise

    res = infer(add_stress_noise(packing, 1.0, rng))
    f, n = res.forces_n, packing.contact_normal
    fn = np.einsum("ij,ij->i", f, n)
    ft = np.linalg.norm(f - fn[:, None] * n, axis=1)
    scale = np.abs(fn).max()
    assert fn.min() > -1e-7 * scale
    assert np.all(ft <= packing.contact_friction * fn + 1e-7 * scale)
    assert res.force_errors["all"].f_e > 1e-3  # noise does change the answer


def test_problem_checks_its_shapes(packing):
    pb = build_problem(packing)
    import dataclasses

    with pytest.raises(ValueError):
        dataclasses.replace(pb, b=pb.b[:-1])
    with pytest.raises(ValueError):
        dataclasses.replace(pb, lam=None)
    with pytest.raises(ValueError):
        build_problem(packing, objective="squared", norm=1)
    with pytest.raises(ValueError):
        build_problem(packing, method=1, lam=1.0)
    assert pb.n_equations == 12 * packing.n_particles


def test_nonconverged_solve_is_reported_not_returned(packing):
    pb = build_problem(packing)
    sol = solve(pb, max_iter=2)
    assert sol.status == "max_iter"
    with pytest.raises(InferenceError):
        sol.require_optimal()
    with pytest.raises(InferenceError):
        infer(packing, InferenceSettings(max_iter=2))
    res = infer(packing, InferenceSettings(max_iter=2), require_optimal=False)
    assert res.solution.status == "max_iter"


def test_unknown_solver_is_a_clear_error(packing):
    with pytest.raises(SolverNotAvailable, match="unknown solver"):
        get_solver("gurobi-nope")
    with pytest.raises(UserError, match="OSQP solves only"):
        infer(packing, InferenceSettings(solver="osqp"))


def test_cli_json_and_csv(packing, tmp_path, capsys):
    from harness.cli.main import main

    folder = packing.save(tmp_path / "ds")
    out = tmp_path / "f.csv"
    code = main(["infer", str(folder), "--json", "--stress-noise", "1", "--seed", "3",
                 "--out", str(out)])
    assert code == 0
    report = json.loads(capsys.readouterr().out)
    for key in ("f_e", "theta_e_deg", "zeroed_fraction", "metrics", "status", "solve_seconds", "objective_terms",
                "n_equations", "n_unknowns"):
        assert key in report
    # every registered metric under its one name (the names of the scenario tables)
    assert {f"sigma_e_{c}" for c in ("11", "22", "33", "23", "13", "12")} <= set(report["metrics"])
    assert report["metrics"]["theta_e_deg"] == report["theta_e_deg"] and report["status"] == "optimal"
    import pandas as pd

    table = pd.read_csv(out)
    assert len(table) == packing.n_contacts and list(table.columns[-3:]) == ["fx", "fy", "fz"]
    assert main(["infer", str(tmp_path / "missing"), "--json"]) == 2
    assert "not a dataset folder nor a shipped dataset name" in capsys.readouterr().err


@pytest.mark.skipif(not (REPO / "datasets" / "uniaxial_E1GPa_P0.1MPa").is_dir(), reason="dataset not shipped")
def test_cli_takes_a_shipped_dataset_name(capsys):
    from harness.cli.main import main

    assert main(["infer", "uniaxial_E1GPa_P0.1MPa", "--json"]) == 0
    report = json.loads(capsys.readouterr().out)
    assert report["status"] == "optimal" and report["f_e"] < 1e-5


@pytest.fixture(scope="module")
def small_liggghts():
    """The 80-sphere LIGGGHTS packing kept in tests/data (stresses exact: K_st f_GT / V)."""
    from harness.dem.assemble import assemble_stage
    from harness.dem.config import DemConfig

    from .datafiles import SMALL_CONFIG, SMALL_STAGE, SMALL_WALL_POSITIONS

    return assemble_stage(SMALL_STAGE, DemConfig(**SMALL_CONFIG), SMALL_WALL_POSITIONS,
                          {"materials": {"youngs_modulus_pa": 1e9, "friction_pp": 0.4}})


def test_exact_recovery_on_real_liggghts_packing(small_liggghts):
    ds = small_liggghts
    result = infer(ds)
    assert rel(result.forces_n, ds.force_n) < 1e-5  # measured 2e-11
    assert result.force_errors["all"].theta_e < 1e-4


@pytest.mark.parametrize("transform", ["change_length_unit", "shift_origin"])
def test_real_packing_invariance_with_perturbation_steps(small_liggghts, transform):
    import harness.data.perturbations as pert

    noisy = pert.add_stress_noise(small_liggghts, 1.0, np.random.default_rng(5))
    base = infer(noisy)
    moved = infer(getattr(pert, transform)(noisy), truth=noisy)
    assert rel(moved.forces_n, base.forces_n) < 1e-4
    assert abs(moved.force_errors["all"].f_e - base.force_errors["all"].f_e) \
        <= 1e-4 * base.force_errors["all"].f_e


def test_settings_are_parsed_once_with_the_default_lambda_filled_in():
    """A table becomes one InferenceSettings (lam: the method's default, as a float); the
    default evaluator hands that object to the built-in method, which uses it as is."""
    from harness.evaluators.inference import canonical_inference_settings, parse_settings
    from harness.inference.problem import DEFAULT_LAMBDA

    assert InferenceSettings().lam == DEFAULT_LAMBDA[3] and InferenceSettings(method=1).lam is None
    assert InferenceSettings(method=2, lam=10).lam == 10.0 and isinstance(InferenceSettings(lam=2).lam, float)
    name, s = parse_settings({"method": "squared", "tol": 1e-6, "solver_options": {"b": 1, "a": 2}})
    assert name == "squared" and s == InferenceSettings(objective="squared", tol=1e-6, solver_options=(("a", 2), ("b", 1)))
    assert canonical_inference_settings({"method": 2})["lam"] == DEFAULT_LAMBDA[2]
    with pytest.raises(UserError, match=r"unknown setting\(s\) toll \(did you mean 'tol'\?\); known: method"):
        InferenceSettings.from_dict({"toll": 1e-4})
    with pytest.raises(UserError, match="fixed by this method"):
        from harness.registry import METHODS
        METHODS.get("method1").obj(lattice_packing(), InferenceSettings(method=3))
