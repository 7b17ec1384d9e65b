"""One source of metric facts (issue 22, item 5): direction, percent, floor and exact level live
in the metrics registry, and `harness bench --baseline` and `harness compare` judge a move alike."""

from __future__ import annotations

import re
import textwrap

import numpy as np
import pytest

from harness.cli.main import main
from harness.inference.metrics import metric_facts, metric_names
from harness.registry import DIRECTIONS, METRICS, RegistrationError
from harness.report.compare import direction
from harness.report.outputs import percent


#: bench --baseline: "WORSE  method3(tol=0.001) / exact / f_e: 1.2e-10 -> 1.8e-05 (...)"
BENCH_MOVE = re.compile(r"^(WORSE|better|changed)\s+\S+ / (\S+) / (\S+): (\S+) -> (\S+) ", re.M)
#: compare: "worse   facts [scale=0.0, dataset=small] f_e: 1.2e-10 -> 1.8e-05 (...)"
COMPARE_MOVE = re.compile(r"^\s+(worse|better|changed)\s+\S+ \[scale=(\S+), [^]]*\] (\S+): (\S+) -> (\S+) ", re.M)


def test_every_metric_declares_its_facts_and_the_report_reads_them():
    for name in metric_names():
        facts = metric_facts(name)
        assert facts.direction in DIRECTIONS and facts.floor >= 0 and direction(name) == facts.direction
        assert percent(name) == facts.percent and facts.scale == (100.0 if facts.percent else 1.0)
    assert metric_facts("zeroed_fraction_strong2").direction == "none"  # a loose solve lowers it: not better
    assert metric_facts("f_se").direction == "zero" and metric_facts("theta_e_deg").unit == "deg"
    assert metric_facts("f_e_strong2").exact == metric_facts("f_e").exact and metric_facts("n_contacts").exact is None


def test_the_exact_level_and_the_verdict():
    fe = metric_facts("f_e")
    assert fe.leaves_exact(6.7e-12, 2.1e-7) and fe.leaves_exact(2.1e-7, 6.7e-12)
    assert not fe.leaves_exact(1e-11, 1e-9)  # both exact
    assert not fe.leaves_exact(0.9 * fe.exact, 1.1 * fe.exact)  # across the level by rounding, not by orders
    assert not fe.leaves_exact(1e-12, np.nan) and not metric_facts("zeroed_fraction").leaves_exact(0.0, 0.5)
    assert fe.verdict(0.1, 0.2) == "worse" and fe.verdict(0.2, 0.1) == "better" and fe.verdict(0.1, np.nan) == "worse"
    assert metric_facts("zeroed_fraction").verdict(0.0325, 0.0) == "changed"
    assert metric_facts("f_se").verdict(-0.1, 0.05) == "better"


@pytest.mark.parametrize("caps, message", [
    ({"lower_is_better": False}, "replaced by direction="),
    ({"direction": "down"}, "direction='down'; choose from lower, higher, zero, none"),
    ({"floor": -1.0}, "floor=-1.0 must be a number >= 0"),
    ({"exact": 0}, "exact=0 must be None or a number > 0"),
    ({"percent": "yes"}, "percent='yes' must be True or False"),
])
def test_a_metric_with_wrong_facts_is_refused_by_name(caps, message):
    with pytest.raises(RegistrationError, match=rf"metric 'bad_facts_test' .*{re.escape(message)}"):
        METRICS.register("bad_facts_test", lambda ev: 0.0, unit="1", label="x", **caps)
    assert "bad_facts_test" not in METRICS


def _bench(root, suite, out, *args):
    return main(["bench", "--suite", str(suite), "--executor", "serial", "--no-progress", "--cache-dir",
                 str(root / "cache"), "--out", str(root / out), *args])


def test_bench_and_compare_judge_a_looser_tolerance_alike(tmp_path, capsys, small_folder):
    """tol = 1e-3 lifts the exact cell off its exact level (under the floor) and stops the noisy solve
    short of the cone apex (fewer zeroed contacts: changed, not better); both tools say so."""
    folder = small_folder
    suite = tmp_path / "suite.toml"
    suite.write_text(textwrap.dedent(f"""
        title = "facts"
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
        """))
    assert _bench(tmp_path, suite, "o1", "--method", "method3", "--save-baseline", str(tmp_path / "base.json")) == 0
    code = _bench(tmp_path, suite, "o2", "--method", "method3(tol=1e-3)", "--baseline", str(tmp_path / "base.json"))
    bench_err = capsys.readouterr().err
    assert code == 1, bench_err
    bench = {(err, m): (v, float(b), float(f)) for v, err, m, b, f in BENCH_MOVE.findall(bench_err)}

    scenarios = tmp_path / "scenarios"
    scenarios.mkdir()
    (scenarios / "facts.toml").write_text(textwrap.dedent(f"""
        title = "facts"
        dataset = "{folder}"
        seed = 3
        replicates = 3
        [inference]
        method = 3
        [[chain]]
        step = "stress_noise"
        scale = "$scale"
        [sweep]
        scale = [0.0, 1.0]
        """))
    opts = ["--scenarios-dir", str(scenarios), "--executor", "serial", "-j", "1", "--no-progress",
            "--cache-dir", str(tmp_path / "cache")]
    assert main(["run", "facts", "--results-dir", str(tmp_path / "results"), *opts]) == 0
    capsys.readouterr()
    code = main(["compare", "--baseline", str(tmp_path / "results"), *opts, "--set", "inference.tol=1e-3",
                 "--no-timing", "--top", "0"])
    compare_out = capsys.readouterr().out
    assert code == 1, compare_out
    compare = {({"0.0": "exact", "1.0": "N"}[s], m): (v, float(b), float(f))
               for v, s, m, b, f in COMPARE_MOVE.findall(compare_out)}

    for tool, moves in (("bench", bench), ("compare", compare)):
        assert moves[("exact", "f_e")][0].lower() == "worse", (tool, moves)  # left the exact level
        assert moves[("exact", "f_e")][2] < metric_facts("f_e").floor  # ... while under the floor
        assert moves[("N", "zeroed_fraction")][0] == "changed", (tool, moves)
        for (_, m), (verdict, b, f) in moves.items():
            if m != "failed":
                assert verdict.lower() == metric_facts(m).verdict(b, f), (tool, m, verdict, b, f)
    shared = set(bench) & set(compare)
    assert len(shared) >= 2 and all(bench[k][0].lower() == compare[k][0] for k in shared), (bench, compare)


def test_infer_prints_theta_e(capsys, small_folder):
    folder = small_folder
    assert main(["infer", str(folder), "--stress-noise", "1"]) == 0
    out = capsys.readouterr().out
    theta = re.search(r"^theta_e_deg: (\S+)$", out, re.M)
    assert theta and 0 < float(theta.group(1)) < 90, out
    assert re.search(r"^zeroed_fraction: \S+$", out, re.M), out
