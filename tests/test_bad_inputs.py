"""Bad inputs, as a reliability engineer tries them (issue 24): every key of every file format
(scenario, bench suite, measured.toml, dataset tables, command-line flags) with a wrong type, a
wrong sign, NaN, inf or an empty value. Each must end in a clear error naming the file and key,
a documented warning, or correct behaviour: never a traceback, a hang or a silent wrong number.
Validation-only paths on the 80-sphere dataset, so the table runs in seconds."""

from __future__ import annotations

import argparse
import json
import math
import re
import shutil
import textwrap
import time
from pathlib import Path

import numpy as np
import pandas as pd
import pytest

from harness.bench.suite import load_suite, parse_method, suite_scenario
from harness.cli.main import build_parser, main
from harness.data.dataset import Dataset, DatasetError
from harness.data.schema import SCHEMA
from harness.errors import UserError
from harness.measured.config import load_config
from harness.report.regenerate import run_scenarios
from harness.sweep import cache as cache_mod
from harness.sweep.cache import PointCache
from harness.sweep.spec import load_scenario

from .test_scenarios import basic

REPO = Path(__file__).resolve().parents[1]
EXAMPLE = REPO / "examples" / "measured_example"

# ---- scenario files ---------------------------------------------------------------------------

SCENARIO = """\
title = "t"
dataset = "{dataset}"
replicates = 2
seed = 1
order = 5
description = "d"
chain = [{{ step = "stress_noise", scale = "$x" }}, {{ step = "missing_stresses", n_p = 0.1 }}]
sweep = {{ x = [0.5, 1.0] }}
cases = {{ m = [{{ label = "a" }}, {{ label = "b", inference = {{ lam = 10 }} }}] }}
outputs = {{ plot = "curve", x = "x", y = ["f_e"] }}
[inference]
method = 3
"""

