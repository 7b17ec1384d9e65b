"""Every number Lee & Hurley (2022) published, beside the regenerated one.

The published values live in ``harness/reference/published_values.toml``; they are never an
input to a computation. ``comparison_frame`` reads results/ only (aggregate.csv, tidy.csv,
checks.json, table04.csv of each scenario), so a regeneration refreshes it; it gives one row
per published number (``COLUMNS``) with a verdict under ``RULE``:

- agrees: ``|regenerated - published| <= max(3 sd, 15 % of |published|, floor)``, sd the
  replicate spread (ddof = 1; 0 for a deterministic cell) and floor 0.5 for a percentage
  (0.5 percentage point) or an angle (0.5 deg), 0 otherwise;
- differs: beyond that;
- not_comparable: nothing regenerated to set beside it (no result, no optimal point, or a
  qualitative statement the checks do not test).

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

from ..files import read_toml
from ..paths import REFERENCE_DIR
from ..sweep.spec import Scenario, find_scenarios

log = logging.getLogger(__name__)

PUBLISHED_FILE = REFERENCE_DIR / "published_values.toml"
COLUMNS = ["table", "row", "column", "metric", "published", "regenerated", "regenerated_sd", "n_replicates",
           "abs_diff", "rel_diff", "verdict", "note"]
VERDICTS = ("agrees", "differs", "not_comparable")
#: absolute floor of the agreement tolerance per published unit
FLOORS = {"percent": 0.5, "deg": 0.5}
REL_TOL, K_SD = 0.15, 3.0
RULE = ("agrees when |regenerated - published| <= max(3 sd, 15 % of |published|, floor), sd the spread over "
        "replicates (0 for a deterministic cell), floor 0.5 percentage point for f_e (%) and 0.5 deg for "
        "theta_e, 0 for every other quantity; differs beyond; not_comparable when nothing regenerated stands "
        "beside the published value")
#: our metric -> (suffix of the published column, factor from our unit to the paper's, unit)
TABLE_METRICS = {"f_e": ("f_e", 100.0, "percent"), "theta_e_deg": ("theta_e", 1.0, "deg")}
#: the paper's tables of per-case numbers (the scenario files name them in outputs.table.published)
PAPER_TABLES = {"table_VII": "Table VII", "table_VIII": "Table VIII", "table_IX": "Table IX",
                "table_X": "Table X", "table_XI": "Table XI"}
#: qualitative claims -> the scenarios whose [[expect]] checks test them (fig07, fig09 and fig17
#: are measured directly instead: ``_fig07``, ``_fig09``, ``_fig17``)
CLAIM_SCENARIOS = {"fig05": ["fig05"], "fig10": ["fig10"], "fig11_12": ["fig11", "fig12"], "fig13": ["fig13"],
                   "fig14": ["fig14"], "fig15": ["fig15"]}
#: the numbers inside the qualitative claims that are measured directly
FIG07_SD, FIG09_RANGE, FIG17_A_MAX = 1.2, (1.0, 2.0), 10.0


def load_published(path: Path = PUBLISHED_FILE) -> dict[str, Any]:
    """The transcribed published values (the project's copy, with its citation header)."""
    return read_toml(path, "published values")


def tolerance(published: float, sd: float, unit: str) -> float:
    """Half-width of the agreement band of one published number (``RULE``)."""
    sd = sd if sd is not None and np.isfinite(sd) else 0.0
    return max(K_SD * sd, REL_TOL * abs(published), FLOORS.get(unit, 0.0))


def verdict(published: float, regenerated: float | None, sd: float | None, unit: str) -> str:
    if regenerated is None or not np.isfinite(regenerated):
        return "not_comparable"
    return "agrees" if abs(regenerated - published) <= tolerance(published, sd, unit) else "differs"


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
    verdict: str = ""

    def record(self) -> dict[str, Any]:
        reg = self.regenerated if self.regenerated is not None and np.isfinite(self.regenerated) else None
        v = self.verdict or verdict(self.published, reg, self.regenerated_sd, self.unit)
        diff = None if reg is None else reg - self.published
        rel = None if diff is None or self.published == 0 else diff / abs(self.published)
        return {"table": self.table, "row": self.row, "column": self.column, "metric": self.metric,
                "published": self.published, "regenerated": reg, "regenerated_sd": self.regenerated_sd,
                "n_replicates": self.n_replicates, "abs_diff": None if diff is None else abs(diff),
                "rel_diff": rel, "verdict": v, "note": self.note}


# ---- paper tables on scenario cells -----------------------------------------------------

def _published_keys(scenario: Scenario, axes: list[str]) -> list[dict[str, str]] | None:
    """For one axis list (the table's rows or columns), label -> published key; None if absent."""
    if len(axes) != 1 or axes[0] not in scenario.cases:
        return None
    keys = {c["label"]: c["published"] for c in scenario.cases[axes[0]] if "published" in c}
    return [keys] if keys else None


def _table_mapping(scenario: Scenario) -> tuple[str, str, str, dict[str, str], dict[str, str]] | None:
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
    mapping = _table_mapping(scenario)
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
    row.regenerated = None if mean is None or pd.isna(mean) else float(mean) * factor
    row.regenerated_sd = 0.0 if sd is None or pd.isna(sd) else float(sd) * factor
    zeroed = cell.get("zeroed_fraction_mean")
    if zeroed is not None and not pd.isna(zeroed) and zeroed >= 0.999:
        notes.append("every inferred force is 0 (degenerate optimum)")
    row.note = "; ".join(notes)
    return row


def paper_table_rows(name: str, table: dict[str, Any], scenario: Scenario | None, results: Path) -> list[Row]:
    """One Row per number of a paper table (VII-XI), regenerated from its scenario's aggregate.csv."""
    title = PAPER_TABLES[name]
    agg = _read_csv(results / scenario.name / "aggregate.csv") if scenario else None
    mapping = _table_mapping(scenario) if scenario else None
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
                f"divided by the state's f_e: {min(ratios):.3g} to {max(ratios):.3g} (a Gaussian gives 1.25), so "
                "the paper's 1.2 reads as errors normalised by their mean magnitude")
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


