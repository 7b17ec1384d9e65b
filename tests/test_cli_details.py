"""Small things a first hour trips over (issue 23, part 5): progress bars, the parameters in
`harness methods --all`, bench labels and ticks, the default solver in results/README.md."""

from __future__ import annotations

import io

import numpy as np
import pytest

from harness.cli.main import main


class _Stop(Exception):
    pass


@pytest.mark.parametrize("argv, tty, progress", [([], True, True), (["--no-progress"], True, False),
                                                  ([], False, False), (["--json"], True, False)])
def test_dem_run_progress_only_into_a_terminal(monkeypatch, argv, tty, progress):
    from harness.dem import runner

    seen = {}

    def fake_run_dem(cfg, **kw):
        seen.update(kw)
        raise _Stop

    class Stderr(io.StringIO):
        def isatty(self):
            return tty

    monkeypatch.setattr(runner, "run_dem", fake_run_dem)
    monkeypatch.setattr("sys.stderr", Stderr())
    with pytest.raises(_Stop):
        main(["dem", "run", "--pressure", "1e5", *argv])
    assert seen["progress"].enabled is progress


def test_methods_all_shows_parameters(capsys):
    assert main(["methods", "--all"]) == 0
    lines = capsys.readouterr().out.splitlines()
    at = next(i for i, line in enumerate(lines) if line.split()[:1] == ["stress_noise"])
    assert lines[at + 1].split() == ["parameters:", "scale*", "in", "[0,", "inf]", "(draws", "random", "numbers;",
                                     "*", "required)"]
    at = next(i for i, line in enumerate(lines) if line.split()[:1] == ["f_e"])
    assert lines[at + 1].split() == ["unit", "1,", "better:", "lower"]


def test_file_method_label_drops_its_folders(tmp_path):
    from harness.bench.suite import parse_method

    spec = parse_method(f"{tmp_path}/sub/nnls.py:nnls(lam=2)")
    assert spec.label == "nnls.py:nnls(lam=2)" and spec.name == f"{tmp_path}/sub/nnls.py:nnls"
    assert spec.settings == {"lam": 2}
    assert parse_method("method3(lam=10)").label == "method3(lam=10)"


def test_two_methods_with_one_label_are_refused(tmp_path, capsys):
    for d in ("a", "b"):
        (tmp_path / d).mkdir()
        (tmp_path / d / "m.py").write_text("def f(measured, settings):\n    raise RuntimeError\n")
    code = main(["bench", "--method", f"{tmp_path}/a/m.py:f", "--method", f"{tmp_path}/b/m.py:f",
                 "--out", str(tmp_path / "out")])
    assert code == 2 and "two methods are labelled m.py:f" in capsys.readouterr().err


@pytest.mark.parametrize("ratios", [[0.9, 1.3], [0.7, 1.0], [0.2, 3.0], [1e-3, 40.0], [1.0], [5e-5, 1e4]])
def test_error_vs_time_tick_labels_do_not_overlap(ratios):
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from harness.bench.scorecard import _log_ticks

    fig, ax = plt.subplots(figsize=(5, 3.5))
    ax.scatter(ratios, np.ones(len(ratios)))
    _log_ticks(ax, ratios)
    fig.tight_layout()
    fig.canvas.draw()
    lo, hi = ax.get_xlim()
    labels = [t for t in ax.get_xticklabels() if t.get_text() and lo <= t.get_position()[0] <= hi]
    assert len(labels) >= 2
    boxes = sorted((t.get_window_extent().x0, t.get_window_extent().x1) for t in labels)
    assert all(a[1] < b[0] for a, b in zip(boxes, boxes[1:])), [t.get_text() for t in labels]
    assert not [t for t in ax.get_xminorticklabels() if t.get_text()]
    plt.close(fig)


def test_results_readme_names_the_default_solver():
    from harness.report.readme import _settings
    from harness.paths import DEFAULT_SCENARIOS
    from harness.sweep.spec import find_scenarios

    line = next(x for x in _settings(find_scenarios(DEFAULT_SCENARIOS)[0]) if x.startswith("- inference:"))
    assert "solver auto: the structured interior point ipm where it applies, Clarabel otherwise" in line
    assert "cone, Clarabel)" not in line


def test_each_command_declares_only_its_module_and_the_names_match():
    """main.COMMANDS names the commands of each module (a command declares only its module's
    parsers); the help without a command lists every one."""
    import argparse
    import importlib

    from harness.cli.main import COMMANDS, build_parser

    for module, names in COMMANDS.items():
        sub = argparse.ArgumentParser().add_subparsers()
        importlib.import_module(module).register(sub)
        assert tuple(sub.choices) == names, module
    every = [n for names in COMMANDS.values() for n in names]
    assert list(build_parser("infer")._subparsers._group_actions[0].choices) == ["infer"]
    assert list(build_parser()._subparsers._group_actions[0].choices) == every
    assert list(build_parser("no-such-command")._subparsers._group_actions[0].choices) == every


def test_no_command_shows_every_command(capsys):
    assert main(["-v"]) == 2
    out = capsys.readouterr().out
    assert "infer" in out and "regenerate" in out and "force-networks" in out