#: (case id, text replaced in SCENARIO, replacement, a regex the one-line error must match; None: loads)
SCENARIO_CASES = [
    ("title number", 'title = "t"', "title = 1", r"title = 1: must be non-empty text"),
    ("title empty", 'title = "t"', 'title = ""', r"title = '': must be non-empty text"),
    ("seed text", "seed = 1", 'seed = "abc"', r"seed = 'abc': must be an integer >= 0"),
    ("seed negative", "seed = 1", "seed = -1", r"seed = -1: must be an integer >= 0"),
    ("seed fraction", "seed = 1", "seed = 1.5", r"seed = 1.5: must be an integer"),
    ("seed nan", "seed = 1", "seed = nan", r"seed = nan: must be an integer"),
    ("seed bool", "seed = 1", "seed = true", r"seed = True: must be an integer"),
    ("replicates fraction", "replicates = 2", "replicates = 1.5", r"replicates = 1.5: must be an integer in \[1, "),
    ("replicates zero", "replicates = 2", "replicates = 0", r"replicates = 0: must be an integer in \[1, "),
    ("replicates negative", "replicates = 2", "replicates = -3", r"replicates = -3: must be"),
    ("replicates text", "replicates = 2", 'replicates = "abc"', r"replicates = 'abc': must be"),
    ("replicates 1e9 float", "replicates = 2", "replicates = 1e9", r"replicates = 1000000000.0: must be"),
    ("replicates 1e9", "replicates = 2", "replicates = 1000000000", r"replicates = 1000000000: must be an integer "
                                                                     r"in \[1, 10000\]"),
    ("replicates inf", "replicates = 2", "replicates = inf", r"replicates = inf: must be"),
    ("replicates empty", "replicates = 2", 'replicates = ""', r"replicates = '': must be"),
    ("too many points", "x = [0.5, 1.0]", "x = [" + ", ".join(str(k) for k in range(25001)) + "]",
     r"the sweep expands to 100004 points, more than 100000"),
    ("order text", "order = 5", 'order = "abc"', r"order = 'abc': must be a finite number"),
    ("order nan", "order = 5", "order = nan", r"order = nan: must be a finite number"),
    ("order inf", "order = 5", "order = inf", r"order = inf: must be a finite number"),
    ("description number", 'description = "d"', "description = 3", r"description = 3: must be text"),
    ("dataset number", 'dataset = "', 'dataset = 1 # ', r"dataset = 1: must be a dataset name"),
    ("dataset empty", 'dataset = "', 'dataset = "" # ', r"no dataset: set 'dataset' at the top or in every case"),
    ("no such dataset", 'dataset = "', 'dataset = "/nonexistent/', r"dataset: .*nonexistent"),
    ("chain text", 'chain = [', 'chain = "stress_noise" # ', r"chain = 'stress_noise': must be an array"),
    ("chain of numbers", 'chain = [', "chain = [1, 2] # ", r"chain = \[1, 2\]: must be an array of tables"),
    ("chain step missing", '{ step = "missing_stresses", n_p = 0.1 }', "{ n_p = 0.1 }", r"chain = .*must be an array"),
    ("unknown step", 'step = "missing_stresses"', 'step = "missing_stress"', r"missing_stress"),
    ("step param text", "n_p = 0.1", 'n_p = "abc"', r"n_p = 'abc' must be a finite number in \[0, 1\]"),
    ("step param negative", "n_p = 0.1", "n_p = -1.0", r"n_p = -1\.0 is outside \[0, 1\]"),
    ("step param too big", "n_p = 0.1", "n_p = 1.5", r"n_p = 1\.5 is outside \[0, 1\]"),
    ("step param nan", "n_p = 0.1", "n_p = nan", r"n_p = nan must be a finite number"),
    ("step param inf", "n_p = 0.1", "n_p = inf", r"n_p = inf must be a finite number"),
    ("step param bool", "n_p = 0.1", "n_p = true", r"n_p = True must be a finite number"),
    ("step param empty", "n_p = 0.1", 'n_p = ""', r"n_p = '' must be a finite number"),
    ("step unknown param", "n_p = 0.1", "n_p = 0.1, np = 1", r"unknown parameter\(s\) np"),
    ("sweep text", "sweep = {", 'sweep = "abc" # ', r"sweep = 'abc': must be a table of axes"),
    ("sweep values text", "x = [0.5, 1.0]", 'x = "abc"', r"sweep\.x must be a non-empty list"),
    ("sweep empty", "x = [0.5, 1.0]", "x = []", r"sweep\.x must be a non-empty list"),
    ("sweep nan", "x = [0.5, 1.0]", "x = [0.5, nan]", r"sweep\.x: nan is not a finite number or text"),
    ("sweep table value", "x = [0.5, 1.0]", "x = [0.5, {a = 1}]", r"sweep\.x: \{'a': 1\} is not a finite number"),
    ("sweep duplicate", "x = [0.5, 1.0]", "x = [0.5, 1.0, 0.5]", r"sweep\.x: the value 0\.5 appears twice"),
    ("sweep duplicate 1 and 1.0", "x = [0.5, 1.0]", "x = [1, 1.0]", r"sweep\.x: the value 1\.0 appears twice"),
    ("sweep axis unused", "x = [0.5, 1.0]", "x = [0.5, 1.0], y = [1, 2]", r"sweep\.y is used nowhere"),
    ("sweep axis reserved", "x = [0.5, 1.0]", 'x = [0.5, 1.0], replicate = [1]', r"sweep\.replicate is used "
                                                                                  r"nowhere|reserved"),
    ("case labels repeated", 'label = "b"', 'label = "a"', r"cases\.m: the label 'a' appears twice"),
    ("case label missing", 'label = "b", ', "", r"cases\.m entry 2 needs a 'label'"),
    ("case label empty", 'label = "b"', 'label = ""', r"cases\.m entry 2: label = '': must be non-empty"),
    ("case label table", 'label = "b"', "label = {a = 1}", r"cases\.m entry 2: label = \{'a': 1\}"),
    ("case chain text", 'label = "b"', 'label = "b", chain = "abc"', r"cases\.m entry 2: chain = 'abc': must be"),
    ("case chain_append text", 'label = "b"', 'label = "b", chain_append = 3', r"cases\.m entry 2: chain_append = 3"),
    ("case settings text", "inference = { lam = 10 }", 'inference = "abc"', r"cases\.m entry 2: inference = 'abc': "
                                                                            r"must be a table"),
    ("case dataset number", 'label = "b"', 'label = "b", dataset = 3', r"cases\.m entry 2: dataset = 3"),
    ("cases not tables", 'm = [{ label = "a" }', 'm = "abc", n = [{ label = "a" }', r"cases\.m must be a non-empty "
                                                                                    r"array of tables"),
    ("cases text", "cases = {", 'cases = "abc" # ', r"cases = 'abc': must be a table of case axes"),
    ("inference not a table", "[inference]\nmethod = 3", 'inference = "abc"', r"inference = 'abc': must be a table"),
    ("method text", "method = 3", 'method = "abc"', r"abc"),
    ("method 4", "method = 3", "method = 4", r"method must be 1, 2 or 3"),
    ("method bool", "method = 3", "method = true", r"method must be 1, 2, 3 or a method name, not True"),
    ("lam text", "lam = 10", 'lam = "abc"', r"inference: lam = 'abc': must be a finite number > 0"),
    ("lam negative", "lam = 10", "lam = -1", r"inference: lam = -1: must be a finite number > 0"),
    ("lam zero", "lam = 10", "lam = 0", r"inference: lam = 0: must be a finite number > 0"),
    ("lam nan", "lam = 10", "lam = nan", r"inference: lam = nan: must be a finite number > 0"),
    ("lam inf", "lam = 10", "lam = inf", r"inference: lam = inf: must be a finite number > 0"),
    ("lam empty", "lam = 10", 'lam = ""', r"inference: lam = '': must be"),
    ("tol negative", "method = 3", "method = 3\ntol = -1", r"inference: tol = -1: must be a finite number in"),
    ("tol zero", "method = 3", "method = 3\ntol = 0", r"inference: tol = 0: must be a finite number in"),
    ("tol nan", "method = 3", "method = 3\ntol = nan", r"inference: tol = nan: must be"),
    ("tol one", "method = 3", "method = 3\ntol = 1", r"inference: tol = 1: must be a finite number in \(0, 0\.1\]"),
    ("tol text", "method = 3", 'method = 3\ntol = "1e-8"', r"inference: tol = '1e-8': must be"),
    ("norm 3", "method = 3", "method = 3\nnorm = 3", r"inference: norm = 3: must be 1 or 2"),
    ("norm text", "method = 3", 'method = 3\nnorm = "2"', r"inference: norm = '2': must be 1 or 2"),
    ("facets 2", "method = 3", "method = 3\nfacets = 2", r"inference: facets = 2: must be an integer >= 3"),
    ("facets fraction", "method = 3", "method = 3\nfacets = 8.5", r"inference: facets = 8\.5: must be an integer"),
    ("cone unknown", "method = 3", 'method = 3\ncone = "round"', r"inference: cone = 'round': must be 'soc' or"),
    ("objective unknown", "method = 3", 'method = 3\nobjective = "sq"', r"inference: objective = 'sq': must be"),
    ("solver empty", "method = 3", 'method = 3\nsolver = ""', r"inference: solver = '': must be a back-end name"),
    ("solver number", "method = 3", "method = 3\nsolver = 1", r"inference: solver = 1: must be a back-end name"),
    ("max_iter zero", "method = 3", "method = 3\nmax_iter = 0", r"inference: max_iter = 0: must be an integer >= 1"),
    ("solver_options text", "method = 3", 'method = 3\nsolver_options = "abc"', r"inference: solver_options = 'abc'"),
    ("setting misspelt", "method = 3", "method = 3\nlamda = 1", r"unknown setting\(s\) lamda"),
    ("plot unknown", 'plot = "curve"', 'plot = "curv"', r"outputs\.plot = 'curv': unknown plot"),
    ("metric unknown", 'y = ["f_e"]', 'y = ["f_ee"]', r"outputs\.y: 'f_ee' is not a metric"),
    ("outputs text", "outputs = {", 'outputs = "abc" # ', r"outputs = 'abc': must be a table"),
    ("expect text", "order = 5", 'order = 5\nexpect = "abc"', r"expect = 'abc': must be an array of tables"),
    ("plugins text", "order = 5", 'order = 5\nplugins = "abc"', r"plugins must be a list"),
    ("plugins missing file", "order = 5", 'order = 5\nplugins = ["nope.py"]', r"plugins: cannot import '.*nope\.py'"),
    ("evaluator number", "order = 5", "order = 5\nevaluator = 1", r"evaluator must be a name"),
    ("evaluator unknown", "order = 5", 'order = 5\nevaluator = "nope"', r"evaluator: .*nope"),
    ("kind unknown", "order = 5", 'order = 5\nkind = "x"', r"kind must be one of"),
    ("unknown key", "order = 5", "order = 5\nreplicate = 2", r"unknown key\(s\) replicate"),
    ("not TOML", "order = 5", "order = = 5", r"not valid TOML"),
    # correct behaviour: these load
    ("integer lam", "lam = 10", "lam = 10", None),
    ("case label number", 'label = "b"', "label = 2", None),
    ("replicates 10000", "replicates = 2", "replicates = 10000", None),
]