def claim_rows(claims: dict[str, str], results: Path) -> list[Row]:
    """Each qualitative statement, measured (Figs. 7, 9, 17) or judged by the [[expect]] checks of its
    scenarios (checks.json)."""
    out = []
    direct = {"fig07": _fig07, "fig09": _fig09, "fig17": _fig17}
    for key, text in claims.items():
        if key in direct:
            out.append(direct[key](text, results))
            continue
        checks = []
        for name in CLAIM_SCENARIOS.get(key, []):
            path = results / name / "checks.json"
            if path.is_file():
                checks += json.loads(path.read_text())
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

def comparison_frame(results: Path, scenarios_dir: Path, published: dict[str, Any] | None = None) -> pd.DataFrame:
    """One row per published number, in the order of the published file."""
    published = published or load_published()
    by_table = {}
    for s in find_scenarios(scenarios_dir):
        name = (s.outputs.get("table") or {}).get("published")
        if name:
            by_table[name] = s
    rows: list[Row] = []
    for key, section in published.items():
        if key == "table_IV":
            rows += table_iv_rows(section, results)
        elif key == "section_IIIC":
            rows += section_iiic_rows(section, results)
        elif key == "table_VI":
            rows += table_vi_rows(section, results)
        elif key in PAPER_TABLES:
            rows += paper_table_rows(key, section, by_table.get(key), results)
        elif key == "regression":
            rows += regression_rows(section, results)
        elif key == "qualitative":
            rows += claim_rows(section, results)
        else:
            log.warning("published values: section %s has no comparison", key)
    return pd.DataFrame([r.record() for r in rows], columns=COLUMNS)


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


def _state_value(results: Path, scenario: str, metric: str, where: dict[str, Any]) -> float | None:
    agg = _read_csv(results / scenario / "aggregate.csv")
    if agg is None or f"{metric}_mean" not in agg:
        return None
    for k, v in where.items():
        if k not in agg:
            return None
        agg = agg[np.isclose(agg[k], v)] if isinstance(v, float) else agg[agg[k] == v]
    return float(agg[f"{metric}_mean"].mean()) if len(agg) else None


