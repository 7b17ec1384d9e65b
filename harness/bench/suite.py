"""Benchmark suites: TOML files in ``scenarios/suites/`` (datasets x error sources x
replicates), expanded for each method into scenario points.

A suite file::

    title = "smoke"
    version = 1                      # bump when the suite's content changes
    seed = 2022
    replicates = 2
    datasets = ["uniaxial_E1GPa_P0.1MPa"]
    reference = "method3"            # speed is reported as a ratio to this method, same run
    [[errors]]
    label = "N"                      # an error source: a perturbation chain
    chain = [{ step = "stress_noise", scale = 1.0 }]

A method is named as registered ("method3", a plugin's name, "file.py:function") with
optional settings in parentheses: ``method3(lam=100, tol=1e-4)``.
"""

from __future__ import annotations

import json
import re
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from ..errors import UserError
from ..files import read_toml
from ..paths import DEFAULT_SCENARIOS
from ..sweep.spec import KEY_RULES, Point, Scenario, ScenarioError, check_keys, parse_scenario

SUITES = DEFAULT_SCENARIOS / "suites"
_KEYS = {"title", "version", "description", "seed", "replicates", "datasets", "reference", "errors", "plugins"}
#: the suite's own keys; title, version, seed, replicates and description as in a scenario
_RULES = {**{k: KEY_RULES[k] for k in ("title", "version", "seed", "replicates", "description")},
          "datasets": (lambda x: isinstance(x, list) and all(isinstance(d, str) for d in x),
                       "an array of dataset names or paths"),
          "reference": (lambda x: isinstance(x, str), "a method name"),
          "errors": (lambda x: isinstance(x, list) and all(isinstance(e, dict) for e in x),
                     "an array of tables [[errors]] with a label and a chain"),
          "plugins": (lambda x: isinstance(x, list) and all(isinstance(p, str) for p in x),
                      "an array of module names or .py paths")}
_METHOD = re.compile(r"^\s*(?P<name>[^()]+?)\s*(?:\((?P<args>.*)\))?\s*$")


@dataclass(frozen=True)
class MethodSpec:
    """A method as given on the command line: its registered name and settings."""

    label: str
    name: str
    settings: dict[str, Any] = field(default_factory=dict)


def parse_method(text: str) -> MethodSpec:
    """'method3' or 'method3(lam=100, tol=1e-4)' -> MethodSpec (values parsed as JSON, else text)."""
    m = _METHOD.match(text)
    if not m or not m.group("name"):
        raise UserError(f"--method {text!r}: give NAME or NAME(key=value, ...)")
    settings: dict[str, Any] = {}
    for part in filter(None, (p.strip() for p in (m.group("args") or "").split(","))):
        key, eq, value = part.partition("=")
        if not eq or not key.strip():
            raise UserError(f"--method {text!r}: settings are key=value, not {part!r}")
        try:
            settings[key.strip()] = json.loads(value.strip())
        except ValueError:
            settings[key.strip()] = value.strip()
    return MethodSpec(_short_label(text.strip(), m.group("name")), m.group("name"), settings)


def _short_label(text: str, name: str) -> str:
    """The label of a method in scorecards: as given, but a file plugin without its folders
    ('/home/me/nnls.py:nnls' -> 'nnls.py:nnls')."""
    target, colon, _ = name.rpartition(":")
    if not colon or not target.endswith(".py"):
        return text
    return text.replace(target, Path(target).name, 1)


@dataclass(frozen=True)
class Suite:
    name: str
    path: Path
    title: str
    version: int
    description: str
    seed: int
    replicates: int
    datasets: list[str]
    reference: str
    errors: list[dict[str, Any]]
    plugins: list[str]


def find_suite(name_or_path: str) -> Path:
    """A suite file from a path or a name in scenarios/suites/."""
    p = Path(name_or_path)
    if p.is_file():
        return p
    if (SUITES / f"{name_or_path}.toml").is_file():
        return SUITES / f"{name_or_path}.toml"
    known = sorted(q.stem for q in SUITES.glob("*.toml"))
    raise UserError(f"unknown suite {name_or_path!r}; suites: {', '.join(known)} (or a path to a suite file)")


def load_suite(name_or_path: str) -> Suite:
    path = find_suite(name_or_path)
    raw = read_toml(path, "suite file", ScenarioError)
    unknown = set(raw) - _KEYS
    if unknown:
        raise ScenarioError(f"{path}: unknown key(s) {', '.join(sorted(unknown))}; known: {', '.join(sorted(_KEYS))}")
    for key in ("title", "version", "datasets", "errors"):
        if key not in raw:
            raise ScenarioError(f"{path}: missing key {key!r}")
    check_keys(raw, path, _RULES)
    if not raw["datasets"] or not raw["errors"]:
        raise ScenarioError(f"{path}: datasets and errors must be non-empty")
    labels = []
    for k, e in enumerate(raw["errors"]):
        if "label" not in e or "chain" not in e:
            raise ScenarioError(f"{path}: errors entry {k + 1} needs a 'label' and a 'chain'")
        if not KEY_RULES["chain"][0](e["chain"]):
            raise ScenarioError(f"{path}: errors entry {k + 1}: chain = {e['chain']!r}: must be {KEY_RULES['chain'][1]}")
        if e["label"] in labels:
            raise ScenarioError(f"{path}: errors: the label {e['label']!r} appears twice (two error sources would be "
                                "merged into one cell, their difference reported as replicate spread)")
        labels.append(e["label"])
    return Suite(path.stem, path, raw["title"], raw["version"], raw.get("description", "").strip(),
                 raw.get("seed", 0), raw.get("replicates", 1), _datasets(raw["datasets"], path),
                 raw.get("reference", "method3"), list(raw["errors"]), list(raw.get("plugins", [])))


def _datasets(patterns: list[str], path: Path) -> list[str]:
    """Dataset names and paths; a pattern with * or ? matches the shipped dataset names."""
    from fnmatch import fnmatch

    from ..io.readers import SHIPPED

    shipped = sorted(p.name for p in SHIPPED.iterdir() if (p / "dataset.json").is_file())
    out: list[str] = []
    for pat in patterns:
        if any(c in pat for c in "*?["):
            hits = [n for n in shipped if fnmatch(n, pat)]
            if not hits:
                raise ScenarioError(f"{path}: datasets pattern {pat!r} matches no shipped dataset")
            out += hits
        else:
            out.append(pat)
    return list(dict.fromkeys(out))


def suite_scenario(suite: Suite, methods: list[MethodSpec]) -> Scenario:
    """The suite crossed with the methods, as one scenario (validated like any scenario file)."""
    repeated = [m.label for k, m in enumerate(methods) if m.label in [n.label for n in methods[:k]]]
    if repeated:
        raise UserError(f"--method {repeated[0]} is given twice")
    raw = {
        "title": f"bench {suite.name} v{suite.version}: {suite.title}",
        "seed": suite.seed, "replicates": suite.replicates, "plugins": suite.plugins,
        "cases": {
            "method": [{"label": m.label, "inference": {"method": m.name, **m.settings}} for m in methods],
            "error": [{"label": e["label"], "chain": e["chain"]} for e in suite.errors],
            "dataset_name": [{"label": d, "dataset": d} for d in suite.datasets],
        },
    }
    return parse_scenario(raw, suite.path)


def points(scenario: Scenario) -> list[Point]:
    from ..sweep.spec import expand

    return expand(scenario)