@pytest.mark.parametrize("old, new, expected", [c[1:] for c in SCENARIO_CASES], ids=[c[0] for c in SCENARIO_CASES])
def test_scenario_keys(tmp_path, small_dir, old, new, expected):  # noqa: F811 -- the fixture
    text = SCENARIO.format(dataset=small_dir / "small")
    assert old in text, old
    path = tmp_path / "s.toml"
    path.write_text(text.replace(old, new, 1))
    t0 = time.perf_counter()
    if expected is None:
        assert load_scenario(path).title == "t"
    else:
        with pytest.raises(UserError) as err:
            load_scenario(path)
        message = str(err.value)
        assert str(path) in message and re.search(expected, message), message
    assert time.perf_counter() - t0 < 10  # expansion is bounded before it starts


# ---- bench suites -----------------------------------------------------------------------------

SUITE = """\
title = "tiny"
version = 1
seed = 3
replicates = 2
datasets = ["{dataset}"]
reference = "method3"
[[errors]]
label = "exact"
chain = []
[[errors]]
label = "N"
chain = [{{ step = "stress_noise", scale = 1.0 }}]
"""

SUITE_CASES = [
    ("version text", "version = 1", 'version = "abc"', r"version = 'abc': must be an integer >= 1"),
    ("version zero", "version = 1", "version = 0", r"version = 0: must be an integer >= 1"),
    ("version fraction", "version = 1", "version = 1.5", r"version = 1\.5: must be an integer"),
    ("seed text", "seed = 3", 'seed = "abc"', r"seed = 'abc': must be an integer >= 0"),
    ("seed negative", "seed = 3", "seed = -3", r"seed = -3: must be an integer >= 0"),
    ("replicates fraction", "replicates = 2", "replicates = 1.5", r"replicates = 1\.5: must be an integer"),
    ("replicates 1e9", "replicates = 2", "replicates = 1000000000", r"replicates = 1000000000: must be"),
    ("replicates nan", "replicates = 2", "replicates = nan", r"replicates = nan: must be"),
    ("title empty", 'title = "tiny"', 'title = ""', r"title = '': must be non-empty text"),
    ("datasets text", "datasets = [", 'datasets = "x"\nxx = [', r"unknown key|datasets = 'x'"),
    ("datasets numbers", 'datasets = ["{dataset}"]', "datasets = [1]", r"datasets = \[1\]: must be an array"),
    ("datasets empty", 'datasets = ["{dataset}"]', "datasets = []", r"datasets and errors must be non-empty"),
    ("reference number", 'reference = "method3"', "reference = 3", r"reference = 3: must be a method name"),
    ("error labels repeated", 'label = "N"', 'label = "exact"', r"errors: the label 'exact' appears twice"),
    ("error chain text", "chain = []", 'chain = "stress_noise"', r"errors entry 1: chain = 'stress_noise': must be"),
    ("error without label", 'label = "N"\n', "", r"errors entry 2 needs a 'label' and a 'chain'"),
    ("error param nan", "scale = 1.0", "scale = nan", r"scale = nan must be a finite number"),
    ("errors text", '[[errors]]\nlabel = "exact"\nchain = []\n[[errors]]\nlabel = "N"\n'
     'chain = [{{ step = "stress_noise", scale = 1.0 }}]', 'errors = "abc"', r"errors = 'abc': must be an array"),
    ("plugins text", "seed = 3", 'seed = 3\nplugins = "abc"', r"plugins = 'abc': must be an array"),
    ("unknown key", "seed = 3", "seed = 3\nreplicate = 2", r"unknown key\(s\) replicate"),
]


