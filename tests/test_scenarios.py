"""Scenario machinery: spec parsing and expansion, cache keys, cached reruns, failures, kill -9, compare."""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import textwrap
import time
from pathlib import Path

import pandas as pd
import pytest

from harness.sweep import cache as cache_mod
from harness.sweep.cache import PointCache, key_material, point_key
from harness.report.compare import compare_results
from harness.report.regenerate import run_scenarios
from harness.report.readme import write_report
from harness.errors import UserError
from harness.sweep.spec import ScenarioError, expand, load_scenario


REPO = Path(__file__).resolve().parents[1]
FAKE = "tests.scenario_helpers:fake"


def write_scenario(folder: Path, name: str, body: str) -> Path:
    path = folder / f"{name}.toml"
    path.write_text(textwrap.dedent(body))
    return path


BASIC = """
title = "basic"
dataset = "{dataset}"
evaluator = "{evaluator}"
replicates = {replicates}
seed = 7
[inference]
sleep_s = {sleep}
fail_at = {fail_at}
[[chain]]
step = "stress_noise"
scale = "$x"
[sweep]
x = {xs}
[outputs]
plot = "curve"
x = "x"
y = ["f_e"]
"""


def basic(folder: Path, small_dir: Path, name="basic", replicates=2, xs="[0.5, 1.0, 2.0]", sleep=0.0,
          fail_at=-1.0) -> Path:
    return write_scenario(folder, name, BASIC.format(dataset=small_dir / "small", evaluator=FAKE, sleep=sleep,
                                                    replicates=replicates, xs=xs, fail_at=fail_at))


# ---- spec parsing and expansion --------------------------------------------------------

def test_expansion_crosses_sweep_cases_and_replicates(tmp_path, small_dir):
    path = write_scenario(tmp_path, "s", f"""
        title = "t"
        dataset = "{small_dir}/${{name}}"
        replicates = 2
        [[chain]]
        step = "stress_noise"
        scale = "$x"
        [sweep]
        x = [0.5, 1.0]
        name = ["small"]
        [[cases.method]]
        label = "m1"
        inference = {{method = 1}}
        [[cases.method]]
        label = "m3"
        inference = {{method = 3}}
        chain = [{{step = "missing_stresses", n_p = "$x"}}]
        """)
    s = load_scenario(path)
    points = expand(s)
    assert len(points) == 2 * 2 * 2
    assert s.axes == ["x", "name", "method"]
    p = points[0]
    assert p.labels == {"x": 0.5, "name": "small", "method": "m1"} and p.replicate == 0
    assert p.chain == (("stress_noise", {"scale": 0.5}),)  # typed substitution
    assert Path(p.dataset) == small_dir / "small"  # text templating
    m3 = [q for q in points if q.labels["method"] == "m3" and q.labels["x"] == 1.0]
    assert m3[0].chain == (("missing_stresses", {"n_p": 1.0}),) and m3[0].settings == {"method": 3}


@pytest.mark.parametrize("body, message", [
    ('title = "t"\ndataset = "d"\n[[chain]]\nstep = "stress_noise"\nscale = "$nope"\n', "unknown variable \\$nope"),
    ('title = "t"\ndataset = "d"\ncolour = "red"\n', "unknown key"),
    ('dataset = "d"\n', "missing key 'title'"),
    ('title = "t"\n', "no dataset"),
    ('title = "t"\ndataset = "d"\n[sweep]\nx = []\n', "non-empty list"),
    ('title = "t"\ndataset = "d"\n[[cases.a]]\ninference = {method = 1}\n', "needs a 'label'"),
])
def test_malformed_scenarios_are_named(tmp_path, body, message):
    path = tmp_path / "bad.toml"
    path.write_text(body)
    with pytest.raises(ScenarioError, match=message):
        load_scenario(path)


def test_shipped_scenario_files_parse():
    for path in sorted((REPO / "scenarios").glob("*.toml")):
        s = load_scenario(path)
        if s.kind == "sweep":
            assert expand(s, resolve=lambda name: name), path


# ---- cache keys ---------------------------------------------------------------------------