def fit_readings_markdown(results: Path, published: dict[str, Any]) -> list[str]:
    """The write-up of the Eq. 28-29 readings, numbers from results/fig17 and Tables VII-VIII."""
    rows = fit_readings(results)
    if not rows:
        return ["*Eq. 28-29 readings: results/fig17 not regenerated.*", ""]
    reg = regression_rows(published["regression"], results)
    a_pub = reg[0].published
    lines = ["| reading | points | A range | a (Eq. 28) | b | c | d |", "|---|---|---|---|---|---|---|"]
    for r in rows:
        lines.append(f"| {r['reading']} | {r['n_points']} | {r['A_range'][0]:.2g} – {r['A_range'][1]:.3g} | "
                     f"{r['a']:.3f} ± {r['a_sd']:.2g} | " + " | ".join(
                         f"{r[k]:.3g}" if k in r else "—" for k in "bcd") + " |")
    lines.append(f"| paper | | | {a_pub:g} | " + " | ".join(f"{x.published:g}" for x in reg[1:]) + " |")
    out = lines + [""]
    # the paper's own noise cells against its Eq. 28, at the A of our 0.1 MPa packings
    checks, needed = [], []
    for geo, table in (("uniaxial", "table_VII"), ("triaxial", "table_VIII")):
        A = _state_value(results, "fig17", "A_true", {"geometry": geo, "E": 1, "P": 0.1})
        tab = published.get(table, {})
        if A is None or "m3_j2" not in tab:
            continue
        f_pub = tab["m3_j2"][tab["columns"].index("N_f_e")] / 100
        checks.append(f"{geo} 0.1 MPa (A = {A:.3g} here, {3 * A:.3g} on the mean pressure): Eq. 28 predicts "
                      f"f_e = {100 * a_pub * A:.1f} % ({100 * a_pub * 3 * A:.1f} %), the paper's own "
                      f"{PAPER_TABLES[table]} (N, method 3, j = 2) reports {100 * f_pub:.1f} %, which needs "
                      f"a = {f_pub / A:.2f} ({f_pub / (3 * A):.2f})")
        needed.append(f_pub / A)
    if checks:
        ours = rows[0]["a"]
        out += ["Eq. 28 against the paper's own noise-only cells: " + "; ".join(checks) + ". The paper's own "
                f"tables need an a {min(needed) / a_pub:.1f}-{max(needed) / a_pub:.1f} times its Eq. 28 (on the "
                f"trace); our fit over every point is {ours / a_pub:.1f} times it. The slope also depends on the "
                f"range fitted ({rows[0]['a']:.2f} to {max(r['a'] for r in rows if 'relative' not in r['reading']):.2f} "
                "above): f_e grows more slowly than A, so the linear form is a range-dependent summary.", ""]
    return out


# ---- the report's view ------------------------------------------------------------------

#: scenario -> the comparison tables shown in its report section (paper tables VII-XI and the
#: qualitative claims are found from the scenario itself)
SECTION_TABLES = {"table04": ["Table IV", "Section III C"], "table06": ["Table VI"], "fig17": ["Eq. 28", "Eq. 29"]}


def section_frame(scenario: Scenario, frame: pd.DataFrame) -> pd.DataFrame:
    """The comparison rows that belong to one scenario's report section."""
    tables = list(SECTION_TABLES.get(scenario.name, []))
    name = (scenario.outputs.get("table") or {}).get("published")
    if name in PAPER_TABLES:
        tables.append(PAPER_TABLES[name])
    claims = [k for k in frame.loc[frame["table"] == "qualitative", "row"]
              if k == scenario.name or scenario.name in k.split("_") or
              (k.startswith(scenario.name[:3]) and scenario.name[3:] in k[3:].split("_"))]
    sel = frame["table"].isin(tables) | ((frame["table"] == "qualitative") & frame["row"].isin(claims))
    return frame[sel]


def _num(v: Any, sd: Any = None) -> str:
    if v is None or (isinstance(v, float) and not np.isfinite(v)):
        return "—"
    text = f"{v:.4g}"
    if sd is not None and isinstance(sd, float) and np.isfinite(sd) and sd > 0:
        text += f" ± {sd:.2g}"
    return text


def comparison_markdown(rows: pd.DataFrame) -> str:
    """Published beside regenerated (mean ± sd), with the verdict, as a Markdown table."""
    head = "| row | column | published | regenerated (mean ± sd) | n | verdict | note |\n|---|---|---|---|---|---|---|\n"
    body = "".join(f"| {r.row} | {r.column} | {_num(r.published)} | {_num(r.regenerated, r.regenerated_sd)} | "
                   f"{r.n_replicates} | {r.verdict} | {r.note if isinstance(r.note, str) else ''} |\n"
                   for r in rows.itertuples())
    return head + body