@pytest.mark.parametrize("old, new, expected", [c[1:] for c in SUITE_CASES], ids=[c[0] for c in SUITE_CASES])
def test_suite_keys(tmp_path, small_dir, old, new, expected):  # noqa: F811 -- the fixture
    dataset = small_dir / "small"
    text = SUITE.format(dataset=dataset)
    old, new = old.format(dataset=dataset), new.format(dataset=dataset)
    assert old in text, old
    path = tmp_path / "suite.toml"
    path.write_text(text.replace(old, new, 1))
    with pytest.raises(UserError) as err:
        suite_scenario(load_suite(str(path)), [parse_method("method3")])
    message = str(err.value)
    assert str(path) in message and re.search(expected, message), message


def test_a_method_given_twice_is_an_error(tmp_path, small_dir):  # noqa: F811 -- the fixture
    path = tmp_path / "suite.toml"
    path.write_text(SUITE.format(dataset=small_dir / "small"))
    with pytest.raises(UserError, match=r"--method method3 is given twice"):
        suite_scenario(load_suite(str(path)), [parse_method("method3"), parse_method("method3")])


# ---- measured.toml ----------------------------------------------------------------------------

MEASURED_CASES = [
    ("lam text", "[noise]", '[inference]\nlam = "abc"\n[noise]', r"\[inference\]: lam = 'abc': must be a finite"),
    ("tol negative", "[noise]", "[inference]\ntol = -1\n[noise]", r"\[inference\]: tol = -1: must be"),
    ("method text", "[noise]", '[inference]\nmethod = "x"\n[noise]', r"\[inference\]: method = 'x': must be 1, 2 or 3"),
    ("solver_options text", "[noise]", '[inference]\nsolver_options = "x"\n[noise]', r"\[inference\]: solver_options"),
    ("inference key misspelt", "[noise]", "[inference]\nlamda = 1\n[noise]", r"\[inference\]: unknown setting\(s\) lamda"),
    ("E text", "youngs_modulus = 1000.0", 'youngs_modulus = "abc"', r"\[material\] youngs_modulus"),
    ("E negative", "youngs_modulus = 1000.0", "youngs_modulus = -1000.0", r"\[material\] youngs_modulus"),
    ("E nan", "youngs_modulus = 1000.0", "youngs_modulus = nan", r"\[material\] youngs_modulus"),
    ("E inf", "youngs_modulus = 1000.0", "youngs_modulus = inf", r"\[material\] youngs_modulus"),
    ("E empty", "youngs_modulus = 1000.0", 'youngs_modulus = ""', r"\[material\] youngs_modulus"),
    ("mu negative", "friction_particle_particle = 0.4", "friction_particle_particle = -0.4",
     r"\[material\] friction_particle_particle: -0\.4 is out of range"),
    ("mu nan", "friction_particle_particle = 0.4", "friction_particle_particle = nan",
     r"\[material\] friction_particle_particle: expected a finite number"),
    ("mu text", "friction_particle_particle = 0.4", 'friction_particle_particle = "0.4"',
     r"\[material\] friction_particle_particle: expected a finite number"),
    ("wall mu inf", "friction_particle_wall = 0.0", "friction_particle_wall = inf", r"friction_particle_wall"),
    ("poisson 0.7", "poisson_ratio = 0.2", "poisson_ratio = 0.7", r"\[material\] poisson_ratio: 0\.7 is out of range"),
    ("poisson text", "poisson_ratio = 0.2", 'poisson_ratio = "x"', r"\[material\] poisson_ratio"),
    ("length unit unknown", 'length = "mm"', 'length = "mmm"', r"\[units\] length"),
    ("length unit number", 'length = "mm"', "length = 3", r"\[units\] length"),
    ("stress unit empty", 'stress = "MPa"', 'stress = ""', r"\[units\] stress"),
    ("noise negative", "strain_sd_diagonal = 0.0001", "strain_sd_diagonal = -0.0001", r"\[noise\] strain_sd_diagonal"),
    ("noise nan", "strain_sd_diagonal = 0.0001", "strain_sd_diagonal = nan", r"\[noise\] strain_sd_diagonal"),
    ("noise zero", "strain_sd_diagonal = 0.0001", "strain_sd_diagonal = 0.0", r"\[noise\] stress_sd_diagonal: must "
                                                                              r"be > 0"),
    ("tolerance negative", "[noise]", "[validation]\ncontact_point_tolerance = -1\n[noise]",
     r"\[validation\] contact_point_tolerance"),
    ("units not a table", '[units]\nlength = "mm"', 'units = 3\n[unitz]\nlength = "mm"', r"unknown key|\[units\]"),
    ("key misspelt", "friction_particle_wall = 0.0", "friction_particle_wal = 0.0",
     r"unknown key 'friction_particle_wal' \(did you mean 'friction_particle_wall'\?\)"),
]


