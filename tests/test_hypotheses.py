"""Hypotheses as data: expressions, outcomes, verdict classes, cell facts, and the committed file."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pandas as pd
import pytest

from harness.report.cell_facts import cell_facts
from harness.report.hypotheses import (CLASSES, HYPOTHESES_FILE, Context, Hypothesis, Missing, decide, evaluate,
                                       load_hypotheses, outcome)
from harness.report.published import agrees, comparison_frame, load_published

ROOT = Path(__file__).resolve().parents[1]
SCENARIOS = ROOT / "scenarios"
RESULTS = ROOT / "results"


def _h(id_: str, supported: str, **kw) -> Hypothesis:
    return Hypothesis(id_, "s", (), ({"base": ["differs", "mixed"]},), supported, **kw)


def test_expressions_reject_attributes_and_private_names(tmp_path):
    for bad in ["().__class__", "_x + 1", "(lambda: 1)()", "x[0].y"]:
        path = tmp_path / "h.toml"
        path.write_text(f'[[hypothesis]]\nid = "a"\nstatement = "s"\ntested_by = []\napplies = []\nsupported = "{bad}"\n')
        with pytest.raises(ValueError, match="not allowed|expression"):
            load_hypotheses(path)
    # no builtin is reachable from an expression
    with pytest.raises(NameError):
        evaluate("open('x')", {})


def test_unknown_class_and_duplicate_id_are_rejected(tmp_path):
    path = tmp_path / "h.toml"
    path.write_text('[[hypothesis]]\nid = "a"\nstatement = "s"\ntested_by = []\napplies = []\nsupported = "True"\n'
                    'if_supported = "proven"\n')
    with pytest.raises(ValueError, match="if_supported 'proven'"):
        load_hypotheses(path)
    path.write_text(2 * '[[hypothesis]]\nid = "a"\nstatement = "s"\ntested_by = []\napplies = []\nsupported = "True"\n')
    with pytest.raises(ValueError, match="duplicate id"):
        load_hypotheses(path)


def test_outcome_is_computed_and_missing_data_leaves_it_untested():
    names = {"published": 10.0, "x": 11.0}
    assert outcome(_h("a", "x > published"), names).status == "supported"
    assert outcome(_h("a", "x < published"), names).status == "refuted"

    def missing():
        raise Missing("no results")
    assert outcome(_h("a", "f() > 1"), {"f": missing}).status == "untested"
    let = outcome(_h("a", "y > 20", let=(("y", "2 * x"),), measured=(("twice", "y"),)), names)
    assert let.status == "supported" and let.measured == {"twice": 22.0}


def test_decide_takes_the_class_by_precedence_and_never_names_an_untested_hypothesis():
    row = {"table": "T", "row": "r", "column": "c", "metric": "m"}
    hs = [_h("unknown", "False"), _h("tested", "True"), _h("inconsistent", "True", if_supported="paper_inconsistent"),
          _h("untested", "missing()")]

    def names(_):
        def missing():
            raise Missing("x")
        return {"missing": missing}
    v, tested = decide("differs", row, hs, names)
    assert v == "paper_inconsistent" and [h.id for h, _ in tested] == ["inconsistent", "tested", "unknown"]
    v, tested = decide("differs", row, hs[:1], names)
    assert v == "differs_cause_unknown" and [h.id for h, _ in tested] == ["unknown"]
    assert decide("differs", row, hs[3:], names) == ("differs_cause_unknown", [])
    assert decide("agrees", row, hs, names) == ("agrees", [])
    # a reason refuted does not count
    reason = _h("reason", "False", if_supported="not_comparable", if_refuted="")
    assert decide("mixed", row, [reason], names) == ("differs_cause_unknown", [])


def _tidy(rows):
    return pd.DataFrame([{"method": "m", "error": "e", "n_particles": 10, "n_contacts": 20, "n_withheld": 0,
                          "chain": "exact", **r} for r in rows])


def test_cell_facts_kinds_certificate_and_identification():
    steps = {"exact", "missing_stresses"}
    mixed = _tidy([{"in_means": True, "zeroed_fraction": 1.0, "degenerate": False, "chain": "missing_contacts(n_c=0.01)"},
                   {"in_means": True, "zeroed_fraction": 0.02, "degenerate": False, "chain": "missing_contacts(n_c=0.01)"},
                   {"in_means": False, "zeroed_fraction": np.nan, "degenerate": False, "chain": "missing_contacts(n_c=0.01)"}])
    f = cell_facts(mixed, {"method": "m", "error": "e"}, "f_e", 100.0, steps)
    assert f.kinds == {"with forces": 1, "f = 0": 1, "not optimal": 1} and f.mixed and f.certified is False
    assert f.exact is None
    exact = _tidy([{"in_means": False, "zeroed_fraction": np.nan, "chain": "missing_stresses(n_p=0.5)"}])
    f = cell_facts(exact, {"method": "m", "error": "e"}, "f_e", 100.0, steps)
    # 12 x 10 equations >= 3 x 20 unknowns: identified; exact stresses: the exact answer 0
    assert f.certified and f.identified and f.exact == 0.0 and not f.mixed
    under = exact.assign(n_contacts=50)
    assert cell_facts(under, {"method": "m", "error": "e"}, "f_e", 100.0, steps).identified is False
    # the per-point columns win when tidy.csv has them
    given = exact.assign(certified=True, identified=True, exact_f_e=0.002)
    assert cell_facts(given, {"method": "m", "error": "e"}, "f_e", 100.0, steps).exact == pytest.approx(0.2)


def test_the_committed_hypotheses_file_loads_and_names_known_tests():
    hyps, extra = load_hypotheses()
    assert hyps and HYPOTHESES_FILE.is_file()
    known = {p.stem for p in SCENARIOS.glob("*.toml")} | {"dem_protocols", "measured_validation"}
    for h in hyps:
        assert set(h.tested_by) <= known, h.id
        assert h.if_supported in CLASSES and h.if_refuted in (*CLASSES, "")
    assert "missing_stresses" in extra["certificate"]["steps"]


@pytest.mark.skipif(not (RESULTS / "study_m1_walls" / "tidy.csv").is_file(), reason="study results not regenerated")
def test_committed_results_every_verdict_names_a_tested_hypothesis():
    frame = comparison_frame(RESULTS, SCENARIOS)
    assert set(frame["verdict"]) <= set(CLASSES)
    other = frame[frame["verdict"] != "agrees"]
    assert (other["hypothesis"].str.len() > 0).all(), other.loc[other["hypothesis"] == "", ["table", "row", "column"]]
    m1c = frame[(frame["table"] == "Table VIII") & (frame["row"] == "m1_none") & (frame["column"] == "C")]
    assert (m1c["verdict"] != "agrees").all()  # its replicates differ in kind


def test_agrees_follows_the_rule():
    assert agrees(10.0, 11.4, 0.0, "percent") and not agrees(10.0, 11.6, 0.0, "percent")
    ctx = Context(Path("/nonexistent"), load_published(), pd.DataFrame(columns=["table", "row", "column", "metric"]),
                  [], lambda p, v, s, u: agrees(p, v, s, u))
    with pytest.raises(Missing):
        ctx.cell("table07", "f_e", method="x")
    assert ctx.paper("table_VII", "m3_j2", "N_f_e") == load_published()["table_VII"]["m3_j2"][2]


def test_table04_readings_match_the_table_and_differ_where_they_should():
    from harness.analysis.dem_statistics import table04
    from harness.data.dataset import Dataset
    from harness.evaluators.table04_readings import spreads
    from harness.paths import SHIPPED

    name = "uniaxial_E1GPa_P0.1MPa"
    ds = Dataset.load(SHIPPED / name)
    row = table04().set_index("dataset").loc[name]
    spec = spreads(ds, "spec")
    assert spec["std_normalised_force"] == pytest.approx(row["std_normalised_force"])
    assert spec["std_normalised_von_mises"] == pytest.approx(row["std_normalised_von_mises"])
    n = ds.n_contacts
    assert spreads(ds, "ddof1")["std_normalised_force"] == pytest.approx(spec["std_normalised_force"] * np.sqrt(n / (n - 1)))
    pair = np.linalg.norm(ds.force_n[ds.contact_q >= 0], axis=1)
    assert spreads(ds, "pair_only")["std_normalised_force"] == pytest.approx(np.std(pair / pair.mean()))
    assert spreads(ds, "pressure")["std_normalised_force"] == spec["std_normalised_force"]


def test_wall_friction_step_changes_only_wall_contacts():
    from harness.data.dataset import Dataset
    from harness.data.perturbations import set_wall_friction
    from harness.errors import UserError
    from harness.paths import SHIPPED

    ds = Dataset.load(SHIPPED / "uniaxial_E1GPa_P0.1MPa")
    out = set_wall_friction(ds, 0.4)
    wall = ds.contact_q < 0
    assert wall.any() and np.all(out.contact_friction[wall] == 0.4)
    assert np.array_equal(out.contact_friction[~wall], ds.contact_friction[~wall])
    with pytest.raises(UserError, match="wall friction"):
        set_wall_friction(ds, -1.0)


def test_base_verdict_uses_the_cell_facts():
    from harness.report.cell_facts import CellFacts
    from harness.report.published import Row

    def row(regenerated, **facts):
        return Row("T", "r", "c", "f_e_percent", 10.0, regenerated=regenerated, regenerated_sd=0.0, unit="percent",
                   facts=CellFacts(**facts))
    assert row(10.0, kinds={"with forces": 3}, certified=False, identified=True).base() == "agrees"
    # not identified: no verdict without a spread, the band widened by it with one
    assert row(14.0, kinds={"with forces": 3}, certified=False, identified=False).base() == "not_comparable"
    assert row(14.0, kinds={"with forces": 3}, certified=False, identified=False, spread=3.0).base() == "agrees"
    assert row(16.0, kinds={"with forces": 3}, certified=False, identified=False, spread=3.0).base() == "differs"
    # replicates of different kinds: no sd-based verdict
    assert row(10.0, kinds={"with forces": 1, "f = 0": 2}, certified=False, identified=True).base() == "mixed"
    # certified and identified: the paper against the exact answer, whatever the solver returned
    assert row(10.0, kinds={"not optimal": 3}, certified=True, identified=True, exact=0.0).base() == "differs_exact"
    assert row(None, kinds={"not optimal": 3}, certified=True, identified=True, exact=9.0).base() == "agrees"