def _key(path: Path) -> str:
    s = load_scenario(path)
    p = expand(s)[2]  # second sweep value, replicate 0
    return point_key(key_material(p, dict(sorted(p.settings.items()))))


def test_cache_key_tracks_every_dependency_and_nothing_else(tmp_path, small_dir, monkeypatch):
    base = basic(tmp_path, small_dir)
    k0 = _key(base)
    text = base.read_text()
    # not dependencies: title, plot options, outputs, names of the axes' labels
    cosmetic = text.replace('title = "basic"', 'title = "other"').replace('y = ["f_e"]', 'y = ["theta_e_deg"]')
    assert _key(write_scenario(tmp_path, "basic", cosmetic)) == k0
    # dependencies: perturbation parameters, seed, replicates' draws, inference settings
    for old, new in [("x = [0.5, 1.0, 2.0]", "x = [0.5, 1.5, 2.0]"), ("seed = 7", "seed = 8"),
                     ("sleep_s = 0.0", "sleep_s = 0.01")]:
        assert _key(write_scenario(tmp_path, "basic", text.replace(old, new))) != k0, old
    write_scenario(tmp_path, "basic", text)
    # the dataset's content
    other = tmp_path / "copy"
    import shutil
    shutil.copytree(small_dir / "small", other)
    assert _key(write_scenario(tmp_path, "basic", text.replace(str(small_dir / "small"), str(other)))) == k0
    meta = json.loads((other / "dataset.json").read_text())
    meta["materials"]["youngs_modulus_pa"] = 2e9
    (other / "dataset.json").write_text(json.dumps(meta))
    assert _key(write_scenario(tmp_path, "basic", text.replace(str(small_dir / "small"), str(other)))) != k0
    # the settings and the evaluator's code
    s = load_scenario(base)
    p = expand(s)[1]
    assert point_key(key_material(p, {"solver": "clarabel"})) != point_key(
        key_material(p, {"solver": "osqp"}))
    monkeypatch.setattr(cache_mod, "_evaluator_hash", lambda evaluator: "changed")
    assert _key(base) != k0


def test_deterministic_chain_ignores_seed_and_replicate(tmp_path, small_dir):
    text = basic(tmp_path, small_dir).read_text().replace('step = "stress_noise"\nscale = "$x"',
                                                          'step = "stiffness_factor"\nu_f = "$x"')
    s = load_scenario(write_scenario(tmp_path, "det", text))
    points = expand(s)
    keys = {point_key(key_material(p, p.settings)) for p in points if p.labels["x"] == 1.0}
    assert len(keys) == 1  # both replicates share one entry


# ---- running -------------------------------------------------------------------------------

def test_second_run_is_served_from_cache(tmp_path, small_dir, monkeypatch):
    log = tmp_path / "calls.log"
    monkeypatch.setenv("HARNESS_TEST_LOG", str(log))
    s = load_scenario(basic(tmp_path, small_dir))
    cache = PointCache(tmp_path / "cache")
    first = run_scenarios([s], tmp_path / "results", cache, executor="serial")
    assert first.summary.n_computed == 6 and len(log.read_text().splitlines()) == 6
    t0 = time.perf_counter()
    second = run_scenarios([s], tmp_path / "results", cache, executor="serial")
    assert second.summary.n_computed == 0 and second.summary.n_cached == 6
    assert len(log.read_text().splitlines()) == 6
    assert time.perf_counter() - t0 < 5
    folder = tmp_path / "results" / "basic"
    tidy = pd.read_csv(folder / "tidy.csv")
    assert len(tidy) == 6 and {"x", "replicate", "f_e", "dataset", "chain", "status"} <= set(tidy.columns)
    agg = pd.read_csv(folder / "aggregate.csv")
    assert len(agg) == 3 and (agg["n_replicates"] == 2).all() and {"f_e_mean", "f_e_sd"} <= set(agg.columns)
    for name in ("aggregate.md", "figure.png", "figure.pdf", "provenance.json", "checks.json"):
        assert (folder / name).is_file(), name
    prov = json.loads((folder / "provenance.json").read_text())
    assert prov["seeds"]["seed"] == 7 and "git_commit" in prov and prov["config"]["title"] == "basic"


