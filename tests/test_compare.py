"""`harness compare`: a deliberate change exits 1 and names what moved; an unchanged rerun exits 0;
nothing compared (a mistyped name) exits 2; timings only as same-run ratios; no temp folder left."""

from __future__ import annotations

import re
import textwrap
import time
from pathlib import Path

import numpy as np
import pandas as pd
import pytest

from harness.cli.main import main
from harness.errors import UserError
from harness.inference.metrics import metric_facts
from harness.report.compare import compare_results, direction, floor
from harness.sweep.evaluate import PointResult
from harness.sweep.overrides import apply_overrides, parse_assignment
from harness.sweep.spec import load_scenario



def shifted(point) -> PointResult:
    """A cheap evaluator: f_e = 0.1 x (1 + worsen) with a small replicate spread; sleeps sleep_s."""
    t0 = time.perf_counter()
    time.sleep(float(point.settings["sleep_s"]))
    x = float(point.settings["x"])
    jitter = np.random.default_rng([point.seed, point.replicate, int(10 * x)]).normal(0, 1e-3)
    fe = 0.1 * x * (1 + float(point.settings["worsen"])) + jitter
    return PointResult(metrics={"f_e": fe, "theta_e_deg": 100 * fe, "n_contacts": 42.0,
                                "solve_time_s": time.perf_counter() - t0})


SCENARIO = """
title = "shifted"
dataset = "{dataset}"
evaluator = "tests.test_compare:shifted"
replicates = 3
seed = 1
[inference]
worsen = 0.0
sleep_s = 0.0
x = "$x"
[[chain]]  # a chain that draws: each replicate is its own point
step = "stress_noise"
scale = 1.0
[sweep]
x = [1.0, 2.0]
"""


@pytest.fixture(scope="module")
def setup(tmp_path_factory, small_folder):
    tmp_path = tmp_path_factory.mktemp("compare")
    scen = tmp_path / "scenarios"
    scen.mkdir()
    (scen / "shifted.toml").write_text(textwrap.dedent(SCENARIO.format(dataset=small_folder)))
    opts = ["--scenarios-dir", str(scen), "--executor", "serial", "-j", "1", "--no-progress",
            "--cache-dir", str(tmp_path / "cache")]
    assert main(["run", "shifted", "--results-dir", str(tmp_path / "base"), *opts]) == 0
    return tmp_path, opts


@pytest.fixture()
def private_tmpdir(tmp_path, monkeypatch):
    """TMPDIR for this test alone (to see what the command leaves there)."""
    import tempfile

    monkeypatch.setenv("TMPDIR", str(tmp_path))
    monkeypatch.setattr(tempfile, "tempdir", None)  # re-read TMPDIR
    return tmp_path


def _compare(tmp_path, opts, *extra) -> int:
    return main(["compare", "--baseline", str(tmp_path / "base"), *opts, *extra])


def test_unchanged_rerun_exits_0_and_leaves_no_temp_folder(setup, capsys, private_tmpdir):
    tmp_path, opts = setup
    assert _compare(tmp_path, opts) == 0
    out = capsys.readouterr().out
    assert out.startswith("OK: 0 worse") and "no metric moved" in out
    assert "solve time: not compared" in out  # another run's timings are never compared
    assert list(private_tmpdir.iterdir()) == []


def test_deliberate_change_exits_1_and_names_what_moved(setup, capsys):
    tmp_path, opts = setup
    assert _compare(tmp_path, opts, "--set", "inference.worsen=0.5", "--no-timing") == 1
    out = capsys.readouterr().out
    first = out.splitlines()[0]
    assert first.startswith("REGRESSION: 4 worse, 0 better, 0 changed")  # f_e and theta_e in 2 cells
    assert re.search(r"worse   shifted \[x=2.0, dataset=small\] f_e: 0\.2\d* -> 0\.3\d* \(\+0\.1, \+50%", out)
    table = {ln.split()[0]: ln.split()[1:5] for ln in out.splitlines() if ln.startswith(("f_e ", "theta_e_deg "))}
    assert table == {"f_e": ["2", "0", "0", "0"], "theta_e_deg": ["2", "0", "0", "0"]}
    # --metrics narrows what is compared
    assert _compare(tmp_path, opts, "--set", "inference.worsen=0.5", "--no-timing", "--metrics", "theta*") == 1
    out = capsys.readouterr().out
    assert "2 worse" in out.splitlines()[0] and " f_e:" not in out


