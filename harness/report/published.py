"""Every number Lee & Hurley (2022) published, beside the regenerated one, with a verdict.

The published values live in ``harness/reference/published_values.toml``; they are never an
input to a computation. ``comparison_frame`` reads results/ only (aggregate.csv, tidy.csv,
checks, table04.csv of each scenario), so a regeneration refreshes it; it gives one row per
published number (``COLUMNS``). Each row first gets a base verdict from the agreement rule
(``RULE``) and the facts of its cell (harness.report.cell_facts): where the method's exact
answer is known the paper is compared with it, a cell whose replicates differ in kind gets no
sd-based verdict. Every row that does not agree is then given a class by the hypotheses of
harness/reference/hypotheses.toml (harness.report.hypotheses), whose outcomes are computed
from results/: ``verdict`` in ``VERDICTS``, ``hypothesis`` the ids that were tested.

Paper tables are mapped onto scenario cells by the ``published`` key of the case tables of
the scenario whose ``outputs.table.published`` names them (see scenarios/table07.toml).
"""

from __future__ import annotations

import json
import logging
import math
import re
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd

from ..sweep.spec import Scenario, find_scenarios
from .cell_facts import CellFacts, cell_facts
from .paper_tables import TABLE_METRICS, load_published, table_mapping
from .hypotheses import CLASSES, Context, decide, load_hypotheses

log = logging.getLogger(__name__)

COLUMNS = ["table", "row", "column", "metric", "published", "regenerated", "regenerated_sd", "n_replicates",
           "abs_diff", "rel_diff", "exact", "identified", "verdict", "hypothesis", "cause", "note"]
VERDICTS = CLASSES
#: absolute floor of the agreement tolerance per published unit
FLOORS = {"percent": 0.5, "deg": 0.5}
REL_TOL, K_SD = 0.15, 3.0
RULE = ("agrees when |regenerated - published| <= max(3 sd, 15 % of |published|, floor) + spread, sd the spread "
        "over replicates (0 for a deterministic cell), floor 0.5 percentage point for f_e (%) and 0.5 deg for "
        "theta_e, 0 for every other quantity, spread how far the metric moves over the optimal set where the "
        "optimum does not pin the forces; where the method's exact answer is known (exact stresses: the true "
        "forces attain the optimum) the paper is compared with that answer; a cell whose replicates differ in "
        "kind (some f = 0 or not optimal) gets no sd-based verdict; every other verdict is the class of the "
        "tested hypotheses (harness/reference/hypotheses.toml)")
#: the paper's tables of per-case numbers (the scenario files name them in outputs.table.published)
PAPER_TABLES = {"table_VII": "Table VII", "table_VIII": "Table VIII", "table_IX": "Table IX",
                "table_X": "Table X", "table_XI": "Table XI"}
#: qualitative claims -> the scenarios whose [[expect]] checks test them (fig07, fig09 and fig17
#: are measured directly instead: ``_fig07``, ``_fig09``, ``_fig17``)
CLAIM_SCENARIOS = {"fig05": ["fig05"], "fig10": ["fig10"], "fig11_12": ["fig11", "fig12"], "fig13": ["fig13"],
                   "fig14": ["fig14"], "fig15": ["fig15"]}
#: the numbers inside the qualitative claims that are measured directly
FIG07_SD, FIG09_RANGE, FIG17_A_MAX = 1.2, (1.0, 2.0), 10.0


def tolerance(published: float, sd: float, unit: str, spread: float | None = None) -> float:
    """Half-width of the agreement band of one published number (``RULE``)."""
    sd = sd if sd is not None and np.isfinite(sd) else 0.0
    extra = spread if spread is not None and np.isfinite(spread) else 0.0
    return max(K_SD * sd, REL_TOL * abs(published), FLOORS.get(unit, 0.0)) + extra


def verdict(published: float, regenerated: float | None, sd: float | None, unit: str,
            spread: float | None = None) -> str:
    """The agreement rule alone: agrees, differs or not_comparable."""
    if regenerated is None or not np.isfinite(regenerated):
        return "not_comparable"
    return "agrees" if abs(regenerated - published) <= tolerance(published, sd, unit, spread) else "differs"


def agrees(published: float, value: float, sd: float = 0.0, unit: str = "") -> bool:
    """``verdict(...) == "agrees"`` for expressions (harness.report.hypotheses)."""
    return verdict(published, float(value), sd, unit) == "agrees"