def test_a_failing_point_does_not_stop_the_sweep(tmp_path, small_dir):
    s = load_scenario(basic(tmp_path, small_dir, fail_at=1.0))
    cache = PointCache(tmp_path / "cache")
    regen = run_scenarios([s], tmp_path / "results", cache, executor="process", jobs=2)
    failures = regen.summary.failures
    assert len(failures) == 2 and all("fails on purpose" in f.outcome["error"] for f in failures)
    assert "x=1.0" in failures[0].point.describe()
    tidy = pd.read_csv(tmp_path / "results" / "basic" / "tidy.csv")
    assert tidy["ok"].sum() == 4 and (tidy.loc[~tidy["ok"], "x"] == 1.0).all()
    assert len(list((tmp_path / "cache").rglob("*.json"))) == 4  # failures are not cached
    code = subprocess.run([sys.executable, "-m", "harness.cli.main", "run", str(s.path), "--cache-dir",
                           str(tmp_path / "cache"), "--results-dir", str(tmp_path / "r2"), "--no-progress",
                           "--executor", "serial"], cwd=REPO, capture_output=True, text=True)
    assert code.returncode == 3 and "this point fails on purpose" in code.stderr and "x=1.0" in code.stderr


def test_killed_run_loses_no_finished_point(tmp_path, small_dir):
    path = basic(tmp_path, small_dir, replicates=4, xs="[0.5, 1.0, 1.5, 2.0]", sleep=0.25)  # 16 points
    cache = tmp_path / "cache"
    env = {**os.environ, "HARNESS_TEST_LOG": str(tmp_path / "first.log")}
    cmd = [sys.executable, "-m", "harness.cli.main", "run", str(path), "--cache-dir", str(cache), "--results-dir",
           str(tmp_path / "results"), "--jobs", "2", "--no-progress"]
    proc = subprocess.Popen(cmd, cwd=REPO, env=env, start_new_session=True, stdout=subprocess.DEVNULL,
                            stderr=subprocess.DEVNULL)
    deadline = time.time() + 60
    while len(list(cache.rglob("*.json"))) < 4 and time.time() < deadline:
        time.sleep(0.05)
    os.killpg(proc.pid, signal.SIGKILL)  # the runner and its workers
    proc.wait()
    finished = {p.stem for p in cache.rglob("*.json")}
    assert 4 <= len(finished) < 16
    for p in cache.rglob("*.json"):
        assert json.loads(p.read_text())["ok"]  # every entry complete
    env["HARNESS_TEST_LOG"] = str(tmp_path / "second.log")
    out = subprocess.run(cmd, cwd=REPO, env=env, capture_output=True, text=True)
    assert out.returncode == 0, out.stderr
    assert f"{len(finished)} point(s) from cache, {16 - len(finished)} to compute" in out.stderr
    assert len((tmp_path / "second.log").read_text().splitlines()) == 16 - len(finished)
    assert len(list(cache.rglob("*.json"))) == 16
    assert len(pd.read_csv(tmp_path / "results" / "basic" / "tidy.csv")) == 16


def test_dask_executor(tmp_path, small_dir):
    pytest.importorskip("dask.distributed")
    s = load_scenario(basic(tmp_path, small_dir, replicates=1))
    regen = run_scenarios([s], tmp_path / "results", PointCache(tmp_path / "cache"), executor="dask", jobs=2)
    assert regen.summary.n_computed == 3 and not regen.summary.failures


# ---- compare and report ----------------------------------------------------------------------

