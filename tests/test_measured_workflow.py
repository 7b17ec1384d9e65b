"""Measured-data workflow: export/read round trip, the example end to end, the estimates."""

import json
import time
from pathlib import Path

import numpy as np
import pandas as pd
import pytest

from harness.cli.main import main
from harness.inference import InferenceSettings, infer
from harness.measured import export_measured, read_measured
from harness.measured.estimate import monte_carlo, stress_amplitude
from harness.measured.regression import fit_from_points
from harness.measured.workflow import run_measured
from harness.data.perturbations import add_stress_noise, drop_stresses

from .datafiles import small_dataset

EXAMPLE = Path(__file__).resolve().parents[1] / "examples" / "measured_example"


@pytest.fixture(scope="module")
def small():
    return small_dataset({"youngs_modulus_pa": 1e9, "friction_pp": 0.4, "friction_pw": 0.0})


@pytest.fixture(scope="module")
def noisy(small):
    ds = add_stress_noise(small, 1.0, np.random.default_rng(3))
    return drop_stresses(ds, 0.2, np.random.default_rng(4))


@pytest.mark.parametrize("fmt,length,stress", [("csv", "m", "Pa"), ("parquet", "um", "kPa"), ("csv", "mm", "MPa")])
def test_round_trip_same_inference(tmp_path, noisy, fmt, length, stress):
    folder = export_measured(noisy, tmp_path / "m", fmt=fmt, length_unit=length, stress_unit=stress)
    assert not (folder / "contacts.csv").is_file() or "fx" not in (folder / "contacts.csv").read_text().split("\n")[0]
    back = read_measured(folder).dataset
    assert back.force_n is None
    for f in ("particle_id", "contact_p", "contact_q", "contact_wall"):
        np.testing.assert_array_equal(getattr(back, f), getattr(noisy, f), err_msg=f)
    for f in ("centre_m", "radius_m", "volume_m3", "stress_pa", "contact_point_m", "contact_normal",
              "contact_friction", "wall_normal", "wall_point_m"):
        np.testing.assert_allclose(getattr(back, f), getattr(noisy, f), rtol=1e-12, atol=0, err_msg=f)
    assert back.youngs_modulus_pa == pytest.approx(noisy.youngs_modulus_pa, rel=1e-12)
    a = infer(noisy).forces_n
    b = infer(back).forces_n
    scale = np.linalg.norm(a, axis=1).mean()
    np.testing.assert_allclose(b, a, rtol=0, atol=1e-7 * scale)


def test_round_trip_per_contact_friction(tmp_path, small):
    ds = small.replace(contact_friction=np.where(small.is_wall_contact, 0.0, 0.4 + 0.01 * (small.contact_p % 3)))
    back = read_measured(export_measured(ds, tmp_path / "m")).dataset
    np.testing.assert_array_equal(back.contact_friction, ds.contact_friction)


def test_export_cli(tmp_path, small, capsys):
    src = small.save(tmp_path / "ds")
    assert main(["export-measured", str(src), str(tmp_path / "m"), "--stress-noise", "1",
                 "--missing-stresses", "0.25", "--seed", "5", "--length-unit", "mm"]) == 0
    md = read_measured(tmp_path / "m")
    assert md.n_missing_stresses == 20 and md.config.length_unit == "mm"


def test_A_and_montecarlo_are_seeded(small):
    assert stress_amplitude(small, 1e5) == pytest.approx(1e5 / abs(small.stress_pa[:, :3].sum(1).mean()))
    f = infer(add_stress_noise(small, 1.0, np.random.default_rng(0))).forces_n
    settings = InferenceSettings()
    a = monte_carlo(small, f, (1e5, 5e4), settings, replicates=3, seed=11)
    b = monte_carlo(small, f, (1e5, 5e4), settings, replicates=3, seed=11)
    np.testing.assert_array_equal(a.magnitude_sd_n, b.magnitude_sd_n)
    assert a.per_class["all"]["f_e"] == b.per_class["all"]["f_e"] > 0
    assert a.per_class["above_2mean"]["n_contacts"] < a.per_class["above_mean"]["n_contacts"] < small.n_contacts
    # direction spread is NaN on contacts whose inferred force has no direction (spec section 7)
    assert a.magnitude_sd_n.shape == (small.n_contacts,) and np.nanmin(a.direction_sd_deg) >= 0


def test_montecarlo_without_noise_is_exact(small):
    # zero synthetic noise: re-inference recovers the (balanced) forces it was given
    mc = monte_carlo(small, small.force_n, (1e-6, 1e-6), InferenceSettings(), replicates=2, seed=0)
    assert mc.per_class["all"]["f_e"] < 1e-5