@pytest.mark.parametrize("old, new, expected", [c[1:] for c in MEASURED_CASES], ids=[c[0] for c in MEASURED_CASES])
def test_measured_toml_keys(tmp_path, old, new, expected):
    text = (EXAMPLE / "measured.toml").read_text()
    assert old in text, old
    path = tmp_path / "measured.toml"
    path.write_text(text.replace(old, new, 1))
    with pytest.raises(UserError) as err:
        load_config(path)
    message = str(err.value)
    assert str(path) in message and re.search(expected, message) and "\n" not in message, message


# ---- dataset tables ---------------------------------------------------------------------------

#: what a bad cell of each numeric column gives: a NaN stress is a missing stress (documented)
NUMERIC = [(t, c.name) for t, cols in SCHEMA.items() for c in cols if c.dtype in ("float64", "int64")]


@pytest.mark.parametrize("value", [np.nan, np.inf, -np.inf, "abc", ""], ids=["nan", "inf", "-inf", "text", "empty"])
@pytest.mark.parametrize("table, column", NUMERIC, ids=[f"{t}.{c}" for t, c in NUMERIC])
def test_dataset_cells(tmp_path, small_folder, table, column, value):
    folder = tmp_path / "ds"
    shutil.copytree(small_folder, folder)
    path = folder / f"{table}.parquet"
    frame = pd.read_parquet(path)
    if isinstance(value, str):  # text in a number column: as Parquet typed text, and as a CSV cell
        frame[column] = frame[column].astype(object)
        frame.loc[1, column] = value
        path.unlink()
        frame.to_csv(folder / f"{table}.csv", index=False)
    else:
        frame[column] = frame[column].astype(float)
        frame.loc[1, column] = value
        frame.to_parquet(path, index=False)
    missing_stress = column.startswith("s") and column[1:].isdigit() and (value == "" or
                                                                          (isinstance(value, float) and np.isnan(value)))
    if missing_stress:
        ds = Dataset.load(folder)  # documented: a blank or NaN stress is missing (withheld)
        assert np.isnan(ds.stress_pa[1]).any() and np.isfinite(np.delete(ds.stress_pa, 1, axis=0)).all()
        return
    with pytest.raises(DatasetError) as err:
        Dataset.load(folder)
    message = str(err.value)
    assert str(folder) in message and f"'{column}'" in message and "\n" not in message, message


