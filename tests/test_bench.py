"""harness bench and harness methods: plugins from outside, the scorecard, regression mode."""

from __future__ import annotations

import importlib.metadata
import json
import re
import textwrap
from pathlib import Path

import pytest

from harness import registry
from harness.cli.main import main


REPO = Path(__file__).resolve().parents[1]
PLUGIN = REPO / "examples" / "plugin_method" / "harness_plugin_example" / "methods.py"
LSQ = f"{PLUGIN}:unconstrained_lsq"
LSQ_LABEL = "methods.py:unconstrained_lsq"  # a file method is labelled without its folders


@pytest.fixture(scope="module")
def suite(tmp_path_factory, small_folder) -> Path:
    root = tmp_path_factory.mktemp("bench")
    folder = small_folder
    path = root / "tiny.toml"
    path.write_text(textwrap.dedent(f"""
        title = "tiny"
        version = 1
        seed = 3
        replicates = 3
        datasets = ["{folder}"]
        reference = "method3"
        [[errors]]
        label = "exact"
        chain = []
        [[errors]]
        label = "N"
        chain = [{{ step = "stress_noise", scale = 1.0 }}]
        [[errors]]
        label = "C"
        chain = [{{ step = "missing_contacts", n_c = 0.05 }}]
        """))
    return path


def bench(tmp_path, suite, *args) -> tuple[int, dict]:
    out = tmp_path / "out"
    code = main(["bench", "--suite", str(suite), "--executor", "serial", "--no-progress", "--cache-dir",
                 str(tmp_path / "cache"), "--out", str(out), *args])
    return code, json.loads((out / "scorecard.json").read_text())


def test_a_plugin_method_is_scored_against_method3(tmp_path, suite):
    code, card = bench(tmp_path, suite, "--method", "method3", "--method", LSQ)
    assert code == 0
    m3, lsq = card["cells"]["method3"], card["cells"][LSQ_LABEL]
    assert m3["exact"]["f_e"] < 1e-6 and lsq["exact"]["f_e"] < 1e-6  # both exact on exact inputs
    # under stress noise the cones matter: the unconstrained inversion is far worse
    assert lsq["N"]["f_e"] > 1.5 * m3["N"]["f_e"] and lsq["N"]["theta_e_deg"] > 2 * m3["N"]["theta_e_deg"]
    assert card["methods"][LSQ_LABEL]["origin"].startswith("file ")
    assert card["methods"][LSQ_LABEL]["name"] == LSQ
    assert {"heatmap.png", "error_vs_time.png", "scorecard.md", "scorecard.csv"} <= {
        p.name for p in (tmp_path / "out").iterdir()}


def test_regression_mode_flags_a_worse_setting_and_passes_an_unchanged_one(tmp_path, suite, capsys):
    base = tmp_path / "baseline.json"
    assert bench(tmp_path, suite, "--method", "method3", "--save-baseline", str(base))[0] == 0
    assert bench(tmp_path, suite, "--method", "method3", "--baseline", str(base))[0] == 0
    assert "0 worse" in capsys.readouterr().err
    code, _ = bench(tmp_path, suite, "--method", "method3(lam=100)", "--baseline", str(base))
    err = capsys.readouterr().err
    assert code == 1, err
    # a heavy equilibrium weight barely helps under noise but ruins the missing-contact case
    assert "WORSE  method3(lam=100) / C / f_e:" in err


def test_a_broken_plugin_is_named_and_the_suite_goes_on(tmp_path, suite, capsys):
    bad = tmp_path / "bad.py"
    bad.write_text(textwrap.dedent("""
        import numpy as np
        from harness.inference.methods import MethodResult
        def wrong_shape(measured, settings):
            return MethodResult(np.zeros((3, 3)))
        """))
    code, card = bench(tmp_path, suite, "--method", f"{bad}:wrong_shape")
    assert code == 3  # results incomplete: a method's points failed (README, "Exit codes and limits")
    cell = card["cells"]["bad.py:wrong_shape"]["N"]
    assert cell["failed"] == cell["n_points"] == 3
    assert "returned forces of shape (3, 3)" in " ".join(cell["failures"])
    assert card["cells"]["method3"]["N"]["failed"] == 0  # the other method's points ran
    assert main(["bench", "--suite", str(suite), "--method", "no_such_method"]) == 2
    assert "unknown method 'no_such_method'" in capsys.readouterr().err


def test_entry_point_plugins_are_listed(monkeypatch, capsys):
    eps = [importlib.metadata.EntryPoint("lsq_ep_test", "harness_plugin_example.methods:unconstrained_lsq",
                                         "harness.methods"),
           importlib.metadata.EntryPoint("broken_ep_test", "no_such_plugin_module:fn", "harness.methods")]
    monkeypatch.syspath_prepend(str(PLUGIN.parents[1]))
    monkeypatch.setattr(registry, "_entry_points", lambda group: eps if group == "harness.methods" else [])
    fresh = registry.Registry("method", "harness.methods", registry._method_contract,
                             builtins=("harness.inference.methods",))
    fresh._entries = {k: e for k, e in registry.METHODS._entries.items() if e.origin == "built-in"}
    monkeypatch.setattr(registry, "METHODS", fresh)
    monkeypatch.setitem(registry.ALL, "method", fresh)
    assert main(["methods", "--json"]) == 0
    rows = {r["name"]: r for r in json.loads(capsys.readouterr().out)}
    assert rows["lsq_ep_test"]["imports"] and rows["lsq_ep_test"]["origin"].startswith("entry point")
    assert not rows["broken_ep_test"]["imports"] and "no_such_plugin_module" in rows["broken_ep_test"]["error"]
    assert rows["method3"]["origin"] == "built-in" and rows["clarabel"]["kind"] == "solver"


@pytest.mark.parametrize("edit, message", [
    (lambda t: t.replace('title = "tiny"', 'titel = "tiny"'), "unknown key.s. titel; known:"),
    (lambda t: t.replace("n_c = 0.05", "n_c = 5"), r"n_c = 5 is outside \[0, 1\]"),
    (lambda t: t.replace('step = "stress_noise"', 'step = "stress_nois"'), "unknown perturbation 'stress_nois'"),
    (lambda t: t.replace("/small", "/no_such_packing"), "no_such_packing: not a dataset folder"),
    (lambda t: t.replace('version = 1\n', ''), "missing key 'version'"),
])
def test_suite_mistakes_are_named_before_anything_runs(tmp_path, suite, edit, message, capsys):
    bad = tmp_path / "bad.toml"
    bad.write_text(edit(suite.read_text()))
    assert main(["bench", "--suite", str(bad), "--executor", "serial", "--out", str(tmp_path / "o")]) == 2
    err = capsys.readouterr().err
    assert str(bad) in err and re.search(message, err), err
    assert not (tmp_path / "o").exists()
