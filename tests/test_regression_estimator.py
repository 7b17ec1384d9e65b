"""The fits of the errors on A (paper's Eqs. 28-29 and the better forms), their stored range,
the uncertainty of A itself, and the advice on which estimate to trust."""

import json
from types import SimpleNamespace

import numpy as np
import pandas as pd
import pytest

from harness.analysis.regression_fit import BANDS, MODELS, band_index, evaluate, fit_regression, report_lines
from harness.measured import regression as regression_mod
from harness.measured.estimate import stress_amplitude, stress_amplitude_interval
from harness.measured.recommend import advice, recommendations
from harness.measured.regression import RegressionFit, fit_from_points, load_regression



def grid_table(f_e_of_A, seed=0, n_sets=16, reps=3, rel_noise=0.05):
    """A Fig.-17-like tidy table: n_sets datasets over A in [1e-3, 100], reps noisy replicates each."""
    rng = np.random.default_rng(seed)
    A = np.repeat(np.geomspace(1e-3, 100, n_sets), reps)
    noise = np.exp(rel_noise * rng.standard_normal(len(A)))
    return pd.DataFrame({"dataset": np.repeat([f"d{k}" for k in range(n_sets)], reps), "ok": True,
                         "A_true": A, "A": A * np.exp(0.5 * rng.standard_normal(len(A))),
                         "f_e": f_e_of_A(A) * noise, "theta_e_deg": (28 - 9 / (A + 0.35)) * noise})


def test_sublinear_errors_choose_a_better_form_than_eq28():
    t = grid_table(lambda A: 0.014 + 0.7 * A**0.8)
    fit = fit_regression(t)
    models = fit["models"]["f_e"]
    assert fit["chosen"]["f_e"] == "floor_power"
    p = models["floor_power"]["params"]
    assert (p["f0"], p["a"], p["k"]) == pytest.approx((0.014, 0.7, 0.8), rel=0.15)
    # the paper's unweighted a A is far off in relative terms at small A; the chosen form is not
    assert models["linear"]["rms_log_loo"] > 3 * models["floor_power"]["rms_log_loo"]
    assert models["floor_power"]["loo_ratio_by_band"]["[0, 0.1)"]["median"] == pytest.approx(1, abs=0.1)
    assert models["linear"]["loo_ratio_by_band"]["[0, 0.1)"]["median"] < 0.5
    # the paper's keys stay, with the fitted range of the A column used
    assert fit["f_e = a A"]["a"] == pytest.approx(models["linear"]["params"]["a"])
    assert fit["A_column"] == "A_true" and fit["A_max"] == pytest.approx(t["A_true"].max())
    text = "\n".join(report_lines(fit))
    assert "**(chosen)**" in text and "f_e = a A (paper)" in text


def test_linear_errors_keep_the_linear_estimate():
    t = grid_table(lambda A: 0.3 * A)
    fit = fit_regression(t)
    name = fit["chosen"]["f_e"]
    A = np.geomspace(1e-3, 100, 7)
    np.testing.assert_allclose(evaluate("f_e", name, fit["models"]["f_e"][name]["params"], A), 0.3 * A, rtol=0.1)
    assert fit["f_e = a A"]["a"] == pytest.approx(0.3, rel=0.1)


def test_banded_fit_with_an_empty_band_uses_the_nearest_band():
    t = grid_table(lambda A: 0.5 * A)
    t = t[t["A_true"] < 1]  # nothing in [1, 10) or [10, inf)
    m = fit_regression(t, loo=False, chosen={"f_e": "banded", "theta_e_deg": "saturating"})["models"]["f_e"]["banded"]
    assert np.isnan(m["params"]["a2"]) and np.isnan(m["params"]["a3"])
    assert evaluate("f_e", "banded", m["params"], 50.0) == pytest.approx(m["params"]["a1"] * 50.0)
    assert list(band_index([0.0, 0.05, 0.1, 5, 1e4])) == [0, 0, 1, 2, len(BANDS) - 2]
    assert set(MODELS["f_e"]) >= {"linear", "power", "floor_power", "banded"}


def test_fit_range_is_the_range_of_the_fitted_A_column():
    t = grid_table(lambda A: 0.3 * A)
    fit = fit_from_points(t, "synthetic")  # A_true present: fitted on it
    assert fit.A_column == "A_true"
    assert (fit.A_min, fit.A_max) == (pytest.approx(t["A_true"].min()), pytest.approx(t["A_true"].max()))
    assert t["A"].max() > fit.A_max  # the noisy column reaches further: a value there must warn
    assert not fit.in_range(float(t["A"].max())) and fit.in_range(1.0)


