"""Hypotheses about the published numbers, as data, and the verdicts they give.

Each ``[[hypothesis]]`` of harness/reference/hypotheses.toml has an ``id``, a ``statement``,
``tested_by`` (the scenarios or study whose results test it), ``applies`` (which comparison
rows it may explain: tables, regular expressions on row, column and metric, and the base
verdicts it acts on), an expression ``supported`` and optional ``measured`` expressions
(label -> expression) that compute its outcome from results/ and the published values, and
the verdict a row gets when it is supported (``if_supported``) or refuted (``if_refuted``).
Nothing here knows what any hypothesis says: the outcome is computed, never typed.

Expressions are Python expressions over the names of ``Context.namespace``: the row's
``published``, ``regenerated``, ``sd``, ``exact``, ``identified``, ``unit``, ``table``, ``row``,
``column``, ``metric``, ``n``, and functions reading results (``cell``, ``cells``, ``points``, ``zero_frac``,
``csv``, ``fit``, ``value``, ``same``, ``paper``, ``agrees``). A name whose data is missing
raises ``Missing``: the hypothesis is then untested for that row.
"""

from __future__ import annotations

import ast
import re
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Callable

import numpy as np
import pandas as pd

from ..files import read_toml
from ..paths import REFERENCE_DIR
from .cell_facts import solved_mask, zero_mask

HYPOTHESES_FILE = REFERENCE_DIR / "hypotheses.toml"
CLASSES = ("agrees", "differs_cause_tested", "differs_cause_unknown", "paper_inconsistent", "paper_precision",
           "not_comparable")
#: when several tested hypotheses apply to one row, the first class of this list wins
PRECEDENCE = ("paper_precision", "paper_inconsistent", "differs_cause_tested", "not_comparable",
              "differs_cause_unknown")
#: base verdicts (before hypotheses): the agreement rule's, plus the cell facts'
BASES = ("agrees", "differs", "not_comparable", "mixed", "differs_exact")
_ALLOWED = (ast.Expression, ast.BoolOp, ast.BinOp, ast.UnaryOp, ast.Compare, ast.Call, ast.Name, ast.Load,
            ast.Constant, ast.List, ast.Tuple, ast.IfExp, ast.keyword, ast.GeneratorExp, ast.ListComp,
            ast.comprehension, ast.Store, ast.operator, ast.boolop, ast.cmpop, ast.unaryop, ast.Subscript,
            ast.Slice)


class Missing(Exception):
    """The data an expression needs is not in results/ (the hypothesis is untested there)."""


@dataclass(frozen=True)
class Hypothesis:
    id: str
    statement: str
    tested_by: tuple[str, ...]
    applies: tuple[dict[str, Any], ...]
    supported: str
    measured: tuple[tuple[str, str], ...] = ()
    if_supported: str = "differs_cause_tested"
    if_refuted: str = "differs_cause_unknown"  # "" : a refuted outcome does not count (a reason, not a cause)
    let: tuple[tuple[str, str], ...] = ()  # names bound in order before the other expressions

    def matches(self, row: dict[str, Any], base: str) -> bool:
        """Whether this hypothesis may explain ``row`` (a comparison record) of base verdict ``base``."""
        for sel in self.applies:
            if base not in sel.get("base", ["differs", "mixed"]):
                continue
            if "table" in sel and row["table"] not in sel["table"]:
                continue
            if all(re.fullmatch(sel[k], str(row[k])) for k in ("row", "column", "metric") if k in sel):
                return True
        return False


@dataclass
class Outcome:
    status: str  # supported | refuted | untested
    measured: dict[str, Any] = field(default_factory=dict)
    error: str = ""

    def text(self) -> str:
        nums = "; ".join(f"{k} {_fmt(v)}" for k, v in self.measured.items())
        return f"{self.status}" + (f" ({nums})" if nums else "") + (f" [{self.error}]" if self.error else "")


def _fmt(v: Any) -> str:
    if isinstance(v, (list, tuple, np.ndarray)):
        return "[" + ", ".join(_fmt(x) for x in v) + "]"
    if isinstance(v, (bool, np.bool_)):
        return "yes" if v else "no"
    if isinstance(v, (int, float, np.floating, np.integer)):
        return f"{float(v):.3g}"
    return str(v)