@dataclass
class Row:
    table: str
    row: str
    column: str
    metric: str
    published: float
    regenerated: float | None = None
    regenerated_sd: float | None = None
    n_replicates: int = 0
    note: str = ""
    unit: str = ""
    verdict: str = ""  # a base verdict set by a direct measurement (claims); else the rule's
    facts: CellFacts | None = None

    def base(self) -> str:
        """The verdict before hypotheses (harness.report.hypotheses.BASES)."""
        f = self.facts
        if f is not None and f.certified and f.identified and f.exact is not None:
            return "agrees" if abs(f.exact - self.published) <= tolerance(self.published, 0.0, self.unit) \
                else "differs_exact"
        if self.verdict:
            return self.verdict
        if f is not None and f.mixed:
            return "mixed"
        if f is not None and f.identified is False and f.spread is None and not f.certified:
            return "not_comparable"
        return verdict(self.published, self.regenerated, self.regenerated_sd, self.unit, f.spread if f else None)

    def record(self) -> dict[str, Any]:
        reg = self.regenerated if self.regenerated is not None and np.isfinite(self.regenerated) else None
        diff = None if reg is None else reg - self.published
        rel = None if diff is None or self.published == 0 else diff / abs(self.published)
        f = self.facts
        exact = f.exact if f is not None and f.certified and f.identified else None
        kinds = f.kinds if f is not None else {}
        return {"table": self.table, "row": self.row, "column": self.column, "metric": self.metric,
                "published": self.published, "regenerated": reg, "regenerated_sd": self.regenerated_sd,
                "n_replicates": self.n_replicates, "abs_diff": None if diff is None else abs(diff),
                "rel_diff": rel, "exact": exact, "identified": None if f is None else f.identified,
                "verdict": self.base(), "hypothesis": "", "cause": "", "note": self.note,
                "kinds": kinds}


# ---- paper tables on scenario cells -----------------------------------------------------

def _read_csv(path: Path) -> pd.DataFrame | None:
    return pd.read_csv(path) if path.is_file() else None


def _cell_row(row: Row, cell: pd.Series | None, metric: str, factor: float, missing: str) -> Row:
    """Fill the regenerated side of ``row`` from an aggregate.csv row."""
    if cell is None:
        row.note = missing
        return row
    n = int(cell.get("n_replicates", 0))
    row.n_replicates = n
    excluded = cell.get("excluded")
    notes = [f"{excluded} excluded"] if isinstance(excluded, str) and excluded else []
    if n == 0:
        row.note = "; ".join(notes + ["no optimal point"])
        return row
    mean, sd = cell.get(f"{metric}_mean"), cell.get(f"{metric}_sd")
    per_metric = cell.get(f"{metric}_n")  # how many averaged points have this metric (aggregate.csv)
    if per_metric is not None and not pd.isna(per_metric):
        row.n_replicates = int(per_metric)
    row.regenerated = None if mean is None or pd.isna(mean) else float(mean) * factor
    row.regenerated_sd = 0.0 if sd is None or pd.isna(sd) else float(sd) * factor
    zeroed = cell.get("zeroed_fraction_mean")
    if zeroed is not None and not pd.isna(zeroed) and zeroed >= 0.999:
        notes.append("every inferred force is 0 (degenerate optimum)")
    row.note = "; ".join(notes)
    return row