def test_regression_fit_recovers_coefficients():
    A = np.geomspace(1e-3, 50, 30)
    pts = pd.DataFrame({"A": A, "f_e": 0.9 * A, "theta_e_deg": 40 - 35 / (A + 0.8)})
    fit = fit_from_points(pts, "synthetic")
    assert fit.a == pytest.approx(0.9, rel=1e-6)
    assert (fit.b, fit.c, fit.d) == pytest.approx((40, 35, 0.8), rel=1e-4)
    assert fit.theta_e_deg(1.0) == pytest.approx(40 - 35 / 1.8, rel=1e-4)


def test_example_end_to_end(tmp_path, capsys):
    t0 = time.perf_counter()
    out = tmp_path / "out"
    assert main(["infer-measured", str(EXAMPLE), "--replicates", "3", "--seed", "1", "--out", str(out), "--json",
                 "--no-progress"]) == 0
    assert time.perf_counter() - t0 < 60
    report = json.loads(capsys.readouterr().out)
    for key in ("A", "f_e_regression", "theta_e_regression", "f_e_montecarlo", "theta_e_montecarlo",
                "n_particles", "n_contacts", "n_missing_stresses"):
        assert key in report
    assert report["n_particles"] == 80 and report["n_contacts"] == 240 and report["n_missing_stresses"] == 8
    assert 0.1 < report["A"] < 0.5 and 0 < report["f_e_montecarlo"] < 1
    for name in ("forces.csv", "stresses.csv", "force_network.vtk", "estimate.json", "report.md",
                 "force_network.png", "uncertainty_by_class.png"):
        assert (out / name).is_file(), name
    forces = pd.read_csv(out / "forces.csv")
    assert len(forces) == 240 and {"fx", "magnitude", "magnitude_sd", "direction_sd_deg"} <= set(forces.columns)
    stresses = pd.read_csv(out / "stresses.csv")
    assert stresses["stress_missing"].sum() == 8
    assert stresses.loc[stresses["stress_missing"], "s33"].notna().all()  # recovered where missing
    vtk = (out / "force_network.vtk").read_text().splitlines()
    assert vtk[0] == "# vtk DataFile Version 3.0" and "DATASET POLYDATA" in vtk
    n_wall = (forces["other"].astype(str).str.match(r"^[a-z]")).sum()
    assert f"POINTS {80 + n_wall} double" in vtk and "LINES 240 720" in vtk and "CELL_DATA 240" in vtk
    assert "![Inferred force network](force_network.png)" in (out / "report.md").read_text()


def test_recovered_stresses_match_K_st_f(noisy):
    md_like = noisy.replace(force_n=None)
    from harness.measured.reader import MeasuredData
    from harness.measured.config import config_from_dict

    cfg = config_from_dict({"units": {"length": "m", "stress": "Pa"},
                            "material": {"youngs_modulus": 1e9, "friction_particle_particle": 0.4,
                                         "friction_particle_wall": 0.0}}, "inline")
    res = run_measured(MeasuredData(md_like, cfg, np.arange(noisy.n_contacts).astype(str), Path(".")),
                       replicates=0, regression=None)
    from harness.mechanics.operators import stresses_from_forces

    np.testing.assert_allclose(res.inference.stress_pa, stresses_from_forces(noisy, res.forces_n))
    assert res.summary()["f_e_montecarlo"] is None and res.A > 0


def test_validation_grid_mode_on_a_tiny_grid(tmp_path, small):
    # two stand-in grid members (the real 80-sphere packing, declared E differing, so A differs)
    from harness.measured.validation import run_validation

    root = tmp_path / "datasets"
    for e_gpa in (1, 10):
        meta = {**small.meta, "name": f"uniaxial_E{e_gpa}GPa_P0.1MPa",
                "materials": {**small.meta["materials"], "youngs_modulus_pa": e_gpa * 1e9}}
        small.replace(meta=meta).save(root / meta["name"])
    out = tmp_path / "val"
    table = run_validation(out=out, replicates=2, root=root, workers=1,
                           fit_path=out / "regression.json", points_path=out / "points.csv")
    assert len(table) == 2 and table["A"].iloc[1] == pytest.approx(10 * table["A"].iloc[0], rel=0.2)
    for col in ("f_e_true", "f_e_mc", "f_e_reg", "f_e_reg_loo", "theta_e_true", "theta_e_mc", "coverage_2rmse"):
        assert table[col].notna().all(), col
    for name in ("validation.csv", "validation.md", "validation.png", "validation_provenance.json",
                 "regression.json", "points.csv"):
        assert (out / name).is_file(), name
    from harness.provenance import code_hash

    prov = json.loads((out / "validation_provenance.json").read_text())
    assert prov["code_hash"] == code_hash("measured_validation") and prov["seconds"] > 0


@pytest.mark.skipif(not (Path(__file__).parents[1] / "datasets" / "uniaxial_E1GPa_P50MPa").is_dir(),
                    reason="dataset not shipped")