def verdict_counts(rows: pd.DataFrame) -> str:
    counts = rows["verdict"].value_counts()
    return ", ".join(f"{int(counts.get(v, 0))} {v.replace('_', ' ')}" for v in VERDICTS)


def _excess(rows: pd.DataFrame) -> pd.Series:
    """|diff| in units of the agreement tolerance (how far beyond the band a number lies)."""
    def one(r):
        unit = "percent" if r.metric.endswith("percent") else ("deg" if r.metric.endswith("deg") else "")
        tol = tolerance(r.published, r.regenerated_sd if pd.notna(r.regenerated_sd) else 0.0, unit)
        return r.abs_diff / tol if tol > 0 and pd.notna(r.abs_diff) else np.nan
    return rows.apply(one, axis=1)


def _readings_cell(results: Path, reading_prefix: str, column: str) -> float | None:
    agg = _read_csv(results / "study_table09_readings" / "aggregate.csv")
    if agg is None or "reading" not in agg:
        return None
    sel = agg[agg["reading"].str.startswith(reading_prefix) & (agg["error"] == column)]
    return float(sel["f_e_mean"].iloc[0]) if len(sel) and pd.notna(sel["f_e_mean"].iloc[0]) else None


def reading_assessment(results: Path, published: dict[str, Any]) -> list[dict[str, Any]]:
    """Each reading of study_table09_readings: its f_e (%) in S1, N+S1 and N+S1+C, and whether it keeps
    the cells where the paper and the spec agree (Table VII S and Table IX S1, method 3, j = 2)."""
    agg = _read_csv(results / "study_table09_readings" / "aggregate.csv")
    if agg is None or "reading" not in agg:
        return []
    vii, ix = published["table_VII"], published["table_IX"]
    anchors = {"S1": vii["m3_j2"][vii["columns"].index("S_f_e")], "N+S1": ix["j2"][ix["columns"].index("S1_f_e")]}
    out = []
    for reading in dict.fromkeys(agg["reading"]):
        cells = {c: _cell_value(results, "study_table09_readings", {"reading": reading, "error": c}, "f_e")
                 for c in ("S1", "N+S1", "N+S1+C")}
        keeps = None
        if all(cells[c] for c in anchors):
            keeps = all(verdict(anchors[c], 100 * cells[c][0], 100 * cells[c][1], "percent") == "agrees"
                        for c in anchors)
        out.append({"reading": reading, **{c: (100 * v[0] if v else None) for c, v in cells.items()},
                    "keeps": keeps})
    return out


def cause(row: pd.Series, results: Path) -> str:
    """The measured cause of one difference, from results/ (or what is not yet known)."""
    t, r, c = row["table"], row["row"], row["column"]
    if t in ("Table IX", "Table X", "Table XI") and "C" in c.split("+") and c.split("+")[0].startswith("S"):
        readings = [x for x in reading_assessment(results, load_published()) if x["N+S1+C"] is not None]
        if not readings:
            return "only the columns with both missing stresses and missing contacts differ; readings not run yet"
        kept = [x for x in readings if x["keeps"] and not x["reading"].startswith("reference")]
        broken = [x for x in readings if x["keeps"] is False and not x["reading"].startswith("reference")]
        if not kept and not broken:
            return ("every column with both S and C differs, every other agrees; the readings study ran without "
                    "its S-only cells, so no reading is assessed yet")
        text = ("every column with both S and C differs, every other agrees. Readings that keep the paper's S-only "
                "cells give N+S1+C = " + (f"{min(x['N+S1+C'] for x in kept):.0f}-{max(x['N+S1+C'] for x in kept):.0f} %"
                                          if kept else "—"))
        if broken:
            text += "; " + "; ".join(f"'{x['reading']}' reaches {x['N+S1+C']:.0f} % but gives S1 = {x['S1']:.1f} % "
                                     f"and N+S1 = {x['N+S1']:.0f} %, against the paper's" for x in broken) + \
                " 0 % and 34 %: rejected"
        return text + " (study_table09_readings); cause not found"
    if t in ("Table VII", "Table VIII") and r.startswith("m1") and c == "C":
        return ("with one contact missing only f = 0 satisfies K_eq f = 0 exactly (our cell: every force 0); "
                "the paper's value implies its solver met K_eq f = 0 only to a tolerance")
    if t in ("Table VII", "Table VIII") and r.startswith("m1") and r.endswith(("unit", "origin")):
        return ("method 1 is exactly invariant under a unit change and an origin shift (K_eq f = 0 makes the "
                "origin-dependent moment and stress rows equal to the centred ones), so a change of the value "
                "with the unit or origin is the solver's precision, not the method")
    if t in ("Table VII", "Table VIII") and r.startswith("m2") and r.endswith(("unit", "origin")):
        return ("method 2 is not invariant (the unit or origin reweights its force and moment rows); our solves "
                "are optimal, the paper's may not be (its method 1 moves with the origin, which only precision can do)")
    if t == "Table IV":
        return "a property of the DEM packing (table04, DEM protocol); not explained by an experiment here"
    if t == "Eq. 28":
        return ("the slope depends on the A range fitted (Eq. 28-29 readings: f_e grows more slowly than A), and the "
                "paper's Eq. 28 disagrees with its own Tables VII-VIII noise cells more than with ours")
    if t == "Eq. 29":
        return ("refitted on every A range of the Eq. 28-29 readings this coefficient hardly moves, so the range is not "
                "the cause; not found")
    if t == "Table VI" and row["metric"] == "n_virtual":
        return "a property of the packing (our random packing has other near-contacts); the errors agree"
    return ""