def paper_table_rows(name: str, table: dict[str, Any], scenario: Scenario | None, results: Path,
                     certifying: set[str] = frozenset()) -> list[Row]:
    """One Row per number of a paper table (VII-XI), regenerated from its scenario's aggregate.csv,
    with the facts of its cell from tidy.csv (``certifying``: the chain steps that keep the true
    forces an exact optimum)."""
    title = PAPER_TABLES[name]
    agg = _read_csv(results / scenario.name / "aggregate.csv") if scenario else None
    tidy = _read_csv(results / scenario.name / "tidy.csv") if scenario else None
    labels: dict[tuple[str, str], dict[str, str]] = {}
    mapping = table_mapping(scenario) if scenario else None
    index: dict[tuple[str, str], pd.Series] = {}
    where = f"results/{scenario.name}/aggregate.csv" if scenario else f"no scenario file names {name}"
    if agg is not None and mapping and not {mapping[1], mapping[2]} <= set(agg.columns):
        where += f" has no columns {mapping[1]!r} and {mapping[2]!r}: older than the scenario file"
        agg = None
    if agg is not None and mapping:
        _, raxis, caxis, rmap, cmap = mapping
        for _, r in agg.iterrows():
            if r[raxis] in rmap and r[caxis] in cmap:
                index[(rmap[r[raxis]], cmap[r[caxis]])] = r
                labels[(rmap[r[raxis]], cmap[r[caxis]])] = {raxis: r[raxis], caxis: r[caxis]}
    out = []
    by_suffix = {v[0]: (k, v[1], v[2]) for k, v in TABLE_METRICS.items()}
    for rkey, values in table.items():
        if rkey == "columns":
            continue
        for col, value in zip(table["columns"], values):
            suffix = "f_e" if col.endswith("_f_e") else "theta_e"
            ckey = col[: -len(suffix) - 1]
            metric, factor, unit = by_suffix[suffix]
            row = Row(title, rkey, ckey, f"{suffix}_{'percent' if unit == 'percent' else 'deg'}", float(value),
                      unit=unit)
            out.append(_cell_row(row, index.get((rkey, ckey)), metric, factor, f"not regenerated ({where})"))
            if (rkey, ckey) in labels:
                row.facts = cell_facts(tidy, labels[(rkey, ckey)], metric, factor, set(certifying))
    return out


# ---- Table IV, Section III C, Table VI --------------------------------------------------

_STATE = re.compile(r"(uniaxial|triaxial)_(\d+)p(\d+)MPa")


def table_iv_rows(table: dict[str, Any], results: Path) -> list[Row]:
    dem = _read_csv(results / "table04" / "table04.csv")
    out = []
    for key, values in table.items():
        if key == "columns":
            continue
        m = _STATE.fullmatch(key)
        geometry, p_mpa = m.group(1), float(f"{m.group(2)}.{m.group(3)}")
        cell = None
        if dem is not None:
            sel = dem[(dem["geometry"] == geometry) & np.isclose(dem["pressure_mpa"], p_mpa)]
            cell = sel.iloc[0] if len(sel) else None
        for col, value in zip(table["columns"], values):
            row = Row("Table IV", key, col, col, float(value), unit="")
            if cell is None or col not in cell:
                row.note = "not regenerated (results/table04/table04.csv)"
            else:
                row.regenerated, row.regenerated_sd, row.n_replicates = float(cell[col]), 0.0, 1
                row.note = "one DEM packing per state (no replicate spread)"
            out.append(row)
    return out


def section_iiic_rows(section: dict[str, Any], results: Path) -> list[Row]:
    """Equations (12 per particle) and unknowns (3 per contact) of the two 0.1 MPa packings."""
    dem = _read_csv(results / "table04" / "table04.csv")
    sel = dem[np.isclose(dem["pressure_mpa"], 0.1)] if dem is not None else None
    have = sel is not None and len(sel) > 0
    eq = Row("Section III C", "0.1 MPa packings", "equations", "n_equations", float(section["equations"]))
    lo, hi = (float(v) for v in section["unknowns_range"])
    u_lo = Row("Section III C", "0.1 MPa packings", "unknowns (min)", "n_unknowns", lo)
    u_hi = Row("Section III C", "0.1 MPa packings", "unknowns (max)", "n_unknowns", hi)
    if not have:
        for r in (eq, u_lo, u_hi):
            r.note = "not regenerated (results/table04/table04.csv)"
        return [eq, u_lo, u_hi]
    eq.regenerated, eq.regenerated_sd, eq.n_replicates = float(12 * sel["n_particles"].max()), 0.0, 1
    eq.note = "6 balance + 6 stress rows per particle"
    unknowns = 3 * sel["n_contacts"]
    for r, v in ((u_lo, unknowns.min()), (u_hi, unknowns.max())):
        r.regenerated, r.regenerated_sd, r.n_replicates = float(v), 0.0, 1
        r.note = ("3 per contact, wall contacts included, over the uniaxial and triaxial packings (our problem "
                  "gives the frictionless wall contacts 1 unknown)")
    return [eq, u_lo, u_hi]