def test_compare_flags_drift_beyond_spread(tmp_path, small_dir):
    s = load_scenario(basic(tmp_path, small_dir))
    run_scenarios([s], tmp_path / "base", PointCache(tmp_path / "cache"), executor="serial")
    run_scenarios([s], tmp_path / "fresh", PointCache(tmp_path / "cache"), executor="serial")
    unchanged = compare_results(tmp_path / "base", tmp_path / "fresh", ["basic"])
    assert unchanged.moves == [] and unchanged.missing == []
    agg_path = tmp_path / "fresh" / "basic" / "aggregate.csv"
    agg = pd.read_csv(agg_path)
    agg.loc[1, "f_e_mean"] += 5 * agg.loc[1, "f_e_sd"] + 1e-6
    agg.drop(index=2).to_csv(agg_path, index=False)
    cmp = compare_results(tmp_path / "base", tmp_path / "fresh", ["basic"])
    assert [(m.metric, m.verdict) for m in cmp.moves] == [("f_e", "worse")] and "x=1.0" in cmp.moves[0].cell
    assert len(cmp.missing) == 1 and "x=2.0" in cmp.missing[0]
    out = subprocess.run([sys.executable, "-m", "harness.cli.main", "compare", "--baseline", str(tmp_path / "base"),
                          "--fresh", str(tmp_path / "fresh")], cwd=REPO, capture_output=True, text=True)
    assert out.returncode == 1 and "worse   basic [x=1.0" in out.stdout


def test_report_lists_scenarios_in_order(tmp_path, small_dir):
    a = load_scenario(basic(tmp_path, small_dir, name="a"))
    text = (tmp_path / "a.toml").read_text().replace('title = "basic"', 'title = "first"\norder = 1')
    write_scenario(tmp_path, "b", text)
    run_scenarios([a, load_scenario(tmp_path / "b.toml")], tmp_path / "results", PointCache(tmp_path / "c"),
                  executor="serial")
    report = write_report(tmp_path / "results", tmp_path, tmp_path / "results" / "README.md").read_text()
    assert report.index("## first") < report.index("## basic")
    assert "mean ± sd" in report and "![" in report and "Points: 6" in report
    # where the time goes: each scenario's points and summed compute time, as in its tidy.csv
    assert "## Where the time goes" in report
    for name in ("a", "b"):
        tidy = pd.read_csv(tmp_path / "results" / name / "tidy.csv")
        assert f"| {name} | {len(tidy)} | {tidy['elapsed_s'].sum():.0f} |" in report


# ---- the default evaluator on the real 80-particle packing ---------------------------------

def test_default_evaluator_recovers_exact_forces_invariantly(tmp_path, small_dir):
    path = write_scenario(tmp_path, "exact", f"""
        title = "exact data, method 3"
        dataset = "{small_dir}/small"
        [inference]
        method = 3
        [[cases.error]]
        label = "exact"
        chain = []
        [[cases.error]]
        label = "unit"
        chain = [{{step = "unit_change", metres_per_unit = 1e-6}}]
        [[cases.error]]
        label = "origin"
        chain = [{{step = "origin_shift"}}]
        [[cases.error]]
        label = "noise"
        chain = [{{step = "stress_noise", scale = 1.0}}]
        [outputs]
        plot = "pdf"
        contact_arrays = true
        hue = "error"
        y = ["f_se_norm"]
        gaussian = true
        """)
    s = load_scenario(path)
    regen = run_scenarios([s], tmp_path / "results", PointCache(tmp_path / "cache"), executor="serial")
    assert not regen.summary.failures
    agg = pd.read_csv(tmp_path / "results" / "exact" / "aggregate.csv").set_index("error")
    for case in ("exact", "unit", "origin"):
        assert agg.loc[case, "f_e_mean"] < 1e-5 and agg.loc[case, "sigma_e_33_mean"] < 1e-5, case
        assert agg.loc[case, "theta_e_deg_mean"] < 1e-2, case
    assert agg.loc["noise", "f_e_mean"] > 1e-3 and agg.loc["noise", "A_mean"] > 0
    tidy = pd.read_csv(tmp_path / "results" / "exact" / "tidy.csv")
    assert set(tidy["status"]) == {"optimal"} and (tidy["inference_method"] == 3).all()
    prov = json.loads((tmp_path / "results" / "exact" / "provenance.json").read_text())
    assert "f_se_norm_gaussian_sd" in prov["extras"]


