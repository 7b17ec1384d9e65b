"""The paper's tables of per-case numbers on scenario cells, and the transcribed published values.

A scenario whose ``outputs.table.published`` names a section of
harness/reference/published_values.toml maps its case labels onto the paper's rows and columns
by the ``published`` key of each case (see scenarios/table07.toml).
"""

from __future__ import annotations

import logging
from pathlib import Path
from typing import Any

from ..files import read_toml
from ..paths import REFERENCE_DIR
from ..sweep.spec import Scenario

log = logging.getLogger(__name__)

PUBLISHED_FILE = REFERENCE_DIR / "published_values.toml"
#: our metric -> (suffix of the published column, factor from our unit to the paper's, unit)
TABLE_METRICS = {"f_e": ("f_e", 100.0, "percent"), "theta_e_deg": ("theta_e", 1.0, "deg")}


def load_published(path: Path = PUBLISHED_FILE) -> dict[str, Any]:
    """The transcribed published values (the project's copy, with its citation header)."""
    return read_toml(path, "published values")


def _published_keys(scenario: Scenario, axes: list[str]) -> list[dict[str, str]] | None:
    """For one axis list (the table's rows or columns), label -> published key; None if absent."""
    if len(axes) != 1 or axes[0] not in scenario.cases:
        return None
    keys = {c["label"]: c["published"] for c in scenario.cases[axes[0]] if "published" in c}
    return [keys] if keys else None


def table_mapping(scenario: Scenario) -> tuple[str, str, str, dict[str, str], dict[str, str]] | None:
    """(published table, row axis, column axis, row label -> key, column label -> key)."""
    spec = scenario.outputs.get("table") or {}
    name = spec.get("published")
    if not name:
        return None
    rows, cols = list(spec.get("rows", [])), list(spec.get("columns", []))
    rk, ck = _published_keys(scenario, rows), _published_keys(scenario, cols)
    if rk is None or ck is None:
        log.warning("%s: outputs.table.published needs one row and one column case axis with 'published' keys",
                    scenario.path)
        return None
    return name, rows[0], cols[0], rk[0], ck[0]


def pivot_published(scenario: Scenario, published: dict[str, Any] | None = None) -> dict[tuple, float]:
    """(row labels, column labels, our metric) -> the published value in the table's display unit."""
    mapping = table_mapping(scenario)
    if mapping is None:
        return {}
    name, _, _, rows, cols = mapping
    table = (published or load_published()).get(name, {})
    out = {}
    for rlabel, rkey in rows.items():
        values = table.get(rkey)
        if values is None:
            continue
        for clabel, ckey in cols.items():
            for metric, (suffix, _, _) in TABLE_METRICS.items():
                col = f"{ckey}_{suffix}"
                if col in table["columns"]:
                    out[((rlabel,), (clabel,), metric)] = float(values[table["columns"].index(col)])
    return out