def table_vi_rows(table: dict[str, Any], results: Path) -> list[Row]:
    agg = _read_csv(results / "table06" / "aggregate.csv")
    if agg is not None and "geometry" in agg:
        agg = agg[agg["geometry"] == "uniaxial"]
    cols = table["columns"]
    metrics = {"n_virtual": ("n_virtual", 1.0, ""), "f_e_percent": ("f_e", 100.0, "percent"),
               "theta_e_deg": ("theta_e_deg", 1.0, "deg")}
    out = []
    for values in table["rows"]:
        n_r = float(values[0])
        cell = None
        if agg is not None:
            sel = agg[np.isclose(agg["n_r"], n_r)]
            cell = sel.iloc[0] if len(sel) else None
        for col, value in zip(cols[1:], values[1:]):
            metric, factor, unit = metrics[col]
            row = Row("Table VI", f"n_r = {n_r:g}", col, col, float(value), unit=unit)
            out.append(_cell_row(row, cell, metric, factor, "not regenerated (results/table06/aggregate.csv)"))
    return out


# ---- Eqs. 28-29 and the qualitative claims ----------------------------------------------

def through_origin_slope(A: np.ndarray, y: np.ndarray) -> tuple[float, float]:
    """Least-squares a of y = a A, with its 1-sigma standard error."""
    a = float(A @ y / (A @ A))
    dof = max(len(A) - 1, 1)
    se = float(np.sqrt(np.sum((y - a * A) ** 2) / dof / (A @ A)))
    return a, se


def theta_fit(A: np.ndarray, theta: np.ndarray) -> dict[str, float] | None:
    """theta = b - c / (A + d) by least squares (b, c, d >= 0), with 1-sigma errors; None if it fails."""
    from scipy.optimize import curve_fit

    if len(A) < 4:
        return None
    try:
        p, cov = curve_fit(lambda x, b, c, d: b - c / (x + d), A, theta,
                           p0=[float(theta.max()) * 1.1, float(theta.max()), 1.0],
                           bounds=([0, 0, 0], [180, np.inf, np.inf]), maxfev=20000)
    except (RuntimeError, ValueError):
        return None
    sd = np.sqrt(np.diag(cov))
    return {"b": float(p[0]), "c": float(p[1]), "d": float(p[2]),
            "b_sd": float(sd[0]), "c_sd": float(sd[1]), "d_sd": float(sd[2])}


def regression_points(results: Path) -> pd.DataFrame | None:
    """The optimal points of the Fig. 17 sweep (results/fig17/tidy.csv)."""
    tidy = _read_csv(results / "fig17" / "tidy.csv")
    if tidy is None:
        return None
    keep = tidy["in_means"].astype(bool) if "in_means" in tidy else tidy["ok"].astype(bool)
    return tidy[keep]


def regression_rows(reg: dict[str, Any], results: Path) -> list[Row]:
    """Eq. 28 (f_e = a A) and Eq. 29 (theta_e = b - c / (A + d)) refitted on every Fig. 17 point, on A_true."""
    a_pub = float(re.match(r"\s*([0-9.]+)\s*\*\s*A", reg["f_e"]).group(1))
    b_pub, c_pub, d_pub = (float(x) for x in re.fullmatch(
        r"\s*([0-9.]+)\s*-\s*([0-9.]+)\s*/\s*\(A\s*\+\s*([0-9.]+)\)\s*", reg["theta_e"]).groups())
    rows = [Row("Eq. 28", "f_e = a A", "a", "a", a_pub), Row("Eq. 29", "theta_e = b - c/(A + d)", "b", "b", b_pub),
            Row("Eq. 29", "theta_e = b - c/(A + d)", "c", "c", c_pub),
            Row("Eq. 29", "theta_e = b - c/(A + d)", "d", "d", d_pub)]
    pts = regression_points(results)
    if pts is None or pts.empty:
        for r in rows:
            r.note = "not regenerated (results/fig17/tidy.csv)"
        return rows
    A, fe, th = (pts[c].to_numpy(float) for c in ("A_true", "f_e", "theta_e_deg"))
    a, a_se = through_origin_slope(A, fe)
    rows[0].regenerated, rows[0].regenerated_sd, rows[0].n_replicates = a, a_se, len(A)
    note = (f"least squares over all {len(A)} optimal points of results/fig17 (A = {A.min():.2g} to "
            f"{A.max():.3g}, A from the exact stresses); sd = the fit's standard error")
    rows[0].note = note
    fit = theta_fit(A, th)
    for r, k in zip(rows[1:], "bcd"):
        if fit is None:
            r.note = "the fit did not converge"
            continue
        r.regenerated, r.regenerated_sd, r.n_replicates, r.note = fit[k], fit[f"{k}_sd"], len(A), note
    return rows