def test_a_sweep_override_compares_the_cells_it_ran(setup, capsys):
    tmp_path, opts = setup
    assert _compare(tmp_path, opts, "--set", "sweep.x=[2.0]") == 0  # x = 1 not rerun: not missing
    out = capsys.readouterr().out
    assert "in 1 cells" in out.splitlines()[0] and "solve time: not compared" in out  # no inference change
    assert _compare(tmp_path, opts, "--set", "sweep.x=[2.0]", "--set", "inference.sleep_s=0.02") == 1
    assert "SLOWER shifted: x" in (out := capsys.readouterr().out) and "over 3 point(s)" in out  # same cells timed


def test_a_change_for_the_better_exits_0(setup, capsys):
    tmp_path, opts = setup
    assert _compare(tmp_path, opts, "--set", "inference.worsen=-0.5", "--no-timing") == 0
    assert capsys.readouterr().out.startswith("OK: 0 worse, 4 better")


def test_slower_settings_are_timed_against_the_unchanged_ones_in_the_same_run(setup, capsys):
    tmp_path, opts = setup
    assert _compare(tmp_path, opts, "--set", "inference.sleep_s=0.04", "--metrics", "f_e") == 1
    out = capsys.readouterr().out
    line = next(ln for ln in out.splitlines() if "shifted: x" in ln)
    assert line.strip().startswith("SLOWER shifted") and "over 6 point(s)" in line
    assert float(line.split(": x")[1].split()[0]) > 10  # 40 ms against a few microseconds


def test_nothing_compared_exits_2_naming_what_did_not_match(setup, capsys):
    tmp_path, opts = setup
    assert _compare(tmp_path, opts, "--only", "shifed") == 2
    err = capsys.readouterr().err
    assert "--only shifed: not in the baseline" in err and "did you mean shifted" in err
    assert _compare(tmp_path, opts, "--metrics", "f_ee") == 2
    assert "did you mean f_e" in capsys.readouterr().err
    assert main(["compare", "--baseline", str(tmp_path / "scenarios"), *opts]) == 2  # no aggregate.csv at all
    assert "nothing to compare" in capsys.readouterr().err


def test_set_is_validated_and_run_keeps_results_apart(setup, capsys):
    tmp_path, opts = setup
    assert _compare(tmp_path, opts, "--set", "inference.wosren=1") == 2
    err = capsys.readouterr().err
    assert "did you mean inference.worsen" in err and "allowed: seed, replicates, inference.sleep_s, inference.worsen" in err
    assert _compare(tmp_path, opts, "--set", "seed=abc") == 2
    assert main(["run", "shifted", "--set", "inference.worsen=1", *opts]) == 2  # would overwrite results/
    assert "--results-dir" in capsys.readouterr().err
    assert main(["run", "shifed", "--results-dir", str(tmp_path / "x"), *opts]) == 2
    assert "did you mean shifted" in capsys.readouterr().err


def test_overrides_reach_every_point_and_case():
    s = load_scenario(Path(__file__).resolve().parents[1] / "scenarios" / "fig05.toml")
    changed = apply_overrides(s, [parse_assignment("inference.tol=1e-4"), parse_assignment("sweep.P=[0.1]"),
                                  parse_assignment("replicates=2")])
    assert changed.settings["tol"] == 1e-4 and changed.sweep["P"] == [0.1] and changed.replicates == 2
    assert changed.raw["inference"]["tol"] == 1e-4  # the provenance records the override
    assert parse_assignment("inference.solver=osqp") == ("inference.solver", "osqp")
    with pytest.raises(UserError, match="expected KEY=VALUE"):
        parse_assignment("inference.tol")
    with pytest.raises(UserError, match="allowed: seed, replicates, inference.method"):
        apply_overrides(s, [parse_assignment("inference.tl=1")])


def _frame(mean: float, sd: float, n_contacts: float = 100.0) -> pd.DataFrame:
    return pd.DataFrame({"x": [1.0], "dataset": ["d"], "n_replicates": [1], "f_e_mean": [mean], "f_e_sd": [sd],
                         "n_contacts_mean": [n_contacts], "n_contacts_sd": [np.nan],
                         "solve_time_s_mean": [1.0], "solve_time_s_sd": [0.0]})


def _write(folder: Path, frame: pd.DataFrame) -> None:
    (folder / "s").mkdir(parents=True)
    frame.to_csv(folder / "s" / "aggregate.csv", index=False)