def load_hypotheses(path: Path = HYPOTHESES_FILE) -> tuple[list[Hypothesis], dict[str, Any]]:
    """The hypotheses and the file's other sections (e.g. ``certificate``)."""
    raw = read_toml(path, "hypotheses")
    out, seen = [], set()
    for k, h in enumerate(raw.get("hypothesis", [])):
        where = f"{path}: hypothesis {k + 1} ({h.get('id', '?')})"
        missing = {"id", "statement", "tested_by", "applies", "supported"} - set(h)
        if missing:
            raise ValueError(f"{where}: missing {', '.join(sorted(missing))}")
        for key in ("if_supported", "if_refuted"):
            if h.get(key, "differs_cause_tested") not in (*CLASSES, ""):
                raise ValueError(f"{where}: {key} {h[key]!r} is not one of {', '.join(CLASSES)}")
        if h["id"] in seen:
            raise ValueError(f"{where}: duplicate id")
        seen.add(h["id"])
        for expr in [h["supported"], *h.get("measured", {}).values(), *h.get("let", {}).values()]:
            _parse(expr, where)
        out.append(Hypothesis(h["id"], " ".join(h["statement"].split()), tuple(h["tested_by"]),
                              tuple(h["applies"]), h["supported"], tuple(h.get("measured", {}).items()),
                              h.get("if_supported", "differs_cause_tested"), h.get("if_refuted", "differs_cause_unknown"),
                              tuple(h.get("let", {}).items())))
    return out, {k: v for k, v in raw.items() if k != "hypothesis"}


def _parse(expr: str, where: str) -> ast.Expression:
    try:
        tree = ast.parse(expr, mode="eval")
    except SyntaxError as err:
        raise ValueError(f"{where}: expression {expr!r}: {err.msg}") from None
    for node in ast.walk(tree):
        if not isinstance(node, _ALLOWED) or (isinstance(node, ast.Name) and node.id.startswith("_")):
            raise ValueError(f"{where}: expression {expr!r}: {type(node).__name__} is not allowed")
    return tree


def evaluate(expr: str, names: dict[str, Any]) -> Any:
    """Evaluate one validated expression over ``names`` (no builtins but those given)."""
    code = compile(_parse(expr, "expression"), "<hypothesis>", "eval")
    # the names are globals, so a comprehension inside the expression sees them too
    return eval(code, {**names, "__builtins__": {}})  # noqa: S307 - validated AST, no builtins


def outcome(h: Hypothesis, names: dict[str, Any]) -> Outcome:
    """The hypothesis's outcome for one row (or globally, when ``names`` has no row)."""
    measured: dict[str, Any] = {}
    names = dict(names)
    try:
        for name, expr in h.let:
            names[name] = evaluate(expr, names)
        for label, expr in h.measured:
            measured[label] = evaluate(expr, names)
        ok = evaluate(h.supported, names)
    except Missing as err:
        return Outcome("untested", measured, str(err))
    except (TypeError, ZeroDivisionError, ValueError) as err:
        return Outcome("untested", measured, f"{type(err).__name__}: {err}")
    return Outcome("supported" if bool(ok) else "refuted", measured)


def decide(base: str, row: dict[str, Any], hypotheses: list[Hypothesis],
           names_for: Callable[[dict[str, Any]], dict[str, Any]]) -> tuple[str, list[tuple[Hypothesis, Outcome]]]:
    """(verdict, the tested hypotheses in the order they count) of one row of base verdict ``base``."""
    if base == "agrees":
        return "agrees", []
    names = None
    tested: list[tuple[str, Hypothesis, Outcome]] = []
    for h in hypotheses:
        if not h.matches(row, base):
            continue
        names = names if names is not None else names_for(row)
        o = outcome(h, names)
        if o.status == "supported" or (o.status == "refuted" and h.if_refuted):
            tested.append((h.if_supported if o.status == "supported" else h.if_refuted, h, o))
    if not tested:
        return ("not_comparable" if base == "not_comparable" else "differs_cause_unknown"), []
    tested.sort(key=lambda t: PRECEDENCE.index(t[0]))
    return tested[0][0], [(h, o) for _, h, o in tested]


