"""Scenario files (TOML) parsed into a Scenario, and its sweep expanded into Points.

A scenario declares one dataset (a name, a path, or a ``${var}`` template), the settings
of its evaluator (the table the evaluator reads, harness.registry.EVALUATORS), an ordered
perturbation chain, sweep axes (``[sweep]``: named lists of scalars, crossed) and labelled
case axes (``[[cases.<axis>]]``: each case overrides ``dataset``, keys of the settings
table, the whole ``chain``, appends steps after it (``chain_append``, so two axes can
compose one chain), or sets variables), replicates and a seed.
A value ``"$var"`` is replaced by the variable's value; ``"...${var}..."`` is text templating.
"""

from __future__ import annotations

import copy
import importlib
import itertools
import math
import re

from pathlib import Path
from typing import Any

from ..errors import UserError
from ..files import read_toml
from ..registry import DEFAULT_EVALUATOR, DEFAULT_SETTINGS_TABLE
from .model import RESERVED, Point, Scenario  # noqa: F401 -- the scenario model, re-exported
from .validate import ScenarioError, validate_scenario

#: a sweep's points are run by its evaluator; a DEM scenario runs a protocol (harness.report.regenerate)
KINDS = ("sweep", "dem")
_VAR = re.compile(r"\$\{(\w+)\}|\$(\w+)")
#: besides the evaluator's settings table
_TOP_KEYS = {"title", "paper_ref", "order", "kind", "description", "seed", "replicates", "dataset",
             "chain", "sweep", "cases", "evaluator", "outputs", "expect", "dem_name", "plugins"}


#: bounds on a scenario's size, checked before it is expanded (replicates = 1e9 must fail at once)
MAX_REPLICATES = 10_000
MAX_POINTS = 100_000


def _integer(x: Any) -> bool:
    return isinstance(x, int) and not isinstance(x, bool)


def _text_ok(x: Any) -> bool:
    return isinstance(x, str)


def _chain_ok(x: Any) -> bool:
    return isinstance(x, list) and all(isinstance(s, dict) and isinstance(s.get("step"), str) for s in x)


#: the type and range of each top-level key of a scenario file (and of a bench suite's keys of the
#: same name): (test, rule for the message); checked before anything is expanded or run
KEY_RULES: dict[str, tuple[Any, str]] = {
    "title": (lambda x: isinstance(x, str) and x.strip() != "", "non-empty text"),
    "paper_ref": (_text_ok, "text"),
    "description": (_text_ok, "text"),
    "kind": (_text_ok, "text"),
    "dem_name": (_text_ok, "text"),
    "dataset": (_text_ok, "a dataset name, path or ${var} template"),
    "order": (lambda x: isinstance(x, (int, float)) and not isinstance(x, bool) and math.isfinite(x),
              "a finite number"),
    "seed": (lambda x: _integer(x) and x >= 0, "an integer >= 0"),
    "replicates": (lambda x: _integer(x) and 1 <= x <= MAX_REPLICATES, f"an integer in [1, {MAX_REPLICATES}]"),
    "version": (lambda x: _integer(x) and x >= 1, "an integer >= 1"),
    "chain": (_chain_ok, "an array of tables, each with a 'step' name: [{ step = \"stress_noise\", scale = 1.0 }]"),
    "sweep": (lambda x: isinstance(x, dict), "a table of axes: [sweep] x = [values]"),
    "cases": (lambda x: isinstance(x, dict), "a table of case axes: [[cases.<axis>]]"),
    "outputs": (lambda x: isinstance(x, dict), "a table"),
    "expect": (lambda x: isinstance(x, list) and all(isinstance(e, dict) for e in x), "an array of tables"),
}


def check_keys(raw: dict[str, Any], path: Path, rules: dict[str, tuple[Any, str]] = KEY_RULES) -> None:
    """Raise ScenarioError for the first key of ``raw`` that breaks its rule (type, sign, finiteness)."""
    for key, (ok, rule) in rules.items():
        if key in raw and not ok(raw[key]):
            raise ScenarioError(f"{path}: {key} = {raw[key]!r}: must be {rule}")


def _scalar_ok(v: Any) -> bool:
    return isinstance(v, (str, int)) or (isinstance(v, float) and math.isfinite(v))