# ---- command-line flags -----------------------------------------------------------------------

def _numeric_flags() -> list[tuple[str, str, list[str]]]:
    """(command, flag, positionals) of every flag parsed by a harness.cli.flags type."""
    parser = build_parser()
    sub = next(a for a in parser._actions if isinstance(a, argparse._SubParsersAction))
    out = []
    for name, p in sub.choices.items():
        positionals = ["x" for a in p._actions if not a.option_strings and a.nargs in (None, "+")]
        for a in p._actions:
            if a.option_strings and getattr(a.type, "__name__", "") in ("number", "integer"):
                out.append((name, max(a.option_strings, key=len), positionals))
    return out


FLAGS = _numeric_flags()


def test_every_numeric_flag_is_checked():
    """No number flag is left as a bare float or int (which take nan, inf and any sign)."""
    parser = build_parser()
    sub = next(a for a in parser._actions if isinstance(a, argparse._SubParsersAction))
    bare = [f"{n} {a.option_strings[-1]}" for n, p in sub.choices.items() for a in p._actions
            if a.option_strings and a.type in (float, int) and not a.choices]
    assert not bare and len(FLAGS) >= 25, bare


@pytest.mark.parametrize("value", ["nan", "inf", "-inf", "-1", "abc", "", "1e400"])
@pytest.mark.parametrize("command, flag, positionals", FLAGS, ids=[f"{c} {f}" for c, f, _ in FLAGS])
def test_numeric_flags(command, flag, positionals, value, capsys):
    parser = build_parser()
    try:
        args = parser.parse_args([command, *positionals, f"{flag}={value}"])
    except SystemExit as exit_:
        assert exit_.code == 2
        err = capsys.readouterr().err
        assert re.search(rf"error: argument [-\w/]*{flag}", err) and "Traceback" not in err, err
        return
    got = getattr(args, next(a.dest for a in parser._subparsers._group_actions[0].choices[command]._actions
                             if flag in a.option_strings))
    for v in got if isinstance(got, list) else [got]:  # accepted: a finite number within its bounds
        assert math.isfinite(v) and value == "-1", (flag, value, v)