class Context:
    """The functions an expression may call, over results/, the published values and the comparison."""

    def __init__(self, results: Path, published: dict[str, Any], frame: pd.DataFrame, fits: list[dict[str, Any]],
                 agree: Callable[[float, float, float, str], bool], tables: dict[str, dict[str, Any]] | None = None):
        """``tables``: names each table's rows see (``[tables]`` of the hypotheses file, e.g. its scenario)."""
        self.results, self.published, self.frame, self.fits, self._agree = results, published, frame, fits, agree
        self.tables = tables or {}
        self._csv: dict[str, pd.DataFrame | None] = {}

    def _read(self, rel: str) -> pd.DataFrame:
        if rel not in self._csv:
            path = self.results / rel
            self._csv[rel] = pd.read_csv(path) if path.is_file() else None
        if self._csv[rel] is None:
            raise Missing(f"results/{rel} not found")
        return self._csv[rel]

    def _select(self, rel: str, where: dict[str, Any]) -> pd.DataFrame:
        df = self._read(rel)
        for k, v in where.items():
            if k not in df:
                raise Missing(f"results/{rel} has no column {k!r}")
            df = df[np.isclose(df[k].astype(float), float(v))] if isinstance(v, (int, float)) and not isinstance(
                v, bool) else df[df[k].astype(str) == str(v)]
        if df.empty:
            raise Missing(f"results/{rel}: no row with {where}")
        return df

    def cells(self, scenario: str, metric: str, **where: Any) -> list[float]:
        """Means of ``metric`` over the matching cells of results/<scenario>/aggregate.csv."""
        df = self._select(f"{scenario}/aggregate.csv", where)
        col = f"{metric}_mean"
        if col not in df or df[col].isna().all():
            raise Missing(f"results/{scenario}: no {metric} in {where}")
        return [float(x) for x in df[col] if pd.notna(x)]

    def cell(self, scenario: str, metric: str, **where: Any) -> float:
        vals = self.cells(scenario, metric, **where)
        if len(vals) != 1:
            raise Missing(f"results/{scenario}: {len(vals)} cells match {where}")
        return vals[0]

    def points(self, scenario: str, metric: str, with_forces: bool = False, **where: Any) -> list[float]:
        """``metric`` of every optimal point of the matching cells (results/<scenario>/tidy.csv);
        ``with_forces``: only those whose inferred forces are not all 0."""
        df = self._select(f"{scenario}/tidy.csv", where)
        keep = solved_mask(df) & ~zero_mask(df) if with_forces else solved_mask(df)
        return [float(x) for x in df.loc[keep, metric] if pd.notna(x)]

    def zero_frac(self, scenario: str, **where: Any) -> float:
        """Fraction of the matching optimal points of tidy.csv whose every inferred force is 0."""
        df = self._select(f"{scenario}/tidy.csv", where)
        df = df[solved_mask(df)]
        if df.empty:
            raise Missing(f"results/{scenario}: no optimal point with {where}")
        return float(zero_mask(df).mean())

    def csv(self, rel: str, column: str, **where: Any) -> float:
        """One number of results/<rel> (the first matching row)."""
        return self.values(rel, column, **where)[0]

    def values(self, rel: str, column: str, **where: Any) -> list[float]:
        """Every value of ``column`` in the matching rows of results/<rel>."""
        df = self._select(rel, where)
        if column not in df:
            raise Missing(f"results/{rel} has no column {column!r}")
        return [float(x) for x in df[column]]

    def fit(self, reading: str, key: str) -> float:
        """A coefficient of one reading of the Eq. 28-29 fit (``fit_readings``), by label prefix."""
        for r in self.fits:
            if r["reading"].startswith(reading) and key in r:
                return float(r[key])
        raise Missing(f"no fit reading {reading!r} with {key!r}")

    def value(self, table: str, row: str, column: str, metric: str | None = None, field: str = "regenerated") -> float:
        """A number of the comparison frame (``field``: published, regenerated, regenerated_sd)."""
        f = self.frame
        sel = f[(f["table"] == table) & (f["row"] == row) & (f["column"] == column)]
        if metric is not None:
            sel = sel[sel["metric"] == metric]
        if len(sel) != 1 or pd.isna(sel[field].iloc[0]):
            raise Missing(f"{table} {row} {column} {metric or ''}: no {field}")
        return float(sel[field].iloc[0])

    def paper(self, section: str, row: str, column: str) -> float:
        tab = self.published.get(section, {})
        if row not in tab or column not in tab.get("columns", []):
            raise Missing(f"published {section} {row} {column} not found")
        return float(tab[row][tab["columns"].index(column)])

    def namespace(self, row: dict[str, Any] | None = None) -> dict[str, Any]:
        """The names an expression sees (the row's fields when ``row`` is given)."""
        names: dict[str, Any] = {"cell": self.cell, "cells": self.cells, "points": self.points, "zero_frac": self.zero_frac,
                                 "csv": self.csv, "fit": self.fit, "value": self.value, "paper": self.paper,
                                 "min": min, "max": max, "abs": abs, "any": any, "all": all, "len": len,
                                 "sum": sum, "zip": zip, "float": float, "int": int, "str": str, "values": self.values, "state": _state,
                                 "mean": lambda xs: float(np.mean(_need(xs)))}
        if row is None:
            return names
        unit = "percent" if str(row["metric"]).endswith("percent") else ("deg" if str(row["metric"]).endswith("deg") else "")
        names.update(self.tables.get(row["table"], {}))
        # our metric and the factor to the published unit (f_e is a fraction, published in percent)
        names.update(ours={"percent": "f_e", "deg": "theta_e_deg"}.get(unit, row["metric"]),
                     factor=100.0 if unit == "percent" else 1.0)
        names.update({k: row.get(k) for k in ("table", "row", "column", "metric")})
        names.update(published=row["published"], regenerated=_need(row.get("regenerated"), "regenerated"),
                     sd=row.get("regenerated_sd") if pd.notna(row.get("regenerated_sd")) else 0.0,
                     exact=_need(row.get("exact"), "exact answer"), n=int(row.get("n_replicates") or 0), unit=unit,
                     identified=row.get("identified"),
                     agrees=lambda p, v, s=0.0, u=unit: self._agree(p, v, s, u),
                     same=lambda row_=None, column=None, field="regenerated": self.value(
                         row["table"], row_ or row["row"], column or row["column"], row["metric"], field))
        return names


