"""Result folders made outside `harness regenerate` (harness.provenance.RESULT_FOLDERS): the
code hash that marks them fresh or stale, and the check that each is fresh."""

from __future__ import annotations

import json
import os
import time
from pathlib import Path

import pytest

from harness.cli.regenerate import left_out_lines
from harness.paths import DEFAULT_RESULTS, REPO
from harness.provenance import (RESULT_FOLDERS, Record, ResultFolder, code_hash, folder_files, folder_state,
                                record_entry, write_record)


def _tree(root: Path) -> ResultFolder:
    """A repository in miniature: pkg.a imports pkg.b inside a function, pkg.c is imported by
    nobody, data/ is an input, pkg.solvers.x is named in a string (imported by name)."""
    for rel, text in {
        "pkg/__init__.py": "",
        "pkg/a.py": "def f():\n    from . import b\n    return b.g()\n",
        "pkg/b.py": "from .sub.d import h\n\ndef g():\n    return h()\n",
        "pkg/sub/__init__.py": "",
        "pkg/sub/d.py": "import numpy\n\ndef h():\n    return 1\n",
        "pkg/c.py": "X = 1\n",
        "pkg/solvers/x.py": "Y = 2\n",
        "data/in.txt": "1 2 3\n",
        "data/fit.json": json.dumps({"extras": {"fit": {"a": 1.0}}, "created": "today"}),
    }.items():
        (root / rel).parent.mkdir(parents=True, exist_ok=True)
        (root / rel).write_text(text)
    return ResultFolder("f", (Record("made.json", None, "make f"), Record("p.json", "t.csv", "make t")),
                        ("pkg.a",), ("pkg/solvers/*.py", "data/*.txt", "data/fit.json#extras.fit"), minutes=1)


def test_hash_covers_the_import_closure_and_the_declared_files(tmp_path):
    folder = _tree(tmp_path)
    assert sorted(folder_files(folder, tmp_path)) == [
        "data/fit.json#extras.fit", "data/in.txt", "pkg/__init__.py", "pkg/a.py", "pkg/b.py", "pkg/solvers/x.py",
        "pkg/sub/__init__.py", "pkg/sub/d.py"]
    before = code_hash(folder, tmp_path)
    changed = {}
    for rel, text in (("pkg/sub/d.py", "def h():\n    return 2\n"), ("pkg/solvers/x.py", "Y = 3\n"),
                      ("data/in.txt", "1 2 4\n"), ("data/fit.json", json.dumps({"extras": {"fit": {"a": 2.0}}}))):
        old = (tmp_path / rel).read_text()
        (tmp_path / rel).write_text(text)
        changed[rel] = code_hash(folder, tmp_path)
        (tmp_path / rel).write_text(old)
    assert all(h != before for h in changed.values()), changed
    assert code_hash(folder, tmp_path) == before


def test_hash_ignores_what_a_checkout_makes_by_itself(tmp_path):
    folder = _tree(tmp_path)
    before = code_hash(folder, tmp_path)
    (tmp_path / "pkg" / "c.py").write_text("X = 2\n")  # imported by nobody
    (tmp_path / "pkg" / "solvers" / "__pycache__").mkdir()
    (tmp_path / "pkg" / "solvers" / "__pycache__" / "x.cpython-311.pyc").write_bytes(b"\0\1")
    # a fit made again by the same code, its last bits moved (another order of a sum)
    (tmp_path / "data" / "fit.json").write_text(json.dumps({"extras": {"fit": {"a": 1.0 + 3e-14}},
                                                            "created": "now"}))
    os.utime(tmp_path / "pkg" / "a.py", (0, 0))
    crlf = tmp_path / "pkg" / "b.py"
    crlf.write_bytes(crlf.read_bytes().replace(b"\n", b"\r\n"))  # a Windows checkout's line ends
    assert code_hash(folder, tmp_path) == before
    d = tmp_path / "pkg" / "sub" / "d.py"  # comments, docstrings and blank lines
    d.write_text('"""The module."""\nimport numpy  # arrays\n\n\ndef h():\n    """One, σ.\n\n    Units: N."""\n'
                 '    # the answer\n    return 1\n')
    assert code_hash(folder, tmp_path) == before
    d.write_text('"""The module."""\nimport numpy\n\ndef h():\n    """One."""\n    return "# 1"\n')
    assert code_hash(folder, tmp_path) != before  # a string that looks like a comment is code


def test_hash_sees_a_fit_that_moved_beyond_its_optimizer_tolerance(tmp_path):
    folder = _tree(tmp_path)
    before = code_hash(folder, tmp_path)
    (tmp_path / "data" / "fit.json").write_text(json.dumps({"extras": {"fit": {"a": 1.0 + 5e-8}}}))
    assert code_hash(folder, tmp_path) == before  # a nonlinear fit made again by the same code
    (tmp_path / "data" / "fit.json").write_text(json.dumps({"extras": {"fit": {"a": 1.0 + 1e-4}}}))
    assert code_hash(folder, tmp_path) != before