def _axes_problems(raw: dict[str, Any], table: str, path: Path) -> None:
    """Sweep values and case labels unique and scalar, each case's chain a chain, every sweep axis
    used (else its cells are copies of one another, and their spread is reported as replicate
    spread), and the number of points bounded, all before expanding."""
    sweep, cases = raw.get("sweep", {}), raw.get("cases", {})
    for name, values in sweep.items():
        if not isinstance(values, list) or not values:
            raise ScenarioError(f"{path}: sweep.{name} must be a non-empty list")
        bad = [v for v in values if not _scalar_ok(v)]
        if bad:
            raise ScenarioError(f"{path}: sweep.{name}: {bad[0]!r} is not a finite number or text")
        dup = _first_repeat(values)
        if dup is not None:
            raise ScenarioError(f"{path}: sweep.{name}: the value {dup!r} appears twice (two cells of the same "
                                "points would be merged as replicates)")
    for axis, entries in cases.items():
        if not isinstance(entries, list) or not entries or not all(isinstance(c, dict) for c in entries):
            raise ScenarioError(f"{path}: cases.{axis} must be a non-empty array of tables ([[cases.{axis}]])")
        for k, case in enumerate(entries):
            where = f"{path}: cases.{axis} entry {k + 1}"
            if "label" not in case:
                raise ScenarioError(f"{where} needs a 'label'")
            if not _scalar_ok(case["label"]) or case["label"] == "":
                raise ScenarioError(f"{where}: label = {case['label']!r}: must be non-empty text or a number")
            for key in ("chain", "chain_append"):
                if key in case and not _chain_ok(case[key]):
                    raise ScenarioError(f"{where}: {key} = {case[key]!r}: must be {KEY_RULES['chain'][1]}")
            if table in case and not isinstance(case[table], dict):
                raise ScenarioError(f"{where}: {table} = {case[table]!r}: must be a table {{ key = value }}")
            if "dataset" in case and not isinstance(case["dataset"], str):
                raise ScenarioError(f"{where}: dataset = {case['dataset']!r}: must be {KEY_RULES['dataset'][1]}")
        dup = _first_repeat([c["label"] for c in entries])
        if dup is not None:
            raise ScenarioError(f"{path}: cases.{axis}: the label {dup!r} appears twice (two different cases would "
                                "be merged into one cell, their difference reported as replicate spread)")
    used = set()
    for part in (raw.get("dataset", ""), raw.get(table, {}), raw.get("chain", []), cases):
        used |= _variables(part)
    unused = [name for name in sweep if name not in used]
    if unused:
        raise ScenarioError(f"{path}: sweep.{unused[0]} is used nowhere (no \"${unused[0]}\" in the dataset, "
                            f"[{table}], chain or cases): its cells would all be the same points")
    n = raw.get("replicates", 1)
    for values in [*sweep.values(), *cases.values()]:
        n *= len(values)
    if n > MAX_POINTS:
        raise ScenarioError(f"{path}: the sweep expands to {n} points, more than {MAX_POINTS}: fewer values, "
                            "cases or replicates")


def _first_repeat(values: list[Any]) -> Any:
    """The first value equal to an earlier one (1 and 1.0 are one value; "1" is another), else None."""
    seen = set()
    for v in values:
        k = float(v) if isinstance(v, (int, float)) else v
        if k in seen:
            return v
        seen.add(k)
    return None


def _variables(value: Any) -> set[str]:
    """The ``$var`` and ``${var}`` names in every text of a (nested) value."""
    if isinstance(value, dict):
        return set().union(*(_variables(v) for v in value.values())) if value else set()
    if isinstance(value, list):
        return set().union(*(_variables(v) for v in value)) if value else set()
    if isinstance(value, str):
        return {a or b for a, b in _VAR.findall(value)}
    return set()


def load_scenario(path: str | Path) -> Scenario:
    """Parse and validate one scenario file."""
    path = Path(path)
    return parse_scenario(read_toml(path, "scenario file", ScenarioError), path)