_STATE = re.compile(r"(uniaxial|triaxial)_(\d+)p(\d+)MPa")


def _state(key: str, unit: str = "pa") -> dict[str, Any]:
    """'uniaxial_0p1MPa' -> {'geometry': 'uniaxial', 'pressure_pa': 1e5} (the published file's state
    keys; ``unit`` "mpa": 'pressure_mpa': 0.1)."""
    m = _STATE.fullmatch(str(key))
    if not m:
        raise Missing(f"{key!r} is not a state key")
    mpa = float(f"{m.group(2)}.{m.group(3)}")
    return {"geometry": m.group(1), **({"pressure_mpa": mpa} if unit == "mpa" else {"pressure_pa": mpa * 1e6})}


class _Lazy:
    """A missing value: any use of it raises Missing (so ``regenerated`` can be named in an
    expression that never reaches it)."""

    def __init__(self, what: str):
        self.what = what

    def _raise(self, *a: Any, **k: Any) -> Any:
        raise Missing(f"no {self.what}")

    __float__ = __add__ = __radd__ = __sub__ = __rsub__ = __mul__ = __rmul__ = __truediv__ = _raise
    __rtruediv__ = __lt__ = __le__ = __gt__ = __ge__ = __neg__ = __abs__ = __bool__ = _raise


def _need(v: Any, what: str = "value") -> Any:
    if v is None or (isinstance(v, float) and not np.isfinite(v)):
        return _Lazy(what)
    if isinstance(v, list) and not v:
        raise Missing(f"no {what}")
    return v