def test_export_of_deep_overlaps_reads_back(tmp_path):
    # at 50 MPa and E = 1 GPa a wall contact point sits 0.62 radii inside its sphere,
    # beyond the reader's default tolerance: the export writes a tolerance that covers it
    from harness.data.dataset import Dataset
    from harness.measured.config import DEFAULT_POINT_TOLERANCE
    from harness.measured.export import export_measured
    from harness.measured.reader import read_measured

    ds = Dataset.load(Path(__file__).parents[1] / "datasets" / "uniaxial_E1GPa_P50MPa")
    folder = export_measured(ds, tmp_path / "deep")
    assert "contact_point_tolerance = " in (folder / "measured.toml").read_text()
    assert read_measured(folder).dataset.n_contacts == ds.n_contacts
    assert DEFAULT_POINT_TOLERANCE < 0.6


def _measured_example():
    return read_measured(EXAMPLE)


def test_extrapolation_warning_uses_the_range_the_fit_was_made_on():
    # A_true (what the fit uses) stops at 0.1; the noisy A column reaches past the example's A = 0.23
    A_true = np.repeat(np.geomspace(1e-3, 0.1, 6), 2)
    pts = pd.DataFrame({"dataset": np.repeat(list("abcdef"), 2), "A_true": A_true, "A": A_true * 20,
                        "f_e": 0.5 * A_true**0.8, "theta_e_deg": 28 - 9 / (A_true + 0.35)})
    fit = fit_from_points(pts, "synthetic")
    data = _measured_example()
    res = run_measured(data, replicates=0, regression=fit, recommendation=None)
    assert 0.1 < res.A < pts["A"].max()
    assert any("outside the range of A the regression was fitted on" in w and "A_true" in w for w in res.warnings)
    wide = fit_from_points(pts.assign(A_true=pts["A_true"] * 10), "synthetic")
    res = run_measured(data, replicates=0, regression=wide, recommendation=None)
    assert not any("outside the range" in w for w in res.warnings)
    s = res.summary()
    assert s["f_e_regression_best"] == pytest.approx(float(wide.best("f_e", res.A)))
    assert s["A_interval"][0] < s["A"] < s["A_interval"][1]


def test_infer_measured_says_which_estimate_to_trust(tmp_path, monkeypatch, capsys):
    from harness.measured import recommend, regression

    A = np.array([0.01, 0.05, 0.2, 0.3, 0.6, 3.0])
    true = np.array([0.02, 0.06, 0.2, 0.3, 0.5, 2.0])
    table = pd.DataFrame({"A": A, "f_e_true": true, "f_e_mc": true * 1.05, "f_e_reg_loo": true * 0.3,
                          "f_e_best_loo": true * 0.9, "theta_e_true": 10.0, "theta_e_mc": 12.0,
                          "theta_e_reg_loo": 10.2, "theta_e_best_loo": 10.4})
    recommend.write_recommendations(table, tmp_path / "recommendation.json", "synthetic")
    monkeypatch.setattr(recommend, "RECOMMENDATION", tmp_path / "recommendation.json")
    monkeypatch.setattr(regression, "FIG17_PROVENANCE", tmp_path / "absent.json")
    monkeypatch.setattr(regression, "OWN_FIT", tmp_path / "absent.json")
    args = ["infer-measured", str(EXAMPLE), "--replicates", "2", "--out", str(tmp_path / "o"), "--no-progress"]
    assert main(args) == 0
    out = capsys.readouterr().out
    assert "which to trust (DEM validation, A in [0.1, 1)):" in out
    assert "f_e: trust the Monte-Carlo (estimate/true over 3 DEM cases: median 1.05, worst 1.05)" in out
    assert "theta_e: trust the regression (paper's form)" in out
    assert "**Which to trust** (DEM validation `synthetic`, A in [0.1, 1)):" in (tmp_path / "o" / "report.md").read_text()
    assert main(args + ["--json"]) == 0
    rep = json.loads(capsys.readouterr().out)
    assert rep["recommendation"]["band"] == "[0.1, 1)" and rep["recommendation"]["f_e"]["use"] == "montecarlo"
    assert rep["f_e_regression"] is None and rep["f_e_regression_best"] is None


def test_docs_show_the_generated_validation_summary(tmp_path):
    from harness.measured.validation import DOC, DOC_BEGIN, DOC_END, OUT, doc_block, update_doc

    doc = tmp_path / "doc.md"
    doc.write_text(f"before\n{DOC_BEGIN}\nstale 5x\n{DOC_END}\nafter\n")
    update_doc(doc, OUT)
    text = doc.read_text()
    assert text.startswith("before\n") and text.endswith(f"{DOC_END}\nafter\n") and "stale 5x" not in text
    if not (OUT / "validation.csv").is_file():
        pytest.skip("results/measured_validation/ not generated")
    # docs/measured_data.md quotes what results/measured_validation/ holds now (rerun measured-validate)
    assert doc_block(OUT) in DOC.read_text()
    assert "Grid mode" in doc_block(OUT)