def test_records_are_fresh_only_at_the_current_hash(tmp_path):
    folder = _tree(tmp_path)
    now = code_hash(folder, tmp_path)
    results = tmp_path / "results"
    assert [s.fresh for s in folder_state(folder, results, tmp_path)] == [False, False]
    write_record(results / "f" / "made.json", {"code_hash": now, "seconds": 12.0})
    write_record(results / "f" / "p.json", {"code_hash": "0123456789abcdef", "seconds": 300.0}, output="t.csv")
    write_record(results / "f" / "p.json", {"code_hash": now}, output="other.csv")
    assert record_entry(results / "f" / "p.json", "t.csv")["seconds"] == 300.0  # the other output kept
    states = folder_state(folder, results, tmp_path)
    assert [(s.fresh, s.recorded, s.seconds) for s in states] == [(True, now, 12.0), (False, "0123456789abcdef", 300.0)]
    lines = left_out_lines(results, (folder,), tmp_path)
    assert lines[0].startswith("  results/f/: STALE") and now in lines[0]
    assert "made.json: fresh, 12 s last time; make f" in lines[1]
    assert "p.json (outputs.t.csv): stale: made from 0123456789abcdef, 5 min last time; make t" in lines[2]
    write_record(results / "f" / "p.json", {"code_hash": now, "seconds": 1.0}, output="t.csv")
    assert left_out_lines(results, (folder,), tmp_path)[0].startswith("  results/f/: fresh")


def test_a_benchmark_records_its_output_and_appended_rows_keep_their_hash(tmp_path):
    import pandas as pd

    from tests.benchmarks.scaling import write_provenance

    now, t0 = code_hash("inference_scaling"), time.perf_counter()
    table = tmp_path / "scaling.csv"
    write_provenance(table, now, t0, "tests.benchmarks.scaling", ["--sizes", "600"])
    write_provenance(tmp_path / "bench591.csv", now, t0, "tests.benchmarks.compare", [])
    first = record_entry(tmp_path / "provenance.json", "scaling.csv")
    assert first["code_hash"] == now and first["command"] == "python -m tests.benchmarks.scaling --sizes 600"
    write_provenance(table, now, t0, "tests.benchmarks.scaling", ["--append"], pd.DataFrame({"code_hash": [now] * 2}))
    second = record_entry(tmp_path / "provenance.json", "scaling.csv")
    assert second["code_hash"] == now and second["seconds"] > first["seconds"]
    assert second["command"].endswith("--sizes 600; python -m tests.benchmarks.scaling --append")
    write_provenance(table, now, t0, "tests.benchmarks.scaling", ["--append"],
                     pd.DataFrame({"code_hash": ["0123456789abcdef", now]}))
    mixed = record_entry(tmp_path / "provenance.json", "scaling.csv")
    assert mixed["code_hash"] is None and mixed["code_hashes"] == sorted(["0123456789abcdef", now])
    assert record_entry(tmp_path / "provenance.json", "bench591.csv")["code_hash"] == now


def test_the_declared_folders_cover_the_code_their_commands_run():
    files = {f.name: set(folder_files(f)) for f in RESULT_FOLDERS}
    assert {"harness/measured/validation.py", "harness/measured/workflow.py", "harness/inference/solvers/ipm_.py",
            "harness/mechanics/operators.py", "datasets/uniaxial_E1GPa_P0.1MPa/dataset.json",
            "results/fig17/provenance.json#extras.regression"} <= files["measured_validation"]
    assert {"harness/analysis/dem_protocols.py", "harness/dem/runner.py", "liggghts_inputs/compress.in",
            "harness/inference/api.py"} <= files["dem_protocols"]
    assert {"tests/benchmarks/scaling.py", "tests/benchmarks/setups.py", "tests/synthetic.py",
            "harness/inference/solvers/ipm_.py", "harness/inference/problem.py"} <= files["inference_scaling"]
    # what records how a folder was made is not what its numbers depend on
    assert not any("harness/provenance.py" in f or "__pycache__" in f for fs in files.values() for f in fs)
    assert all((DEFAULT_RESULTS / f.name).is_dir() for f in RESULT_FOLDERS)


#: folders known to be stale, with why they were not remade: a strict expected failure, so the
#: suite says so on every run and turns red once the folder is fresh and the entry stays
KNOWN_STALE: dict[str, str] = {}


@pytest.mark.results_fresh
@pytest.mark.parametrize("folder", [pytest.param(f, id=f.name, marks=pytest.mark.xfail(
    strict=True, reason=KNOWN_STALE[f.name])) if f.name in KNOWN_STALE else pytest.param(f, id=f.name)
    for f in RESULT_FOLDERS])
def test_result_folder_is_fresh(folder):
    stale = [f"{s.what}: recorded {s.recorded or 'no code hash'}, current {s.current}; remake with: "
             f"{s.record.command}" for s in folder_state(folder, DEFAULT_RESULTS, REPO) if not s.fresh]
    assert not stale, f"results/{folder.name}/ is stale:\n" + "\n".join(stale)
