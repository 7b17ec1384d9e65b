"""What the points of one published cell are, from its scenario's tidy.csv (spec section 7a).

``cell_facts`` says whether a cell's replicates differ in kind (optimal with forces, optimal
with every force 0, not optimal), whether the method's exact answer is known (certified: the
true forces are feasible and attain the optimum) and what it is, whether the optimum pins the
forces (identified) and how far the metric moves over the optimal set (spread). It reads the
per-point columns ``certified``, ``identified``, ``exact_<metric>`` and ``spread_<metric>``
when tidy.csv has them; without them it falls back on the chain (the steps under which the
true forces stay an exact optimum, ``[certificate] steps`` of harness/reference/hypotheses.toml)
and on counting equations against unknowns.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
import pandas as pd

#: statuses that count as a solved point (harness.report.outputs.OPTIMAL)
SOLVED = ("optimal", "ok")


@dataclass
class CellFacts:
    """Facts of one cell; values in the published unit (the caller's factor applied)."""

    kinds: dict[str, int] = field(default_factory=dict)  # kind -> number of replicates
    certified: bool | None = None
    identified: bool | None = None
    exact: float | None = None
    spread: float | None = None
    source: str = ""  # how certified/identified were decided

    @property
    def mixed(self) -> bool:
        """The replicates differ in kind (no sd-based verdict)."""
        return sum(1 for v in self.kinds.values() if v) > 1


def _steps(chain: str) -> set[str]:
    return {s.split("(")[0].strip() for s in str(chain).split("->")}


def solved_mask(pts: pd.DataFrame) -> pd.Series:
    """Points whose solve counts (optimal)."""
    return pts["in_means"].astype(bool) if "in_means" in pts else pts["status"].isin(SOLVED)


def zero_mask(pts: pd.DataFrame) -> pd.Series:
    """Points whose every inferred force is 0: flagged degenerate by the solve, or every contact
    below the zeroed threshold (a solve can end a hair above the solver's own zero)."""
    zero = pts.get("zeroed_fraction", pd.Series(0.0, index=pts.index)).fillna(0) >= 0.999
    if "degenerate" in pts:
        zero = zero | pts["degenerate"].astype(bool)
    return zero


def _kinds(pts: pd.DataFrame) -> dict[str, int]:
    solved, zero = solved_mask(pts), zero_mask(pts)
    return {"with forces": int((solved & ~zero).sum()), "f = 0": int((solved & zero).sum()),
            "not optimal": int((~solved).sum())}


def _flags(pts: pd.DataFrame, column: str) -> bool | None:
    """A per-point True/False/empty column over the cell: False if any point is False, True if
    every tested point is True, None if the column is absent or no point was tested."""
    if column not in pts:
        return None
    tested = pts[column].dropna()
    if tested.empty:
        return None
    values = tested.map(lambda v: str(v).strip().lower() in ("true", "1", "1.0"))
    return bool(values.all())


def _identified_by_count(pts: pd.DataFrame) -> bool | None:
    """Equations (6 balance + 6 stress rows per particle with a stress) >= 3 unknowns per contact:
    necessary for a unique optimum (an upper bound on the unknowns, so a conservative test)."""
    if not {"n_particles", "n_contacts"} <= set(pts.columns):
        return None
    withheld = pts["n_withheld"].fillna(0) if "n_withheld" in pts else 0
    eq = 12 * pts["n_particles"] - 6 * withheld
    return bool((eq >= 3 * pts["n_contacts"]).all())


def cell_facts(tidy: pd.DataFrame | None, where: dict[str, str], metric: str, factor: float,
               certifying_steps: set[str]) -> CellFacts:
    """Facts of the cell ``where`` (axis -> label) of a scenario's tidy frame."""
    if tidy is None or not set(where) <= set(tidy.columns):
        return CellFacts(source="no tidy.csv")
    pts = tidy[np.logical_and.reduce([tidy[k] == v for k, v in where.items()])]
    if pts.empty:
        return CellFacts(source="no points")
    facts = CellFacts(kinds=_kinds(pts))
    certified = _flags(pts, "certified")
    if certified is not None:
        facts.certified, facts.source = certified, "certified column"
    elif "chain" in pts:
        facts.certified = all(_steps(c) <= certifying_steps for c in pts["chain"])
        facts.source = "chain: exact stresses, every true contact"
    identified = _flags(pts, "identified")
    if identified is not None:
        facts.identified, facts.source = identified, facts.source + "; identified column"
    else:
        facts.identified = _identified_by_count(pts)
        facts.source += "; identified: equations >= 3 per contact"
    if facts.certified:
        col = f"exact_{metric}"
        facts.exact = float(pts[col].mean()) * factor if col in pts and pts[col].notna().any() else 0.0
    col = f"spread_{metric}"
    if col in pts and pts[col].notna().any():
        facts.spread = float(pts[col].max()) * factor
    return facts