def _fig07(text: str, results: Path) -> Row:
    """'Signed normalised errors: zero-mean Gaussian, sd about 1.2': the fitted sd per state.

    Normalised by <|f_GT|> (spec section 7) the sd moves 5x with P, so no single 1.2 can hold;
    normalised by the mean error magnitude f_e it is the shape constant of the distribution
    (sqrt(pi/2) = 1.25 for a Gaussian). The row reports the latter and the note both."""
    row = Row("qualitative", "fig07", "sd of the signed errors / f_e", "gaussian_sd_over_f_e", FIG07_SD)
    prov, agg = results / "fig07" / "provenance.json", _read_csv(results / "fig07" / "aggregate.csv")
    sds = json.loads(prov.read_text()).get("extras", {}).get("f_se_norm_gaussian_sd") if prov.is_file() else None
    if not sds or agg is None:
        row.note = f"{text} — not regenerated (results/fig07)"
        return row
    ratios, raw = [], []
    for _, r in agg.iterrows():
        key = f"{r['geometry']}, {r['pressure_pa']:g}"
        if key in sds and r["f_e_mean"] > 0:
            ratios.append(sds[key] / r["f_e_mean"])
            raw.append(sds[key])
    if not ratios:
        row.note = f"{text} — no state of results/fig07 has a Gaussian fit"
        return row
    row.regenerated, row.regenerated_sd, row.n_replicates = float(np.mean(ratios)), float(np.std(ratios, ddof=1)) \
        if len(ratios) > 1 else 0.0, len(ratios)
    row.note = (f"{text} — Gaussian sd of f_se/<|f_GT|> per state: {min(raw):.3g} to {max(raw):.3g} (moves with P); "
                f"divided by the state's f_e: {min(ratios):.3g} to {max(ratios):.3g} (a Gaussian gives sqrt(pi/2) = 1.25)")
    return row


def _fig09(text: str, results: Path) -> Row:
    """'Stress errors slightly above f_e (factor 1-2)': sigma_e (mean of the 6 components) / f_e per state."""
    lo, hi = FIG09_RANGE
    row = Row("qualitative", "fig09", "sigma_e / f_e", "ratio", math.nan, unit="")
    agg = _read_csv(results / "fig09" / "aggregate.csv")
    comps = [f"sigma_e_{c}_mean" for c in ("11", "22", "33", "23", "13", "12")]
    if agg is None or not set(comps) <= set(agg.columns):
        row.verdict, row.note = "not_comparable", f"{text} — not regenerated (results/fig09)"
        return row
    ratio = agg[comps].mean(axis=1) / agg["f_e_mean"]
    row.regenerated, row.regenerated_sd, row.n_replicates = float(ratio.mean()), None, len(ratio)
    inside = ratio.between(lo, hi)
    row.verdict = "agrees" if inside.all() else "differs"
    row.note = (f"{text} — mean over the 6 Voigt components of sigma_e divided by f_e, per state: "
                f"{ratio.min():.3g} to {ratio.max():.3g} ({int(inside.sum())} of {len(ratio)} states within "
                f"[{lo:g}, {hi:g}]); diagonal components alone: "
                f"{(agg[comps[:3]].mean(axis=1) / agg['f_e_mean']).min():.3g} to "
                f"{(agg[comps[:3]].mean(axis=1) / agg['f_e_mean']).max():.3g}")
    return row