def parse_scenario(raw: dict[str, Any], path: Path) -> Scenario:
    """Validate a decoded scenario table (``path`` names the file in messages and the scenario)."""
    kind = raw.get("kind", "sweep")
    if kind not in KINDS:
        raise ScenarioError(f"{path}: kind must be one of {KINDS}, not {kind!r}")
    plugins = tuple(_plugin_paths(raw.get("plugins", []), path))
    evaluator = raw.get("evaluator", DEFAULT_EVALUATOR)
    table = DEFAULT_SETTINGS_TABLE
    if kind == "sweep":
        import_plugins(plugins, path)  # they may register the evaluator
        table = _evaluator_table(evaluator, path)
    known = _TOP_KEYS | {table}
    unknown = set(raw) - known
    if unknown:
        raise ScenarioError(f"{path}: unknown key(s) {', '.join(sorted(unknown))}; known: {', '.join(sorted(known))}")
    for key in ("title",):
        if key not in raw:
            raise ScenarioError(f"{path}: missing key {key!r}")
    check_keys(raw, path)
    if table in raw and not isinstance(raw[table], dict):
        raise ScenarioError(f"{path}: {table} = {raw[table]!r}: must be a table [{table}]")
    chain = raw.get("chain", [])
    sweep = raw.get("sweep", {})
    cases = raw.get("cases", {})
    if kind == "sweep":
        _axes_problems(raw, table, path)
    if set(sweep) & set(cases):
        raise ScenarioError(f"{path}: axis name(s) {set(sweep) & set(cases)} used both in sweep and cases")
    clash = (set(sweep) | set(cases)) & RESERVED
    if clash:
        raise ScenarioError(f"{path}: axis name(s) {', '.join(sorted(clash))} are reserved result columns")
    replicates = raw.get("replicates", 1)
    scenario = Scenario(
        name=path.stem, path=path, kind=kind, title=raw["title"], paper_ref=raw.get("paper_ref", ""),
        order=float(raw.get("order", 1e9)), description=raw.get("description", "").strip(),
        seed=raw.get("seed", 0), replicates=replicates, dataset=raw.get("dataset", ""),
        settings=dict(raw.get(table, {})), chain=chain, sweep=sweep, cases=cases,
        evaluator=evaluator, outputs=dict(raw.get("outputs", {})),
        expect=list(raw.get("expect", [])), raw=raw, plugins=plugins, table=table,
    )
    if kind == "sweep":
        # every step, setting and output checked before any point runs
        validate_scenario(scenario, expand(scenario, resolve=lambda name: name),
                          resolve=lambda name: resolve_dataset_for(scenario, name))
    return scenario


def _evaluator_table(name: Any, path: Path) -> str:
    """The settings table of the evaluator ``name`` (a ScenarioError naming the file if it is unknown)."""
    from ..registry import EVALUATORS

    if not isinstance(name, str):
        raise ScenarioError(f"{path}: evaluator must be a name or 'module:function', not {name!r}")
    try:
        return EVALUATORS.get(name).capabilities["table"]
    except UserError as err:
        raise ScenarioError(f"{path}: evaluator: {err}") from None


def import_plugins(plugins: tuple[str, ...], where: Path | str = "") -> None:
    """Import the modules or ``.py`` files a scenario names under ``plugins`` (their
    decorators register steps, metrics or methods); relative paths are from ``where``'s folder."""
    from ..registry import RegistrationError, import_file

    for name in plugins:
        try:
            if name.endswith(".py"):
                path = Path(name)
                if not path.is_absolute() and where:
                    path = Path(where).parent / path
                import_file(path.resolve()) if path.is_file() else _missing(path)
            else:
                importlib.import_module(name)
        except (ImportError, RegistrationError) as err:
            raise ScenarioError(f"{where}: plugins: cannot import {name!r} ({type(err).__name__}: {err})") from None


def _missing(path: Path) -> None:
    raise ImportError(f"no file {path}")


