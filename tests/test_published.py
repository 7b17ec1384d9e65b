"""The published values beside the regenerated ones: the rule, the coverage, the readings from results/."""

from __future__ import annotations

import json
import shutil
from pathlib import Path

import numpy as np
import pandas as pd
import pytest

from harness.report.paper_tables import PUBLISHED_FILE
from harness.report.published import (COLUMNS, VERDICTS, comparison_frame, fit_readings, load_published, tolerance,
                                      verdict, write_comparison)

SCENARIOS = Path(__file__).resolve().parents[1] / "scenarios"
PUBLISHED = load_published()


def _n_numbers(pub: dict) -> int:
    """How many numbers the published file holds (each table cell, fit coefficient and claim once)."""
    n = 0
    for key, section in pub.items():
        if key == "table_VI":
            n += sum(len(r) - 1 for r in section["rows"])
        elif key == "section_IIIC":
            n += 1 + len(section["unknowns_range"])
        elif key == "regression":
            n += 1 + 3  # a; b, c, d
        elif key == "qualitative":
            n += len(section)
        else:
            n += sum(len(v) for k, v in section.items() if k != "columns")
    return n


def test_published_file_is_package_data_and_cites_the_paper():
    text = PUBLISHED_FILE.read_text()
    assert "Phys. Rev. E 105, 064902 (2022)" in text and "10.1103/PhysRevE.105.064902" in text
    for key, section in PUBLISHED.items():
        if isinstance(section, dict) and "columns" in section and key != "table_VI":
            for row, values in section.items():
                if row != "columns":
                    assert len(values) == len(section["columns"]), (key, row)


@pytest.mark.parametrize("published, sd, unit, expected", [
    (10.0, 0.0, "percent", 1.5),     # 15 % of the value
    (1.0, 0.0, "percent", 0.5),      # the 0.5 percentage-point floor
    (0.0, 0.0, "deg", 0.5),          # the 0.5 deg floor
    (10.0, 1.0, "percent", 3.0),     # 3 replicate sd
    (0.16, 0.0, "", 0.024),          # no floor for a coefficient
])
def test_tolerance(published, sd, unit, expected):
    assert tolerance(published, sd, unit) == pytest.approx(expected)


def test_verdict():
    assert verdict(10.0, 11.4, 0.0, "percent") == "agrees"
    assert verdict(10.0, 11.6, 0.0, "percent") == "differs"
    assert verdict(10.0, 11.6, 0.6, "percent") == "agrees"
    assert verdict(10.0, None, 0.0, "percent") == "not_comparable"
    assert verdict(10.0, float("nan"), 0.0, "percent") == "not_comparable"


def test_every_published_number_has_a_row_even_without_results(tmp_path):
    frame = comparison_frame(tmp_path, SCENARIOS)
    assert list(frame.columns) == COLUMNS
    assert len(frame) == _n_numbers(PUBLISHED)
    assert set(frame["verdict"]) == {"not_comparable"}
    assert frame["note"].str.len().gt(0).all()


def _write_table07(results: Path, cells: dict[tuple[str, str], tuple[float, float, int, str]]) -> None:
    """A synthetic results/table07/aggregate.csv: (method, error) -> (f_e mean, f_e sd, n optimal, excluded)."""
    rows = [{"method": m, "error": e, "dataset": "d", "n_replicates": n, "n_points": 3, "excluded": ex,
             "f_e_mean": fe, "f_e_sd": sd, "theta_e_deg_mean": 100 * fe, "theta_e_deg_sd": 0.0,
             "zeroed_fraction_mean": 1.0 if fe == 1.0 else 0.01, "zeroed_fraction_sd": 0.0}
            for (m, e), (fe, sd, n, ex) in cells.items()]
    (results / "table07").mkdir(parents=True)
    pd.DataFrame(rows).to_csv(results / "table07" / "aggregate.csv", index=False)