def _fig17(text: str, results: Path) -> Row:
    """'Monte-Carlo and regression estimates agree up to A = 10': results/measured_validation/validation.csv."""
    row = Row("qualitative", "fig17", "regression f_e / Monte-Carlo f_e, A <= 10", "ratio", 1.0, unit="")
    val = _read_csv(results / "measured_validation" / "validation.csv")
    if val is None or not {"A", "f_e_mc", "f_e_reg"} <= set(val.columns):
        row.note = f"{text} — not regenerated (results/measured_validation/validation.csv)"
        return row
    sel = val[(val["A"] <= FIG17_A_MAX) & (val["f_e_mc"] > 0)]
    ratio = sel["f_e_reg"] / sel["f_e_mc"]
    # a spread over states, not a replicate sd (it is in the note): no sd, so no 3-sd band
    row.regenerated, row.regenerated_sd, row.n_replicates = float(ratio.mean()), None, len(ratio)
    # a spread over states, not over replicates: every state must agree on its own
    worst = float(np.max(np.abs(ratio - 1.0))) if len(ratio) else math.nan
    row.verdict = "not_comparable" if not len(ratio) else ("agrees" if worst <= REL_TOL else "differs")
    row.note = (f"{text} — over {len(ratio)} states with A <= {FIG17_A_MAX:g}, regression / Monte-Carlo f_e from "
                f"{ratio.min():.3g} to {ratio.max():.3g} (agrees only if every state is within {REL_TOL:.0%}; "
                "regression as harness infer-measured computes it)")
    return row


def _checks(name: str, results: Path, scenarios: dict[str, Scenario]) -> list[dict[str, Any]]:
    """The [[expect]] checks of one scenario, evaluated on its committed aggregate.csv with the
    scenario file as it is now (so a corrected check needs no re-run); checks.json without one."""
    from .outputs import evaluate_checks

    agg = _read_csv(results / name / "aggregate.csv")
    if agg is not None and name in scenarios:
        try:
            return evaluate_checks(agg, scenarios[name])
        except KeyError as err:  # an aggregate older than the scenario's axes
            log.warning("%s: checks not evaluated on aggregate.csv (%s); using checks.json", name, err)
    path = results / name / "checks.json"
    return json.loads(path.read_text()) if path.is_file() else []


def claim_rows(claims: dict[str, str], results: Path, scenarios: dict[str, Scenario] | None = None) -> list[Row]:
    """Each qualitative statement, measured (Figs. 7, 9, 17) or judged by the [[expect]] checks of its
    scenarios."""
    out = []
    direct = {"fig07": _fig07, "fig09": _fig09, "fig17": _fig17}
    for key, text in claims.items():
        if key in direct:
            out.append(direct[key](text, results))
            continue
        checks = [c for name in CLAIM_SCENARIOS.get(key, []) for c in _checks(name, results, scenarios or {})]
        tested = [c for c in checks if c.get("holds") is not None]
        row = Row("qualitative", key, "claim", "trend", math.nan, note=text)
        if not tested:
            row.verdict = "not_comparable"
            row.note = f"{text} — no regenerated check tests it"
        else:
            failed = [c for c in tested if not c["holds"]]
            row.verdict = "differs" if failed else "agrees"
            row.regenerated, row.n_replicates = float(len(tested) - len(failed)), len(tested)
            row.note = f"{text} — {len(tested) - len(failed)} of {len(tested)} checks hold" + (
                "; fails: " + "; ".join(f"{c.get('paper', c['metric'])} ({c['detail']})" for c in failed)
                if failed else "")
        out.append(row)
    return out


# ---- the whole comparison ---------------------------------------------------------------

def _rows(results: Path, scenarios: list[Scenario], published: dict[str, Any], certifying: set[str]) -> list[Row]:
    """Every published number as a Row with its regenerated side, in the order of the published file."""
    by_table = {(s.outputs.get("table") or {}).get("published"): s for s in scenarios}
    rows: list[Row] = []
    for key, section in published.items():
        if key == "table_IV":
            rows += table_iv_rows(section, results)
        elif key == "section_IIIC":
            rows += section_iiic_rows(section, results)
        elif key == "table_VI":
            rows += table_vi_rows(section, results)
        elif key in PAPER_TABLES:
            rows += paper_table_rows(key, section, by_table.get(key), results, certifying)
        elif key == "regression":
            rows += regression_rows(section, results)
        elif key == "qualitative":
            rows += claim_rows(section, results, {s.name: s for s in scenarios})
        else:
            log.warning("published values: section %s has no comparison", key)
    return rows


