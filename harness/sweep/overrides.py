"""``--set KEY=VALUE`` overrides of a scenario's settings, for ``harness run`` and ``harness compare``.

A key is a dotted path into the scenario table: ``seed``, ``replicates``,
``<table>.<field>`` (the evaluator's settings table and a field it declares, else one of
the file's own keys of that table) or ``sweep.<axis>`` (an axis the file already has; the
value is a list). The value is read as a TOML value (``1e-4``, ``true``, ``[0.1, 1.0]``,
``"osqp"``); text that is not TOML is taken as a string (``osqp``). A settings override
applies to every point: it also replaces the same key where a case sets it. Unknown keys are an error naming the allowed ones.
"""

from __future__ import annotations

import copy
import difflib
import tomllib
from typing import Any

from ..errors import UserError
from ..registry import EVALUATORS
from .spec import Scenario, parse_scenario

_TOP = ("seed", "replicates")


def parse_assignment(text: str) -> tuple[str, Any]:
    """``"seed=3"`` -> ``("seed", 3)``, ``"<table>.tol=1e-4"`` -> ``("<table>.tol", 1e-4)``."""
    key, sep, value = text.partition("=")
    key = key.strip()
    if not sep or not key or not value.strip():
        raise UserError(f"--set {text!r}: expected KEY=VALUE, e.g. --set seed=3 or --set sweep.x=[1, 2]")
    try:
        parsed = tomllib.loads(f"v = {value.strip()}")["v"]
    except tomllib.TOMLDecodeError:
        parsed = value.strip()
    return key, parsed


def allowed_keys(scenario: Scenario) -> list[str]:
    """The dotted keys ``--set`` accepts for this scenario."""
    fields = _fields(scenario)
    names = list(fields) if fields is not None else sorted(scenario.settings)
    return [*_TOP, *(f"{scenario.table}.{k}" for k in names), *(f"sweep.{a}" for a in scenario.sweep)]


def _fields(scenario: Scenario) -> dict[str, Any] | None:
    """{setting: default} the scenario's evaluator declares (None: it declares none)."""
    return EVALUATORS.get(scenario.evaluator).capabilities["fields"]


def _check(scenario: Scenario, key: str, value: Any) -> None:
    allowed = allowed_keys(scenario)
    if key not in allowed:
        close = difflib.get_close_matches(key, allowed, n=3)
        hint = f" (did you mean {', '.join(close)}?)" if close else ""
        raise UserError(f"--set {key}: not a setting of scenario {scenario.name}{hint}; allowed: {', '.join(allowed)}")
    if key in _TOP and (not isinstance(value, int) or isinstance(value, bool)):
        raise UserError(f"--set {key}={value!r}: an integer is expected")
    if key.startswith("sweep.") and (not isinstance(value, list) or not value):
        raise UserError(f"--set {key}={value!r}: a non-empty list is expected, e.g. {key}=[0.1, 1.0]")
    fields = _fields(scenario)
    if key.startswith(f"{scenario.table}.") and fields is not None:
        default = fields[key.split(".", 1)[1]]
        numeric = isinstance(default, (int, float)) and not isinstance(default, bool)
        if numeric and (isinstance(value, (str, bool)) or not isinstance(value, (int, float))):
            raise UserError(f"--set {key}={value!r}: a number is expected (default {default!r})")


def apply_overrides(scenario: Scenario, assignments: list[tuple[str, Any]]) -> Scenario:
    """A copy of ``scenario`` with the assignments applied, re-validated as a scenario file."""
    if not assignments:
        return scenario
    raw = copy.deepcopy(scenario.raw)
    for key, value in assignments:
        _check(scenario, key, value)
        section, _, field = key.partition(".")
        if not field:
            raw[section] = value
            continue
        raw.setdefault(section, {})[field] = value
        if section == scenario.table:
            for cases in raw.get("cases", {}).values():
                for case in cases:
                    if field in case.get(section, {}):
                        case[section][field] = value
    return parse_scenario(raw, scenario.path)


def describe(assignments: list[tuple[str, Any]]) -> str:
    """``seed=3, sweep.x=[1, 2]`` (for messages)."""
    return ", ".join(f"{k}={v!r}" if isinstance(v, str) else f"{k}={v}" for k, v in assignments)
