"""Tables VII-XI in the paper's design, and how non-optimal points reach (or do not reach) a cell."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pandas as pd
import pytest

from harness.report.outputs import aggregate_frame, cell_text, pivot_markdown
from harness.report.paper_tables import load_published, pivot_published
from harness.sweep.spec import expand, load_scenario, parse_scenario

SCENARIOS = Path(__file__).resolve().parents[1] / "scenarios"
PUBLISHED = load_published()


def _scenario(name: str):
    return load_scenario(SCENARIOS / f"{name}.toml")


def _points(name: str):
    s = _scenario(name)
    return s, expand(s, resolve=lambda n: n)


def _cells(points) -> dict[tuple[str, str], object]:
    return {(p.labels["method"], p.labels["error"]): p for p in points if p.replicate == 0}


@pytest.mark.parametrize("name, table", [("table07", "table_VII"), ("table08", "table_VIII")])
def test_method_tables_have_the_papers_rows_and_columns(name, table):
    s, points = _points(name)
    cells = _cells(points)
    rows = {c["label"]: c["published"] for c in s.cases["method"]}
    cols = {c["label"]: c["published"] for c in s.cases["error"]}
    pub = PUBLISHED[table]
    assert sorted(rows.values()) == sorted(k for k in pub if k != "columns")
    assert sorted(f"{c}_{m}" for c in cols.values() for m in ("f_e", "theta_e")) == sorted(pub["columns"])
    assert len(cells) == len(rows) * len(cols)
    by_key = {(rows[r], cols[c]): p for (r, c), p in cells.items()}
    # the change is crossed with every error, applied after it
    assert [n for n, _ in by_key[("m1_unit", "N")].chain] == ["stress_noise", "unit_change"]
    assert [n for n, _ in by_key[("m2_l10_origin", "V")].chain] == ["virtual_contacts", "origin_shift"]
    assert [n for n, _ in by_key[("m1_origin", "none")].chain] == ["origin_shift"]
    assert by_key[("m3_j1", "C")].chain == (("missing_contacts", {"n_c": 0.01}),)
    assert by_key[("m3_j1", "S")].chain == (("missing_stresses", {"n_p": 0.5}),)
    assert by_key[("m3_j1", "N")].settings["norm"] == 1 and by_key[("m3_j2", "N")].settings["norm"] == 2
    assert by_key[("m2_l0p1_unit", "C")].settings == {"method": 2, "lam": 0.1}
    # every row of the same column sees the same random draws (the error is step 0 everywhere)
    assert by_key[("m1_unit", "N")].chain[0] == by_key[("m3_j2", "N")].chain[0]


@pytest.mark.parametrize("name, table, n_p, tag", [("table09", "table_IX", 0.5, "S1"), ("table10", "table_X", 0.25, "S2"),
                                                   ("table11", "table_XI", 0.05, "S3")])
def test_mixed_tables_have_noise_in_every_column(name, table, n_p, tag):
    s, points = _points(name)
    pub = PUBLISHED[table]
    cols = {c["label"]: c["published"] for c in s.cases["error"]}
    assert sorted(f"{c}_{m}" for c in cols.values() for m in ("f_e", "theta_e")) == sorted(pub["columns"])
    assert {c["published"] for c in s.cases["method"]} == {"j1", "j2"}
    for p in points:
        steps = dict(p.chain)
        parts = cols[p.labels["error"]].split("+")
        assert steps["stress_noise"] == {"scale": 1.0}
        assert steps["missing_stresses"]["n_p"] == (n_p if tag in parts else 0.0)
        assert steps["missing_contacts"]["n_c"] == (0.01 if "C" in parts else 0.0)
        assert steps["virtual_contacts"]["n_r"] == (1.0 if "V" in parts else 0.0)
        assert p.dataset == "uniaxial_E1GPa_P0.1MPa" and p.settings["method"] == 3


@pytest.mark.parametrize("name, table", [("table07", "table_VII"), ("table08", "table_VIII"), ("table09", "table_IX"),
                                         ("table10", "table_X"), ("table11", "table_XI")])
def test_every_published_cell_has_one_scenario_cell(name, table):
    values = pivot_published(_scenario(name))
    pub = PUBLISHED[table]
    n_numbers = sum(len(v) for k, v in pub.items() if k != "columns")
    assert len(values) == n_numbers
    assert set(values.values()) <= {float(x) for k, v in pub.items() if k != "columns" for x in v}


def test_chain_append_composes_two_axes(tmp_path):
    raw = {"title": "t", "dataset": "uniaxial_E1GPa_P0.1MPa",
           "cases": {"row": [{"label": "plain"}, {"label": "moved", "chain_append": [{"step": "origin_shift"}]}],
                     "error": [{"label": "none", "chain": []},
                               {"label": "N", "chain": [{"step": "stress_noise", "scale": 1.0}]}]}}
    s = parse_scenario(raw, tmp_path / "t.toml")
    chains = {(p.labels["row"], p.labels["error"]): [n for n, _ in p.chain] for p in expand(s, resolve=lambda n: n)}
    assert chains == {("plain", "none"): [], ("plain", "N"): ["stress_noise"], ("moved", "none"): ["origin_shift"],
                      ("moved", "N"): ["stress_noise", "origin_shift"]}


def _tidy(rows: list[tuple[str, str, str, float, float]]) -> pd.DataFrame:
    """Synthetic tidy rows (method, error, status, f_e, zeroed_fraction), one per replicate."""
    return pd.DataFrame([{"method": m, "error": e, "dataset": "d", "replicate": i, "ok": st != "error", "status": st,
                          "f_e": fe, "theta_e_deg": 10 * fe, "zeroed_fraction": z}
                         for i, (m, e, st, fe, z) in enumerate(rows)])


@pytest.fixture
def table07():
    return _scenario("table07")


def test_non_optimal_points_leave_the_means_and_show_in_the_cell(table07):
    tidy = _tidy([("method 1", "no error", "optimal", 0.1, 0.0), ("method 1", "no error", "inaccurate", 0.9, 0.0),
                  ("method 1", "no error", "optimal", 0.3, 0.0),
                  ("method 1, origin (-1 km)", "no error", "numerical_error", 0.4, 0.0),
                  ("method 1, origin (-1 km)", "no error", "numerical_error", 0.5, 0.0),
                  ("method 1", "C: n_c = 0.01", "optimal", 1.0, 1.0),
                  ("method 3, j = 2", "V: n_r = 1", "error", np.nan, np.nan)])
    agg = aggregate_frame(tidy, table07).set_index(["method", "error"])
    plain = agg.loc[("method 1", "no error")]
    assert plain["f_e_mean"] == pytest.approx(0.2) and plain["n_replicates"] == 2 and plain["n_points"] == 3
    assert cell_text(plain, "f_e", 100.0) == "20 ± 14 (1 of 3 inaccurate excluded)"
    shifted = agg.loc[("method 1, origin (-1 km)", "no error")]
    assert shifted["n_replicates"] == 0 and np.isnan(shifted["f_e_mean"])
    assert cell_text(shifted, "f_e") == "— (2 of 2 numerical_error)"
    assert cell_text(agg.loc[("method 1", "C: n_c = 0.01")], "f_e", 100.0) == "100 (f ≡ 0)"
    assert cell_text(agg.loc[("method 3, j = 2", "V: n_r = 1")], "f_e") == "— (1 of 1 error)"


def test_replicates_that_differ_in_kind_are_counted_not_averaged(table07):
    m1, m3 = "method 1", "method 3, j = 2"
    tidy = _tidy([(m1, "C: n_c = 0.01", "optimal", 0.215, 0.06),   # Table VIII m1 C: one regular replicate,
                  (m1, "C: n_c = 0.01", "optimal", 1.0, 1.0),      # two with every force zero
                  (m1, "C: n_c = 0.01", "optimal", 1.0, 1.0),
                  (m1, "no error", "optimal", 0.1, 0.0), (m1, "no error", "optimal", 0.3, 0.0),
                  (m1, "no error", "optimal", 1.0, 1.0),           # one degenerate of three
                  (m3, "N: stress noise", "optimal", 0.2, 0.03), (m3, "N: stress noise", "optimal", 0.4, 0.03),
                  (m3, "N: stress noise", "numerical_error", 0.9, 0.03),
                  (m3, "no error", "optimal", 1.0, 1.0), (m3, "no error", "optimal", 1.0, 1.0)])
    tidy["degenerate"] = False
    tidy.loc[1, "degenerate"] = True  # the solver's flag caught one; the zeroed fraction says the others
    tidy.loc[tidy["zeroed_fraction"] == 1.0, "theta_e_deg"] = np.nan  # f = 0 has no direction
    tidy.loc[7, "theta_e_deg"] = np.nan
    agg = aggregate_frame(tidy, table07).set_index(["method", "error"])
    c = agg.loc[(m1, "C: n_c = 0.01")]
    assert (c["n_points"], c["n_optimal"], c["n_degenerate"], c["n_replicates"]) == (3, 3, 2, 1)
    assert c["f_e_mean"] == pytest.approx(0.215) and c["f_e_n"] == 1 and np.isnan(c["f_e_sd"])
    assert c["theta_e_deg_n"] == 1 and c["mixed_kinds"] and c["degenerate_fraction"] == pytest.approx(2 / 3)
    assert cell_text(c, "f_e", 100.0) == "21.5 (2 of 3 f ≡ 0 excluded)"
    d = agg.loc[(m1, "no error")]
    assert d["n_replicates"] == d["f_e_n"] == 2 and d["n_degenerate"] == 1 and d["f_e_mean"] == pytest.approx(0.2)
    n = agg.loc[(m3, "N: stress noise")]  # one not optimal; theta_e on one of the two averaged
    assert (n["n_not_optimal"], n["n_replicates"], n["f_e_n"], n["theta_e_deg_n"]) == (1, 2, 2, 1)
    assert n["mixed_kinds"] and n["not_optimal_fraction"] == pytest.approx(1 / 3)
    assert cell_text(n, "theta_e_deg") == "2 (n = 1) (1 of 3 numerical_error excluded)"
    z = agg.loc[(m3, "no error")]  # every point degenerate: one kind, f = 0 is the answer
    assert z["n_replicates"] == z["n_degenerate"] == 2 and not z["mixed_kinds"] and z["f_e_mean"] == 1.0
    assert z["theta_e_deg_n"] == 0 and cell_text(z, "f_e", 100.0) == "100 (f ≡ 0)"
    assert d["excluded"] == "1 of 3 f ≡ 0" and d["mixed_kinds"]


def test_paper_layout_puts_the_published_value_beside_ours(table07):
    tidy = _tidy([("method 3, j = 2", "N: stress noise", "optimal", 0.25, 0.04),
                  ("method 3, j = 2", "N: stress noise", "optimal", 0.27, 0.04),
                  ("method 1", "no error", "optimal", 0.0, 0.0)])
    md = pivot_markdown(aggregate_frame(tidy, table07), table07)
    pub = PUBLISHED["table_VII"]
    line = next(ln for ln in md.splitlines() if ln.startswith("| method 3, j = 2") and "26 ±" in ln)
    assert f"| {pub['m3_j2'][pub['columns'].index('N_f_e')]:g} |" in line
    assert "**f_e (%)**" in md and "**theta_e (deg)**" in md and "**zeroed_fraction (%)**" in md


# ---- the readings evaluator of the Table IX study ----------------------------------------

@pytest.fixture(scope="module")
def small(small_folder) -> str:
    return str(small_folder)


def _reading_point(small: str, reading: str, n_c: float = 0.05):
    from harness.sweep.spec import Point

    chain = (("stress_noise", {"scale": 1.0}), ("missing_stresses", {"n_p": 0.5}), ("missing_contacts", {"n_c": n_c}))
    return Point(scenario="readings", labels={}, dataset=small, chain=chain,
                 settings={"method": 3, "norm": 2, "lam": 1.0, "reading": reading}, seed=7, replicate=0,
                 evaluator="harness.evaluators.paper_readings:evaluate_reading")


def test_readings_find_the_deleted_contacts_and_agree_with_the_default_evaluator(small):
    from dataclasses import replace

    from harness.evaluators.paper_readings import deleted_contacts, evaluate_reading, load_dataset
    from harness.data.perturbations import apply_chain
    from harness.sweep.evaluate import run_point

    point = _reading_point(small, "spec")
    exact = load_dataset(small)
    measured = apply_chain(exact, point.chain, point.seed, point.replicate)
    deleted = deleted_contacts(exact, measured)
    assert deleted.sum() == exact.n_contacts - measured.n_contacts == round(0.05 * exact.n_contacts)
    spec = evaluate_reading(point)
    assert spec.status == "optimal" and spec.metrics["n_deleted"] == deleted.sum()
    default = run_point(replace(point, evaluator="inference", settings={"method": 3, "norm": 2, "lam": 1.0}))
    assert spec.metrics["f_e"] == pytest.approx(default["metrics"]["f_e"], rel=1e-4)
    counted = evaluate_reading(_reading_point(small, "f_e_counts_deleted"))
    assert counted.metrics["f_e"] > spec.metrics["f_e"]  # the deleted contacts add their |f_GT| to the error


def test_unknown_reading_is_a_user_error(small):
    from harness.evaluators.paper_readings import evaluate_reading
    from harness.errors import UserError

    with pytest.raises(UserError, match="unknown reading 'typo'"):
        evaluate_reading(_reading_point(small, "typo"))
