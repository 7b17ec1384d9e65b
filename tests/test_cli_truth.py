"""Every command tells the truth and fails safely (issue 14): what a command prints can be opened,
mistyped names are errors with close matches, files carry what a reader needs, help is complete."""

from __future__ import annotations

import argparse
import ast
import json
from pathlib import Path

import numpy as np
import pandas as pd
import pytest

from harness.cli.main import build_parser, main
from harness.cli.dataset import shipped_datasets
from harness.io.readers import resolve_dataset
from harness.dem import runner
from harness.dem.batch import build_datasets
from harness.dem.config import DemConfig
from harness.errors import UserError
from harness.report.labels import require_label, value_text
from harness.sweep.spec import find_scenarios

from .datafiles import SMALL_CONFIG, SMALL_RUN

REPO = Path(__file__).resolve().parents[1]


@pytest.fixture(scope="module")
def small(tmp_path_factory) -> Path:
    """The 80-sphere LIGGGHTS stage assembled by the runner, saved where `harness dem run` keeps a stage."""
    with pytest.MonkeyPatch.context() as mp:
        mp.setattr(runner, "liggghts_version", lambda: "test")
        (ds,), _, (reason,) = runner.assemble_run(SMALL_RUN, DemConfig(**SMALL_CONFIG))
    assert reason is None
    return ds.save(tmp_path_factory.mktemp("small") / "stage0")


def _options_without_help(parser: argparse.ArgumentParser, path: str):
    for action in parser._actions:
        if isinstance(action, argparse._SubParsersAction):
            for name, sub in action.choices.items():
                yield from _options_without_help(sub, f"{path} {name}")
        elif not action.help and "-h" not in action.option_strings:
            yield f"{path} {'/'.join(action.option_strings) or action.dest}"


def test_every_option_of_every_command_has_help_text():
    assert list(_options_without_help(build_parser(), "harness")) == []


def test_dataset_build_with_a_name_that_matches_no_run_is_an_error():
    with pytest.raises(UserError, match=r"--only 'uniaxial_E1GPa_P0.1MP_x'.*did you mean uniaxial_E1GPa_P0.1MPa"):
        build_datasets(REPO / "datasets", only="uniaxial_E1GPa_P0.1MP_x")
    assert main(["dataset", "build", "--only", "nosuchrun"]) == 2


def test_dataset_list_sorts_numerically_and_says_nothing_was_left_out(capsys):
    rows = shipped_datasets()
    grid = [(r["youngs_modulus_pa"], r["pressure_pa"]) for r in rows
            if r["geometry"] == "uniaxial" and r["n_particles"] == 591 and r["size_ratio"] == 1.0]
    assert len(grid) > 1 and grid == sorted(grid)  # E1 < E10 < E100 < E500, not as text
    assert main(["dataset", "list"]) == 0
    out = capsys.readouterr().out
    if not (REPO / "datasets" / "LEFT_OUT.json").exists():
        assert "left out: none (no LEFT_OUT.json" in out


def test_infer_out_names_contacts_and_walls_and_says_where(small, tmp_path, capsys):
    out = tmp_path / "forces.csv"
    assert main(["infer", str(small), "--out", str(out), "--json"]) == 0
    captured = capsys.readouterr()
    report = json.loads(captured.out)
    assert f"to {out.resolve()}" in captured.err and report["forces_csv"] == str(out.resolve())
    assert report["settings"]["lam"] == 1.0  # the default actually used, not null
    table = pd.read_csv(out, keep_default_na=False)
    assert list(table.columns) == ["contact", "p", "q", "wall", "fx", "fy", "fz"]
    contacts = pd.read_parquet(small / "contacts.parquet")
    assert (table["contact"] == np.arange(len(contacts))).all()
    walls = table["q"] == -1
    assert walls.any() and (table.loc[walls, "wall"] == contacts.loc[walls, "wall"]).all()
    assert (table.loc[walls, "wall"] != "").all() and (table.loc[~walls, "wall"] == "").all()
    assert main(["infer", str(small), "--method", "1", "--lambda", "2"]) == 2


def test_what_dem_run_prints_is_what_dataset_info_opens(small, tmp_path, monkeypatch, capsys):
    """A cached run (no LIGGGHTS needed): the printed stage folder opens, named as dataset build names it."""
    monkeypatch.setattr(runner, "liggghts_version", lambda: "test")
    cfg = DemConfig(**SMALL_CONFIG)
    folder = tmp_path / "runs" / runner.run_key(cfg)
    folder.mkdir(parents=True)
    import shutil
    shutil.copytree(small, folder / "stage0")
    (folder / "result.json").write_text(json.dumps({"attempts": [], "accepted_stages": [0], "missing_stages": {}}))
    assert main(["dem", "run", "--geometry", "uniaxial", "--n-particles", "80", "--box-edge", "0.006",
                 "--pressure", "1e5", "--cache", str(tmp_path / "runs")]) == 0
    printed = [ln.split(": ", 1)[1] for ln in capsys.readouterr().out.splitlines() if "Pa: " in ln]
    assert printed == [str(folder / "stage0")]
    assert main(["dataset", "info", printed[0], "--json"]) == 0
    info = json.loads(capsys.readouterr().out)
    assert info["name"] == "uniaxial_E1GPa_P0.1MPa"
    with pytest.raises(UserError, match=r"is a DEM run folder; its datasets are .*stage0"):
        resolve_dataset(str(folder))


def test_dem_progress_bar_counts_dumped_stages(tmp_path, monkeypatch):
    """The stage bar moves when a stage is dumped (it stayed at 0/1 for a one-stage run)."""
    script = tmp_path / "fake_liggghts.py"
    script.write_text("for k in range(2):\n    print(f'HARNESS STAGE {k} START 1e5')\n"
                      "    print(f'HARNESS STAGE {k} DUMPED ke=0 ferr=0')\n")
    import sys
    monkeypatch.setattr(runner, "liggghts_version", lambda: "test")
    monkeypatch.setattr(runner, "_command", lambda n: [sys.executable, str(script)])
    seen = []
    runner._run_liggghts(tmp_path, DemConfig(pressures_pa=(1e5, 2e5)), n_procs=1, timeout_s=60,
                         progress=lambda done, total, note: seen.append((done, total)))
    assert seen == [(0, 2), (1, 2), (1, 2), (2, 2)]


def test_plotted_metrics_have_labels_and_legends_have_units():
    for s in find_scenarios(REPO / "scenarios"):
        o = s.outputs
        for name in [*o.get("y", []), *([o["x"]] if "x" in o and "x_label" not in o else [])]:
            if name not in s.axes:
                require_label(name)  # KeyError names the metric without a label
    assert value_text("pressure_pa", 1e5) == "P = 0.1 MPa" and value_text("youngs_modulus_pa", 1e9) == "E = 1 GPa"
    assert require_label("theta_e_strong2_deg").endswith("(deg)")


def test_four_panels_fill_a_two_by_two_grid():
    from harness.report.scenario_plots import _panels

    fig, axes = _panels(4)
    assert len(axes) == 4 and len(fig.axes) == 4 and all(ax.get_visible() for ax in fig.axes)


def test_figures_do_not_import_the_scenario_outputs():
    """No import cycle: scenarios.outputs imports the figures, never the reverse."""
    for path in (REPO / "harness" / "figures").glob("*.py"):
        for node in ast.walk(ast.parse(path.read_text())):
            if isinstance(node, ast.ImportFrom):
                assert "scenarios.outputs" not in (node.module or ""), path
