"""``--set KEY=VALUE`` overrides of a scenario's settings, for ``harness run`` and ``harness compare``.

A key is a dotted path into the scenario table: ``seed``, ``replicates``,
``inference.<field>`` (a field of ``InferenceSettings`` for the default evaluator; the
file's own inference keys for a custom one) or ``sweep.<axis>`` (an axis the file already
has; the value is a list). The value is read as a TOML value (``1e-4``, ``true``,
``[0.1, 1.0]``, ``"osqp"``); text that is not TOML is taken as a string (``osqp``).
An inference override applies to every point: it also replaces the same key where a case
sets it. Unknown keys are an error naming the allowed ones.
"""

from __future__ import annotations

import copy
import dataclasses
import difflib
import tomllib
from typing import Any

from ..errors import UserError
from .spec import Scenario, parse_scenario

_TOP = ("seed", "replicates")


def parse_assignment(text: str) -> tuple[str, Any]:
    """``"inference.tol=1e-4"`` -> ``("inference.tol", 1e-4)``."""
    key, sep, value = text.partition("=")
    key = key.strip()
    if not sep or not key or not value.strip():
        raise UserError(f"--set {text!r}: expected KEY=VALUE, e.g. --set inference.tol=1e-4")
    try:
        parsed = tomllib.loads(f"v = {value.strip()}")["v"]
    except tomllib.TOMLDecodeError:
        parsed = value.strip()
    return key, parsed


def allowed_keys(scenario: Scenario) -> list[str]:
    """The dotted keys ``--set`` accepts for this scenario."""
    if scenario.evaluator == "inference":
        from ..inference import InferenceSettings

        inference = [f.name for f in dataclasses.fields(InferenceSettings)]
    else:
        inference = sorted(scenario.inference)
    return [*_TOP, *(f"inference.{k}" for k in inference), *(f"sweep.{a}" for a in scenario.sweep)]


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
    if key.startswith("inference.") and scenario.evaluator == "inference":
        from ..inference import InferenceSettings

        field = key.split(".", 1)[1]
        default = {f.name: f.default for f in dataclasses.fields(InferenceSettings)}[field]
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
        if section == "inference":
            for cases in raw.get("cases", {}).values():
                for case in cases:
                    if field in case.get("inference", {}):
                        case["inference"][field] = value
    return parse_scenario(raw, scenario.path)


def describe(assignments: list[tuple[str, Any]]) -> str:
    """``inference.tol=0.0001, seed=3`` (for messages)."""
    return ", ".join(f"{k}={v!r}" if isinstance(v, str) else f"{k}={v}" for k, v in assignments)