@pytest.fixture
def cli(capsys):
    """Run ``harness ARGS`` in this process: (exit code, stderr)."""
    def run(*args: str) -> tuple[int, str]:
        capsys.readouterr()
        try:
            code = main(list(args))
        except SystemExit as exit_:  # argparse
            code = exit_.code
        return code, capsys.readouterr().err
    return run


def test_infer_out_replaces_an_existing_file_and_refuses_a_path_through_a_file(tmp_path, small_folder, cli):
    existing = tmp_path / "forces.csv"
    existing.write_text("old\n")
    code, err = cli("infer", str(small_folder), "--out", str(existing))
    assert code == 0, err
    assert len(pd.read_csv(existing)) == Dataset.load(small_folder).n_contacts
    code, err = cli("infer", str(small_folder), "--out", str(existing / "f.csv"), "--stress-noise", "nan")
    assert code == 2 and "--stress-noise" in err
    code, err = cli("infer", str(small_folder), "--out", str(existing / "f.csv"))
    assert code == 2 and re.search(rf"--out {re.escape(str(existing))}/f\.csv: cannot make its folder", err), err


# ---- the cache and the results folder ---------------------------------------------------------

def test_a_cache_entry_filed_under_another_key_is_a_miss(tmp_path, small_dir, caplog):  # noqa: F811
    s = load_scenario(basic(tmp_path, small_dir, replicates=3, xs="[0.5, 2.0]"))
    cache = PointCache(tmp_path / "cache")
    first = run_scenarios([s], tmp_path / "r1", cache, executor="serial").summary
    truth = {(r.point.labels["x"], r.point.replicate): r.outcome["metrics"]["f_e"] for r in first.records}
    assert len(set(truth.values())) == 6  # each point its own number
    by = {(r.point.labels["x"], r.point.replicate): r for r in first.records}
    wrong, right = by[(2.0, 2)], by[(2.0, 1)]
    shutil.copy(cache.path(wrong.key), cache.path(right.key))  # replicate 2's entry under replicate 1's name
    with caplog.at_level("WARNING"):
        again = run_scenarios([s], tmp_path / "r2", cache, executor="serial").summary
    got = {(r.point.labels["x"], r.point.replicate): r.outcome["metrics"]["f_e"] for r in again.records}
    assert got == truth and again.n_computed == 1
    assert re.search(rf"ignoring cache entry .*{right.key}\.json: it was stored under another key \({wrong.key}\)",
                     caplog.text), caplog.text
    assert json.loads(cache.path(right.key).read_text())["key"] == right.key  # stored again, rightly


def test_a_cache_that_cannot_be_written_loses_no_point(tmp_path, small_dir, monkeypatch, caplog):  # noqa: F811
    s = load_scenario(basic(tmp_path, small_dir, replicates=2, xs="[0.5, 2.0]"))

    def full(path, text):
        raise OSError(28, "No space left on device")
    monkeypatch.setattr(cache_mod, "atomic_write_text", full)
    with caplog.at_level("WARNING"):
        regen = run_scenarios([s], tmp_path / "results", PointCache(tmp_path / "cache"), executor="serial")
    assert regen.written == ["basic"] and regen.summary.n_computed == 4 and not regen.summary.failures
    assert len(pd.read_csv(tmp_path / "results" / "basic" / "tidy.csv")) == 4
    assert caplog.text.count("No space left on device") == 1  # one warning, then no more tries
    assert not list((tmp_path / "cache").rglob("*.json"))