def test_cells_whose_dataset_is_missing_are_left_out_and_reported(tmp_path, small_dir):
    path = write_scenario(tmp_path, "partial", f"""
        title = "t"
        dataset = "{small_dir}/${{name}}"
        evaluator = "{FAKE}"
        [[chain]]
        step = "stress_noise"
        scale = 1.0
        [sweep]
        name = ["small", "not_built"]
        [outputs]
        plot = "curve"
        x = "name"
        y = ["f_e"]
        """)
    s = load_scenario(path)
    with pytest.raises(UserError, match="not_built"):
        expand(s)
    missing = {}
    assert [p.labels["name"] for p in expand(s, missing=missing)] == ["small"]
    assert list(missing) == [f"{small_dir}/not_built"]
    regen = run_scenarios([s], tmp_path / "results", PointCache(tmp_path / "cache"), executor="serial")
    assert regen.written == ["partial"] and "partial" in regen.missing_cells
    prov = json.loads((tmp_path / "results" / "partial" / "provenance.json").read_text())
    assert prov["run"]["missing_cells"]["partial"] == missing


def test_a_check_with_nothing_to_compare_is_not_tested():
    from types import SimpleNamespace

    from harness.report.outputs import evaluate_checks

    flat = {"metric": "f_e", "vs": "packing", "trend": "flat", "ref": "591 spheres"}
    rising = {"metric": "f_e", "vs": "P", "trend": "increasing"}
    only_ref = pd.DataFrame({"packing": ["591 spheres"], "P": [0.1], "f_e_mean": [0.25]})
    checks = evaluate_checks(only_ref, SimpleNamespace(expect=[flat, rising]))
    assert [c["holds"] for c in checks] == [None, None]
    both = pd.DataFrame({"packing": ["591 spheres", "2500 spheres"], "P": [0.1, 0.5], "f_e_mean": [0.25, 0.4]})
    assert [c["holds"] for c in evaluate_checks(both, SimpleNamespace(expect=[flat, rising]))] == [False, True]


def test_an_evaluator_that_infers_has_its_back_end_and_problem_code_in_the_key():
    """The readings evaluator picks its back-end by name at run time: the key must still
    change with that back-end's code and with the problem builder it calls."""
    from harness.evaluators.paper_readings import evaluate_reading
    from harness.registry import SOLVERS, _closure_sources
    from harness.sweep.cache import code_material
    import dataclasses

    s = load_scenario(Path(__file__).parents[1] / "scenarios" / "study_table09_readings.toml")
    p = expand(s, resolve=lambda name: name)[0]
    assert p.evaluator == "harness.evaluators.paper_readings:evaluate_reading"
    code = code_material(p, dict(sorted(p.settings.items())))
    assert code["solver"] == SOLVERS.get(p.settings.get("solver", "auto")).code_hash
    clarabel = dict(p.settings, solver="clarabel")
    other = code_material(dataclasses.replace(p, settings=clarabel), clarabel)
    assert other["solver"] != code["solver"]
    sources = "".join(_closure_sources(evaluate_reading))
    assert "def build_problem(" in sources and "def infer(" in sources


def test_provenance_calls_a_checkout_dirty_for_code_changes_not_for_rewritten_results(tmp_path, monkeypatch):
    import subprocess

    from harness import provenance

    def git(*args):
        subprocess.run(["git", *args], cwd=tmp_path, check=True, capture_output=True)
    git("init", "-q")
    (tmp_path / "results").mkdir()
    (tmp_path / "results" / "table.csv").write_text("a\n")
    (tmp_path / "code.py").write_text("x = 1\n")
    (tmp_path / "docs").mkdir()
    (tmp_path / "docs" / "measured_data.md").write_text("made at git 1\n")
    git("add", ".")
    git("-c", "user.name=t", "-c", "user.email=t@t", "commit", "-q", "-m", "init")
    monkeypatch.setattr(provenance, "REPO", tmp_path)
    commit = provenance.git_commit.__wrapped__
    assert not commit().endswith("+dirty")
    (tmp_path / "results" / "table.csv").write_text("b\n")  # what a regeneration does
    assert not commit().endswith("+dirty")
    (tmp_path / "docs" / "measured_data.md").write_text("made at git 2\n")  # what measured-validate does
    assert not commit().endswith("+dirty")
    (tmp_path / "code.py").write_text("x = 2\n")
    assert commit().endswith("+dirty")