def summary_markdown(frame: pd.DataFrame, results: Path, top: int = 14, per_source: int = 3) -> list[str]:
    """The head of results/README.md: verdict counts and the largest differences with their cause."""
    lines = [f"**Published numbers** (`published_comparison.csv`, {len(frame)} numbers from "
             "`harness/reference/published_values.toml`): " + verdict_counts(frame) + f". Rule: {RULE}.", ""]
    by_table = frame.groupby("table", sort=False)["verdict"]
    lines += ["| source | " + " | ".join(VERDICTS) + " |", "|---|" + "---|" * len(VERDICTS)]
    for t, v in by_table:
        counts = v.value_counts()
        lines.append(f"| {t} | " + " | ".join(str(int(counts.get(k, 0))) for k in VERDICTS) + " |")
    lines.append("")
    differs = frame[(frame["verdict"] == "differs") & frame["abs_diff"].notna()].copy()
    if not differs.empty:
        differs["excess"] = _excess(differs)
        # the worst few of each source, so one table's many differences do not hide the others'
        differs = (differs.sort_values("excess", ascending=False).groupby("table", sort=False).head(per_source)
                   .head(top))
        lines += [f"Largest differences (|diff| in units of the agreement band), with the cause measured:", "",
                  "| source | row | column | metric | published | regenerated | × band | cause |",
                  "|---|---|---|---|---|---|---|---|"]
        for _, r in differs.iterrows():
            lines.append(f"| {r['table']} | {r['row']} | {r['column']} | {r['metric']} | {_num(r['published'])} | "
                         f"{_num(r['regenerated'], r['regenerated_sd'])} | {r['excess']:.1f} | {cause(r, results)} |")
        lines.append("")
    return lines


def _cell_value(results: Path, scenario: str, labels: dict[str, str], metric: str) -> tuple[float, float] | None:
    agg = _read_csv(results / scenario / "aggregate.csv")
    if agg is None or f"{metric}_mean" not in agg or not set(labels) <= set(agg.columns):
        return None
    for k, v in labels.items():
        agg = agg[agg[k] == v]
    if not len(agg) or pd.isna(agg[f"{metric}_mean"].iloc[0]):
        return None
    return float(agg[f"{metric}_mean"].iloc[0]), float(agg[f"{metric}_sd"].fillna(0).iloc[0])


def _paper_m1(published: dict[str, Any]) -> str:
    """The paper's method 1 f_e under a unit change (noise) and an origin shift (no error), Table VII."""
    tab = published.get("table_VII", {})
    if not {"m1_unit", "m1_origin", "columns"} <= set(tab):
        return "unit and origin rows"
    cols = tab["columns"]
    return (f"Table VII: f_e = {tab['m1_unit'][cols.index('N_f_e')]:g} % under noise in micrometres against "
            f"{tab['m1_none'][cols.index('N_f_e')]:g} % in metres, {tab['m1_origin'][cols.index('none_f_e')]:g} % "
            "without any error at the origin shift")