def test_a_results_folder_that_cannot_be_made_stops_before_computing(tmp_path, small_dir, cli):  # noqa: F811
    path = basic(tmp_path, small_dir)
    blocker = tmp_path / "a_file"
    blocker.write_text("")
    code, err = cli("run", str(path), "--results-dir", str(blocker / "results"), "--cache-dir", str(tmp_path / "cache"),
                    "--no-progress", "--executor", "serial")
    assert code == 2 and f"--results-dir {blocker / 'results'}: cannot be made" in err, err
    assert not list((tmp_path / "cache").rglob("*.json"))  # nothing computed


# ---- exit codes -------------------------------------------------------------------------------

def test_run_exits_3_when_a_cell_has_no_optimal_point(tmp_path, small_dir, cli):  # noqa: F811
    common = ("--results-dir", str(tmp_path / "results"), "--cache-dir", str(tmp_path / "cache"), "--no-progress",
              "--executor", "serial")
    code, err = cli("run", str(basic(tmp_path, small_dir, replicates=2, xs="[0.5, 1.0]", fail_at=1.0)), *common)
    assert code == 3 and "basic: 1 cell(s) without an optimal point (no mean): x=1.0" in err, err
    agg = pd.read_csv(tmp_path / "results" / "basic" / "aggregate.csv")
    assert sorted(agg["n_replicates"]) == [0, 2]
    code, err = cli("run", str(basic(tmp_path, small_dir, replicates=2, xs="[0.5, 2.0]", name="good")), *common)
    assert code == 0, err


def test_bench_exits_3_per_method_with_a_failed_point(tmp_path, small_dir, cli):  # noqa: F811
    suite = tmp_path / "suite.toml"
    suite.write_text(SUITE.format(dataset=small_dir / "small").replace("replicates = 2", "replicates = 1"))
    plugin = tmp_path / "broken.py"
    plugin.write_text(textwrap.dedent("""
        def broken(measured, settings):
            raise RuntimeError("this method fails on purpose")
        """))
    code, err = cli("bench", "--suite", str(suite), "--method", f"{plugin}:broken", "--out", str(tmp_path / "out"),
                    "--no-cache", "--no-progress", "--executor", "serial")
    assert code == 3 and "bench: broken.py:broken: 2 of 2 point(s) failed or not optimal" in err, err
    assert "bench: method3:" not in err  # the reference ran well


def test_a_cell_whose_solves_fail_but_whose_answer_is_known_is_not_incomplete(tmp_path, small_dir, cli):  # noqa: F811
    """Exact stresses, a solver stopped after 2 iterations: no point is optimal, but the true
    forces attain a pinned optimum, so the method's answer is known (exit 0, listed); with
    stress noise the answer is unknown and the run is incomplete (exit 3)."""
    common = ("--results-dir", str(tmp_path / "results"), "--cache-dir", str(tmp_path / "cache"), "--no-progress",
              "--executor", "serial")
    for name, scale, expected in (("exact", 0.0, 0), ("noisy", 1.0, 3)):
        path = tmp_path / f"{name}.toml"
        path.write_text(f'title = "{name}"\ndataset = "{small_dir / "small"}"\nreplicates = 1\n'
                        f'[inference]\nmax_iter = 2\nsolver = "clarabel"\n'
                        f'[[chain]]\nstep = "stress_noise"\nscale = {scale}\n')
        code, err = cli("run", str(path), *common)
        assert code == expected, err
        agg = pd.read_csv(tmp_path / "results" / name / "aggregate.csv")
        assert agg["n_optimal"].iloc[0] == 0
        if expected == 0:
            assert "whose exact answer is known" in err and agg["exact_f_e"].iloc[0] == 0.0
        else:
            assert "without an optimal point (no mean)" in err
            assert not np.isfinite(agg.get("exact_f_e", pd.Series([np.nan]))).any()