def test_spread_free_cells_are_judged_against_the_registered_floor(tmp_path):
    assert direction("f_e") == direction("sigma_e_w_12") == "lower" and direction("f_se") == "zero"
    assert direction("n_contacts") == direction("zeroed_fraction") == "none"
    assert floor("f_e") == metric_facts("f_e").floor and floor("theta_e_deg") == metric_facts("theta_e_deg").floor
    fe = floor("f_e")
    _write(tmp_path / "b", _frame(0.01, np.nan))
    _write(tmp_path / "f", _frame(0.01 + 0.5 * fe, np.nan))  # below the floor of a fraction: not a move
    assert compare_results(tmp_path / "b", tmp_path / "f", ["s"]).moves == []
    _write(tmp_path / "g", _frame(0.01 + 3 * fe, np.nan, n_contacts=101))
    cmp = compare_results(tmp_path / "b", tmp_path / "g", ["s"])
    assert [(m.metric, m.verdict) for m in cmp.moves] == [("f_e", "worse"), ("n_contacts", "changed")]
    assert "no replicate spread" in cmp.moves[0].describe() and "inf" not in cmp.moves[0].describe()
    assert "solve_time_s" not in cmp.tally  # timings never compared across runs


def test_a_cell_leaving_the_exact_level_moves_whatever_the_floor(tmp_path):
    exact = metric_facts("f_e").exact
    assert 2.1e-7 < floor("f_e") and 6.7e-12 < exact < 2.1e-7  # the case of issue 22
    _write(tmp_path / "b", _frame(6.7e-12, np.nan))
    _write(tmp_path / "f", _frame(2.1e-7, np.nan))
    assert [(m.metric, m.verdict) for m in compare_results(tmp_path / "b", tmp_path / "f", ["s"]).moves] == [
        ("f_e", "worse")]
    assert [(m.metric, m.verdict) for m in compare_results(tmp_path / "f", tmp_path / "b", ["s"]).moves] == [
        ("f_e", "better")]
    _write(tmp_path / "g", _frame(0.5 * exact, np.nan))  # both at the exact level: rounding, not a move
    assert compare_results(tmp_path / "b", tmp_path / "g", ["s"]).moves == []


def test_count_columns_do_not_name_the_cell(tmp_path):
    """A cell whose kinds changed (one replicate degenerate now) is the same cell, with fewer averaged."""
    _write(tmp_path / "b", _frame(0.1, 0.01).assign(n_replicates=3, n_optimal=3, n_degenerate=0, mixed_kinds=False,
                                                    f_e_n=3, excluded="", exact_f_e=1e-12, n_exact=3))
    _write(tmp_path / "f", _frame(0.1, 0.01).assign(n_replicates=2, n_optimal=3, n_degenerate=1, mixed_kinds=True,
                                                    f_e_n=2, excluded="1 of 3 f ≡ 0", exact_f_e=2e-12, n_exact=2))
    cmp = compare_results(tmp_path / "b", tmp_path / "f", ["s"])
    assert cmp.n_cells == 1 and not cmp.moves and cmp.regression
    assert cmp.missing == ["s: [x=1.0, dataset=d] 1 replicate(s) with every force zero in the fresh results, 0 in the "
                           "baseline"]  # the averaged replicate's mean did not move: the kind did
    assert not compare_results(tmp_path / "f", tmp_path / "b", ["s"]).regression
    _write(tmp_path / "old", _frame(0.1, 0.01).assign(n_replicates=3))  # written before the kinds were counted
    assert not compare_results(tmp_path / "old", tmp_path / "f", ["s"]).regression


def test_missing_cells_and_metrics_are_regressions(tmp_path):
    _write(tmp_path / "b", pd.concat([_frame(0.1, 0.01).assign(n_replicates=3), _frame(0.2, 0.01).assign(x=2.0)]))
    _write(tmp_path / "f", _frame(0.1, 0.01).assign(n_replicates=2).drop(columns=["n_contacts_mean", "n_contacts_sd"]))
    cmp = compare_results(tmp_path / "b", tmp_path / "f", ["s"])
    assert cmp.regression and not cmp.moves
    assert any("x=2.0" in m for m in cmp.missing) and any("metric n_contacts missing" in m for m in cmp.missing)
    assert any("2 of 3 optimal replicates" in m for m in cmp.missing)  # a point failed: its cell has fewer replicates
    with pytest.raises(UserError, match="nothing to compare"):
        compare_results(tmp_path / "b", tmp_path / "f", ["nosuch"])


def test_no_stale_fresh_folder_after_an_error(setup, private_tmpdir):
    tmp_path, opts = setup
    assert _compare(tmp_path, opts, "--metrics", "nosuch") == 2  # fails after the fresh run
    assert list(private_tmpdir.iterdir()) == []