def comparison_frame(results: Path, scenarios_dir: Path, published: dict[str, Any] | None = None,
                     hypotheses_file: Path | None = None) -> pd.DataFrame:
    """One row per published number, in the order of the published file, with its verdict class."""
    from .hypotheses import HYPOTHESES_FILE

    published = published or load_published()
    hypotheses, extra = load_hypotheses(hypotheses_file or HYPOTHESES_FILE)
    certifying = set(extra.get("certificate", {}).get("steps", []))
    records = [r.record() for r in _rows(results, find_scenarios(scenarios_dir), published, certifying)]
    frame = pd.DataFrame(records)
    ctx = Context(results, published, frame, fit_readings(results), agrees, extra.get("tables", {}))
    tally: dict[str, dict[str, Any]] = {h.id: {"supported": 0, "refuted": 0, "example": None} for h in hypotheses}
    for i, rec in enumerate(records):
        final, tested = decide(rec["verdict"], rec, hypotheses, lambda r: {**ctx.namespace(r), **_kind_names(r)})
        frame.at[i, "verdict"] = final
        frame.at[i, "hypothesis"] = "; ".join(h.id for h, _ in tested)
        frame.at[i, "cause"] = " | ".join(f"{h.id}: {o.text()}" for h, o in tested)
        for h, o in tested:
            tally[h.id][o.status] += 1
            tally[h.id]["example"] = tally[h.id]["example"] or o
    out = frame[COLUMNS].copy()
    out.attrs["hypotheses"] = [(h, tally[h.id]) for h in hypotheses]
    return out


def _kind_names(rec: dict[str, Any]) -> dict[str, Any]:
    """The replicate kinds of the row's cell as expression names (0 where unknown)."""
    kinds = rec.get("kinds") or {}
    return {"n_forces": kinds.get("with forces", 0), "n_zero": kinds.get("f = 0", 0),
            "n_not_optimal": kinds.get("not optimal", 0)}


def write_comparison(results: Path, scenarios_dir: Path) -> tuple[Path, pd.DataFrame]:
    """results/published_comparison.csv; returns its path and the frame."""
    frame = comparison_frame(results, scenarios_dir)
    path = results / "published_comparison.csv"
    results.mkdir(parents=True, exist_ok=True)
    tmp = path.with_suffix(".csv.tmp")
    frame.to_csv(tmp, index=False)
    tmp.replace(path)
    return path, frame


# ---- readings of the fit (Eqs. 28-29) ---------------------------------------------------

def fit_readings(results: Path) -> list[dict[str, Any]]:
    """Eq. 28's a and Eq. 29's (b, c, d) under readings of the paper's fit, on the Fig. 17 points.

    The readings: every point on A from the exact stresses (the harness's fit); only A <= 10
    (the range the paper calls a very good fit) and A <= 1; A from the noisy stresses; A on the
    mean pressure |<tr sigma>/3| instead of the trace; relative instead of absolute residuals
    (a least-squares fit of log f_e). theta_e's form is refitted on the same points."""
    pts = regression_points(results)
    if pts is None or pts.empty:
        return []
    fe, th = pts["f_e"].to_numpy(float), pts["theta_e_deg"].to_numpy(float)
    A_true = pts["A_true"].to_numpy(float)
    every = np.ones(len(pts), bool)
    readings = [("all points, A from the exact stresses (harness)", A_true, every, "abs"),
                ("A <= 10 only", A_true, A_true <= 10, "abs"),
                ("A <= 1 only", A_true, A_true <= 1, "abs"),
                ("A from the noisy stresses, all points", pts["A"].to_numpy(float), every, "abs"),
                ("A on the mean pressure |<tr sigma>| / 3, A <= 10", 3 * A_true, 3 * A_true <= 10, "abs"),
                ("relative residuals (least squares on log f_e), all points", A_true, every, "log"),
                ("relative residuals, A <= 10", A_true, A_true <= 10, "log")]
    out = []
    for label, A, sel, residual in readings:
        if sel.sum() < 4:
            continue
        if residual == "log":  # log f_e = log a + log A: a is the geometric mean of f_e / A
            r = np.log(fe[sel] / A[sel])
            a, a_se = float(np.exp(r.mean())), float(np.exp(r.mean()) * r.std(ddof=1) / np.sqrt(len(r)))
        else:
            a, a_se = through_origin_slope(A[sel], fe[sel])
        fit = theta_fit(A[sel], th[sel]) or {}
        out.append({"reading": label, "n_points": int(sel.sum()), "A_range": (float(A[sel].min()), float(A[sel].max())),
                    "a": a, "a_sd": a_se, **fit})
    return out