def test_old_fig17_provenance_takes_the_range_of_its_own_A_column(tmp_path, monkeypatch):
    t = grid_table(lambda A: 0.3 * A)
    reg = fit_regression(t, loo=False, chosen={"f_e": "linear", "theta_e_deg": "saturating"})
    old = {k: reg[k] for k in ("n_points", "A_column", "f_e = a A", "theta_e = b - c / (A + d)")}
    (tmp_path / "fig17").mkdir()
    prov = tmp_path / "fig17" / "provenance.json"
    prov.write_text(json.dumps({"extras": {"regression": old}}))
    t.to_csv(tmp_path / "fig17" / "tidy.csv", index=False)
    monkeypatch.setattr(regression_mod, "FIG17_PROVENANCE", prov)
    fit = load_regression("fig17")
    assert fit.A_max == pytest.approx(t["A_true"].max()) and fit.A_max < t["A"].max()
    assert not fit.has_best


def test_A_interval_covers_the_noise_free_A():
    # only the stresses enter A: 591 particles with heterogeneous compressive stresses, noise of sd
    # sigma on each diagonal component (the model of add_stress_noise)
    rng = np.random.default_rng(0)
    base = -np.abs(rng.lognormal(0, 0.7, (591, 1))) * np.array([[1.0, 1.2, 0.8, 0.1, 0.05, 0.02]])
    sigma = 1.0
    for A0 in (0.2, 10.0):  # well determined, and where the mean trace is within noise of zero
        stress = base * (sigma / A0) / abs(base[:, :3].sum(axis=1).mean())
        assert stress_amplitude(SimpleNamespace(stress_pa=stress), sigma) == pytest.approx(A0)
        inside = []
        for k in range(400):
            noisy = SimpleNamespace(stress_pa=stress + sigma * rng.standard_normal(stress.shape))
            lo, hi = stress_amplitude_interval(noisy, sigma)
            assert lo <= stress_amplitude(noisy, sigma) <= hi
            inside.append(lo <= A0 <= hi)
        assert 0.92 <= np.mean(inside) <= 0.985, (A0, np.mean(inside))
        if A0 > 5:
            assert np.isinf(hi) or hi > 2 * lo  # infer-measured warns when the data do not pin A


def validation_table():
    # band [0, 0.1): MC right, paper's regression 5x low; band [1, 10): every estimate low, MC least
    A = np.array([0.01, 0.02, 0.05, 2.0, 3.0, 5.0])
    true = np.array([0.02, 0.03, 0.06, 1.0, 2.0, 9.0])
    return pd.DataFrame({"A": A, "f_e_true": true, "f_e_mc": true * [1.05, 0.95, 1.1, 0.6, 0.4, 0.3],
                         "f_e_reg_loo": true * 0.2, "f_e_best_loo": true * [1.3, 0.7, 1.2, 0.3, 0.2, 0.1],
                         "theta_e_true": 10.0, "theta_e_mc": 10.5, "theta_e_reg_loo": 9.0,
                         "theta_e_best_loo": 10.1})


def test_recommendation_per_band():
    rec = recommendations(validation_table())
    low, high = rec["bands"]
    assert [b["band"] for b in rec["bands"]] == ["[0, 0.1)", "[1, 10)"] and low["n_cases"] == 3
    assert low["f_e"]["use"] == "montecarlo" and low["f_e"]["reliable"]
    assert low["f_e"]["estimates"]["regression_paper"]["worst_ratio"] == pytest.approx(0.2)
    assert high["f_e"]["use"] == "montecarlo" and not high["f_e"]["reliable"] and high["f_e"]["lower_bound"]
    assert high["theta_e"]["use"] == "regression_best" and high["theta_e"]["reliable"]
    a = advice(rec, 0.03)
    assert a["band"] == "[0, 0.1)" and a["f_e"]["text"].startswith("trust the Monte-Carlo")
    assert "lower bound" in advice(rec, 4.0)["f_e"]["text"]
    assert advice(rec, 0.5) is None and advice(None, 0.03) is None


def test_regression_fit_round_trips_through_json(tmp_path):
    fit = fit_from_points(grid_table(lambda A: 0.014 + 0.7 * A**0.8), "synthetic")
    back = RegressionFit(**json.loads(json.dumps(fit.to_dict())))
    assert back.has_best and back.best("f_e", 0.2) == pytest.approx(fit.best("f_e", 0.2))
    assert back.best("f_e", 0.2) == pytest.approx(0.014 + 0.7 * 0.2**0.8, rel=0.1)