def test_paper_table_rows_read_aggregate(tmp_path):
    pub = PUBLISHED["table_VII"]
    n_fe = pub["m3_j2"][pub["columns"].index("N_f_e")]
    _write_table07(tmp_path, {("method 3, j = 2", "N: stress noise"): (n_fe / 100 * 1.1, 0.0, 3, ""),
                              ("method 1", "N: stress noise"): (0.5, 0.001, 3, ""),
                              ("method 1, origin (-1 km)", "no error"): (np.nan, np.nan, 0, "3 of 3 numerical_error"),
                              ("method 1", "C: n_c = 0.01"): (1.0, 0.0, 3, "")})
    frame = comparison_frame(tmp_path, SCENARIOS).set_index(["table", "row", "column", "metric"])
    near = frame.loc[("Table VII", "m3_j2", "N", "f_e_percent")]
    assert near["regenerated"] == pytest.approx(n_fe * 1.1) and near["verdict"] == "agrees"
    assert near["abs_diff"] == pytest.approx(0.1 * n_fe) and near["rel_diff"] == pytest.approx(0.1)
    # a difference no hypothesis of harness/reference/hypotheses.toml applies to: cause unknown, none named
    differs = frame.loc[("Table VII", "m1_none", "N", "f_e_percent")]
    assert differs["verdict"] == "differs_cause_unknown" and differs["hypothesis"] == ""
    failed = frame.loc[("Table VII", "m1_origin", "none", "f_e_percent")]
    assert failed["verdict"] == "not_comparable" and "3 of 3 numerical_error" in failed["note"]
    assert failed["hypothesis"] == "not_regenerated"  # no tidy.csv: nothing known of its points
    assert "degenerate" in frame.loc[("Table VII", "m1_none", "C", "f_e_percent"), "note"]
    assert frame.loc[("Table VII", "m1_none", "N", "theta_e_deg"), "regenerated"] == pytest.approx(50.0)
    assert set(frame["verdict"]) <= set(VERDICTS)


def test_claims_use_the_checks_and_fig07_is_measured(tmp_path):
    (tmp_path / "fig10").mkdir()
    (tmp_path / "fig10" / "checks.json").write_text(json.dumps([{"metric": "f_e", "trend": "increasing", "holds": True,
                                                                 "detail": "rho = 1"}]))
    (tmp_path / "fig05").mkdir()
    (tmp_path / "fig05" / "checks.json").write_text(json.dumps([{"metric": "f_e", "trend": "decreasing", "holds": False,
                                                                 "detail": "rho = 0.1"}]))
    (tmp_path / "fig07").mkdir()
    sd = {"uniaxial, 100000": 0.3, "triaxial, 100000": 0.2}
    (tmp_path / "fig07" / "provenance.json").write_text(json.dumps({"extras": {"f_se_norm_gaussian_sd": sd}}))
    pd.DataFrame([{"geometry": "uniaxial", "pressure_pa": 1e5, "f_e_mean": 0.24},
                  {"geometry": "triaxial", "pressure_pa": 1e5, "f_e_mean": 0.16}]).to_csv(
        tmp_path / "fig07" / "aggregate.csv", index=False)
    frame = comparison_frame(tmp_path, SCENARIOS)
    claims = frame[frame["table"] == "qualitative"].set_index("row")
    assert claims.loc["fig10", "verdict"] == "agrees" and claims.loc["fig05", "verdict"] == "differs_cause_unknown"
    assert claims.loc["fig07", "regenerated"] == pytest.approx(np.mean([0.3 / 0.24, 0.2 / 0.16]))
    assert claims.loc["fig13", "verdict"] == "not_comparable"


def test_fit_readings_recover_a_known_slope(tmp_path):
    rng = np.random.default_rng(0)
    A = np.geomspace(1e-3, 50, 40)
    tidy = pd.DataFrame({"ok": True, "status": "optimal", "in_means": True, "A_true": A, "A": A,
                         "f_e": 0.3 * A * (1 + 0.01 * rng.standard_normal(len(A))),
                         "theta_e_deg": 20 - 5 / (A + 0.5)})
    (tmp_path / "fig17").mkdir()
    tidy.to_csv(tmp_path / "fig17" / "tidy.csv", index=False)
    readings = {r["reading"]: r for r in fit_readings(tmp_path)}
    harness = readings["all points, A from the exact stresses (harness)"]
    assert harness["a"] == pytest.approx(0.3, rel=0.02) and harness["n_points"] == 40
    assert harness["b"] == pytest.approx(20, rel=1e-3) and harness["d"] == pytest.approx(0.5, rel=1e-2)
    assert readings["A <= 10 only"]["A_range"][1] <= 10
    # on the mean pressure A is 3x larger, so the slope is 3x smaller
    assert readings["A on the mean pressure |<tr sigma>| / 3, A <= 10"]["a"] == pytest.approx(0.1, rel=0.02)
    frame = comparison_frame(tmp_path, SCENARIOS).set_index(["table", "column"])
    assert frame.loc[("Eq. 28", "a"), "regenerated"] == pytest.approx(harness["a"])


def test_write_comparison_is_recomputable_from_results(tmp_path):
    """The CSV depends on results/ alone: copying the folder elsewhere gives the same file."""
    _write_table07(tmp_path / "a", {("method 3, j = 2", "N: stress noise"): (0.25, 0.01, 3, "")})
    path, frame = write_comparison(tmp_path / "a", SCENARIOS)
    shutil.copytree(tmp_path / "a", tmp_path / "b")
    _, again = write_comparison(tmp_path / "b", SCENARIOS)
    pd.testing.assert_frame_equal(frame, again)
    assert pd.read_csv(path).shape == frame.shape