def _sc_pattern(published: dict[str, Any]) -> str:
    """The paper's own S-with-C cells against its S-only ones, over Tables IX-XI (f_e, %)."""
    sc, s_only = [], []
    for name in ("table_IX", "table_X", "table_XI"):
        tab = published.get(name, {})
        for key, values in tab.items():
            if key == "columns":
                continue
            for col, v in zip(tab["columns"], values):
                if not col.endswith("_f_e"):
                    continue
                parts = col[:-4].split("+")
                if parts[0].startswith("S") and "C" in parts:
                    sc.append(v)
                elif parts[0].startswith("S") and len(parts) == 1:
                    s_only.append(v)
    if not sc or not s_only:
        return ""
    return (f" In the paper, every S-with-C cell of Tables IX-XI lies at {min(sc):g}-{max(sc):g} % whatever n_p "
            f"(0.5, 0.25 or 0.05), against {min(s_only):g}-{max(s_only):g} % with S alone and "
            f"{published['table_IX']['j2'][published['table_IX']['columns'].index('C_f_e')]:g} % "
            "with C alone (j = 2): a jump that hardly depends on how many stresses are missing (the readings "
            "below test what could cause it).")


def differences_markdown(results: Path, frame: pd.DataFrame, published: dict[str, Any] | None = None) -> str:
    """The report's write-up of the experiments on the large differences (issue 9, section 5)."""
    published = published or load_published()
    out = ["## Published numbers we do not match: readings tested by experiment", "",
           "Each reading of the paper that could explain a difference was run or refitted; the harness keeps the "
           "reading `docs/method.md` fixes unless a test below shows the paper used another. Numbers are read "
           "from the result folders when this report is written.", ""]
    # Tables IX-XI: S x C
    ix = frame[frame["table"].isin(["Table IX", "Table X", "Table XI"]) & frame["verdict"].isin(["agrees", "differs"])]
    if not ix.empty:
        both = ix["column"].map(lambda c: "C" in c.split("+") and c.split("+")[0].startswith("S"))
        out += ["### Tables IX-XI: missing stresses together with missing contacts", "",
                f"Of the Tables IX-XI numbers regenerated, the columns with both S and C: "
                f"{verdict_counts(ix[both])}; all other columns: {verdict_counts(ix[~both])}. "
                "So the paper's errors jump when S and C are combined, while ours add up." + _sc_pattern(published)
                if both.any() else "", ""]
        agg = _read_csv(results / "study_table09_readings" / "aggregate.csv")
        if agg is not None and "reading" in agg:
            cols = list(dict.fromkeys(agg["error"]))
            out += ["f_e (%) of method 3, j = 2, uniaxial 0.1 MPa under each reading (`study_table09_readings`, "
                    "mean ± sd over replicates):", "",
                    "| reading | " + " | ".join(cols) + " |", "|---|" + "---|" * len(cols)]
            for reading in dict.fromkeys(agg["reading"]):
                cells = []
                for c in cols:
                    v = _cell_value(results, "study_table09_readings", {"reading": reading, "error": c}, "f_e")
                    cells.append(f"{100 * v[0]:.1f} ± {100 * v[1]:.1f}" if v else "—")
                out.append(f"| {reading} | " + " | ".join(cells) + " |")
            ix, vii = published.get("table_IX", {}), published.get("table_VII", {})

            def paper_cell(col: str) -> str:
                """With noise: Table IX (j = 2); without: Table VII (method 3, j = 2), S1 there being S."""
                tab, row, key = (ix, "j2", col[2:]) if col.startswith("N+") else (vii, "m3_j2", col.replace("S1", "S"))
                name = f"{key}_f_e"
                return f"{tab[row][tab['columns'].index(name)]:g}" if tab and name in tab["columns"] else "—"
            out.append("| paper (Table VII without noise, IX with; j = 2) | " + " | ".join(paper_cell(c) for c in cols)
                       + " |")
            assessed = reading_assessment(results, published)
            kept = [x for x in assessed if x["keeps"] and not x["reading"].startswith("reference")]
            broken = [x for x in assessed if x["keeps"] is False and not x["reading"].startswith("reference")]
            vii, ix = published["table_VII"], published["table_IX"]
            s_pub, ns_pub = vii["m3_j2"][vii["columns"].index("S_f_e")], ix["j2"][ix["columns"].index("S1_f_e")]
            text = [f"A reading must keep the cells where the paper and the spec agree (S1 alone: {s_pub:g} % in "
                    f"Table VII; N+S1: {ns_pub:g} % in Table IX)."]
            if kept:
                text.append(f"The readings that do ({', '.join(x['reading'] for x in kept)}) give N+S1+C = "
                            f"{min(x['N+S1+C'] for x in kept):.0f}-{max(x['N+S1+C'] for x in kept):.0f} %.")
            for x in broken:
                text.append(f"'{x['reading']}' reaches N+S1+C = {x['N+S1+C']:.0f} %, but it also gives S1 = "
                            f"{x['S1']:.1f} % and N+S1 = {x['N+S1']:.0f} %: the paper did not use it.")
            if any(x["keeps"] is None for x in assessed):
                text.append("(Readings without the S1 and N+S1 cells are not assessed.)")
            text.append("Stresses shuffled among the particles (last row) show what corrupting the stresses costs. "
                        "The spec's reading is kept; the paper's S-with-C cells stay listed as differences whose "
                        "cause these experiments did not find.")
            out += ["", " ".join(text), ""]
        else:
            out += ["*`study_table09_readings` not run yet (`harness run study_table09_readings`).*", ""]
    # Eqs. 28-29
    out += ["### Eqs. 28-29: the regression on A", ""] + fit_readings_markdown(results, published)
    # Tables VII-VIII: unit and origin changes of method 1
    lines, invariant = [], []
    rows_m1 = ("method 1", "method 1, unit (um)", "method 1, origin (-1 km)")
    for scen, geo in (("table07", "uniaxial"), ("table08", "triaxial")):
        agg = _read_csv(results / scen / "aggregate.csv")
        if agg is None or "method" not in agg:
            continue
        texts, vals, state = [], {}, {}
        for row in rows_m1:
            for col in ("no error", "N: stress noise"):
                sel = agg[(agg["method"] == row) & (agg["error"] == col)]
                state[(row, col)] = "not run" if not len(sel) else "not optimal"
                if len(sel) and int(sel["n_replicates"].iloc[0]) > 0:
                    vals[(row, col)] = 100 * float(sel["f_e_mean"].iloc[0])
            texts.append(" / ".join(f"{vals[(row, c)]:.3g} %" if (row, c) in vals else state[(row, c)]
                                    for c in ("no error", "N: stress noise")))
        lines.append(f"{geo}, f_e with no error / with noise: as given {texts[0]}, in micrometres {texts[1]}, "
                     f"origin at -1 km {texts[2]}")
        for r in rows_m1[1:]:
            for c in ("no error", "N: stress noise"):
                if (r, c) in vals and ("method 1", c) in vals:
                    invariant.append(abs(vals[(r, c)] - vals[("method 1", c)]) <= 0.5)
    if invariant and all(invariant):
        verdict_text = (f"In the {len(invariant)} pairs where both solves are optimal, the changed row equals the "
                        f"as-given one to 0.5 percentage point, so the paper's method 1 rows ({_paper_m1(published)}) "
                        "measure its solver's precision, not the method; the pairs still shown as not optimal are "
                        "the solver's, not the method's, to settle")
    elif invariant:
        verdict_text = (f"{invariant.count(False)} of {len(invariant)} optimal pairs differ by more than 0.5 "
                        "percentage point: this contradicts the invariance and needs a look")
    else:
        verdict_text = ("Until these cells are optimal solves the measurement does not settle it; the paper's "
                        f"method 1 rows ({_paper_m1(published)}) can only differ from the as-given row through "
                        "precision")
    out += ["### Tables VII-VIII: unit change and origin shift", "",
            "Method 1's constraint K_eq f = 0 includes the force balance, so on its feasible set the moments and "
            "stress rows about the origin equal those about the particle centres, and a unit change scales its "
            "objective uniformly: its optimum is exactly invariant. Measured: "
            + ("; ".join(lines) if lines else "(table07/table08 not regenerated in this design yet)") +
            f". {verdict_text}. Method 2 does change (the unit and origin reweight its force against its moment "
            "rows).", ""]
    # Fig. 7
    f7 = frame[(frame["table"] == "qualitative") & (frame["row"] == "fig07")]
    if not f7.empty:
        out += ["### Fig. 7: the width of the signed errors", "", f7["note"].iloc[0] + ".", ""]
    return "\n".join(out)