def _substitute(value: Any, env: dict[str, Any], where: str) -> Any:
    """Replace "$var" (typed) and "${var}" inside text, recursively through lists and tables."""
    if isinstance(value, dict):
        return {k: _substitute(v, env, f"{where}.{k}") for k, v in value.items()}
    if isinstance(value, list):
        return [_substitute(v, env, where) for v in value]
    if not isinstance(value, str) or "$" not in value:
        return value

    def lookup(name: str) -> Any:
        if name not in env:
            raise ScenarioError(f"{where}: unknown variable ${name}; defined: {', '.join(sorted(env)) or 'none'}")
        return env[name]

    whole = _VAR.fullmatch(value)
    if whole:
        return lookup(whole.group(1) or whole.group(2))
    return _VAR.sub(lambda m: _text(lookup(m.group(1) or m.group(2))), value)


def _text(v: Any) -> str:
    return f"{v:g}" if isinstance(v, float) else str(v)


def expand(scenario: Scenario, resolve=None, missing: dict[str, str] | None = None) -> list[Point]:
    """All points: the Cartesian product of sweep values and case axes, times replicates.

    ``resolve`` maps a dataset name to a path (default: the shipped datasets, or a path
    relative to the scenario file). With a ``missing`` dict, cells whose dataset does not
    exist are left out and recorded there (dataset name -> reason) instead of raising.
    """
    resolve = resolve or (lambda name: resolve_dataset_for(scenario, name))
    sweep_axes = [[(name, v) for v in values] for name, values in scenario.sweep.items()]
    case_axes = [[(axis, case) for case in cases] for axis, cases in scenario.cases.items()]
    points = []
    for combo in itertools.product(*sweep_axes, *case_axes):
        env: dict[str, Any] = {}
        labels: dict[str, Any] = {}
        dataset, settings, chain = scenario.dataset, dict(scenario.settings), copy.deepcopy(scenario.chain)
        appended: list[dict[str, Any]] = []
        for axis, value in combo:
            if isinstance(value, dict):  # a case
                labels[axis] = value["label"]
                env[axis] = value["label"]
                for k, v in value.items():
                    if k == "dataset":
                        dataset = v
                    elif k == scenario.table:
                        settings.update(v)
                    elif k == "chain":
                        chain = copy.deepcopy(v)
                    elif k == "chain_append":
                        appended += copy.deepcopy(v)
                    elif k != "label":
                        env[k] = v
            else:
                labels[axis] = value
                env[axis] = value
        chain = chain + appended
        where = f"{scenario.path}"
        if not dataset:
            raise ScenarioError(f"{where}: no dataset: set 'dataset' at the top or in every case")
        dataset = _substitute(dataset, env, f"{where}: dataset")
        settings = _substitute(settings, env, f"{where}: {scenario.table}")
        steps = []
        for k, step in enumerate(_substitute(chain, env, f"{where}: chain")):
            params = {p: v for p, v in step.items() if p != "step"}
            steps.append((step["step"], params))
        try:
            path = str(resolve(dataset))
        except UserError as err:
            if missing is None:
                raise
            missing[dataset] = str(err)
            continue
        for rep in range(scenario.replicates):
            points.append(Point(scenario=scenario.name, labels=labels, dataset=path, chain=tuple(steps),
                                settings=settings, seed=scenario.seed, replicate=rep,
                                evaluator=scenario.evaluator, contact_arrays=scenario.contact_arrays,
                                plugins=scenario.plugins))
    return points


def _plugin_paths(plugins: Any, path: Path) -> list[str]:
    """``plugins`` entries with ``.py`` paths made absolute (relative to the scenario file)."""
    if isinstance(plugins, str) or not all(isinstance(p, str) for p in plugins):
        raise ScenarioError(f"{path}: plugins must be a list of module names or .py paths")
    return [str((path.parent / p).resolve()) if p.endswith(".py") and not Path(p).is_absolute() else p
            for p in plugins]


def resolve_dataset_for(scenario: Scenario, name: str) -> Path:
    """A dataset path relative to the scenario file, else a shipped dataset name."""
    from ..io.readers import resolve_dataset

    local = (scenario.path.parent / name)
    if (local / "dataset.json").is_file():
        return local.resolve()
    return resolve_dataset(name)


def find_scenarios(folder: Path) -> list[Scenario]:
    """Every scenario file of a folder, in the paper's order (``order`` key, then name)."""
    scenarios = [load_scenario(p) for p in sorted(Path(folder).glob("*.toml"))]
    return sorted(scenarios, key=lambda s: (s.order, s.name))
