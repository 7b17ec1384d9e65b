"""Per-scenario result files: tidy CSV, aggregated CSV + Markdown, figures, checks, provenance.

results/<scenario>/
  tidy.csv          one row per point and replicate: every parameter, every metric
  aggregate.csv     per sweep cell: its points counted by kind (CELL_COLUMNS), and the mean, sd
                    (ddof=1) and count of each metric over the points of one kind
  aggregate.md      the same as a Markdown table (mean ± sd)
  table.md          the paper-style pivot, when the scenario asks for one
  figure.png/.pdf   the scenario's plot, when it asks for one
  checks.json       the trends the spec says the paper found, tested on these numbers
  provenance.json   resolved config, seeds, versions, git commit, timings
"""

from __future__ import annotations

import json
import logging
import warnings
from functools import lru_cache
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd
from scipy import stats

from ..inference.metrics import DEGENERATE_ZEROED, metric_facts
from ..provenance import provenance
from ..sweep.model import DATASET_COLUMNS
from ..sweep.runner import PointRecord, RunSummary
from ..sweep.spec import Scenario

log = logging.getLogger(__name__)

NON_METRICS = {"replicate", "seed", "elapsed_s", "cached", "ok", "in_means", "identified", "certified"}
#: solver statuses whose point enters means and fits ("ok": an evaluator without a solver)
OPTIMAL = ("optimal", "ok")
#: the columns of aggregate.csv that count a cell's points by kind (a point is not optimal,
#: degenerate: optimal with every inferred force zero, or regular); see aggregate_frame
CELL_COLUMNS = ("n_replicates", "n_points", "n_optimal", "n_not_optimal", "n_degenerate", "degenerate_fraction",
                "not_optimal_fraction", "mixed_kinds", "n_not_identified", "identified", "certified", "excluded")
#: the per-metric columns of aggregate.csv: {metric}_mean, {metric}_sd (ddof=1), {metric}_n
_STAT_SUFFIX = {"mean": "mean", "std": "sd", "count": "n"}


@lru_cache(maxsize=256)
def dataset_meta(path: str) -> dict[str, Any]:
    """Name, geometry, pressure, E, N and size ratio of a dataset folder (from its sidecar)."""
    meta = json.loads((Path(path) / "dataset.json").read_text())
    dem = meta.get("provenance", {}).get("dem_config", {})
    return {"dataset": meta.get("name") or Path(path).name,
            "geometry": meta.get("loading", {}).get("geometry"),
            "pressure_pa": meta.get("loading", {}).get("pressure_pa"),
            "youngs_modulus_pa": meta.get("materials", {}).get("youngs_modulus_pa"),
            "n_particles": dem.get("n_particles"), "size_ratio": dem.get("size_ratio")}


#: what the optimum says of a point (harness.inference.optimal_set): whether it pins the
#: forces (identified, by "rank", "second_stage" or "assumed") and whether the true forces
#: attain it (certified: the method's exact answer is known)
OPTIMUM_COLUMNS = ("identified", "identified_by", "certified")


def chain_text(chain) -> str:
    return " -> ".join(f"{n}({', '.join(f'{k}={v}' for k, v in p.items())})" for n, p in chain) or "exact"


def tidy_frame(scenario: Scenario, records: list[PointRecord]) -> pd.DataFrame:
    """One row per point: labels, replicate, dataset, settings, chain, status, metrics."""
    rows = []
    for rec in records:
        p, out = rec.point, rec.outcome
        row: dict[str, Any] = {**p.labels, "replicate": p.replicate}
        row.update(dataset_meta(p.dataset))
        row.update({f"inference_{k}": v for k, v in rec.material["inference"].items()})
        row.update({"chain": chain_text(p.chain), "seed": p.seed, "ok": rec.ok,
                    "status": out.get("status", "error"),
                    "in_means": rec.ok and out.get("status") in OPTIMAL, "failure": out.get("error", ""),
                    "cached": rec.cached, "elapsed_s": out.get("elapsed_s", np.nan),
                    "solve_attempt": out.get("info", {}).get("attempt", ""),
                    "degenerate": bool(out.get("info", {}).get("degenerate", False)),
                    **{k: out.get("info", {}).get(k) for k in OPTIMUM_COLUMNS}})
        row.update(out.get("metrics", {}))
        rows.append(row)
    frame = pd.DataFrame(rows)
    if not frame.empty:
        frame["degenerate"] = degenerate(frame)
    return frame


def degenerate(tidy: pd.DataFrame) -> pd.Series:
    """Rows whose inferred forces are all zero: the solver's ``degenerate`` flag, or a zeroed
    fraction of at least DEGENERATE_ZEROED (the flag misses some, e.g. method 1 in um units)."""
    flag = tidy["degenerate"].fillna(False).astype(bool) if "degenerate" in tidy.columns \
        else pd.Series(False, index=tidy.index)
    if "zeroed_fraction" in tidy.columns:
        flag |= pd.to_numeric(tidy["zeroed_fraction"], errors="coerce").fillna(0.0) >= DEGENERATE_ZEROED
    return flag


def metric_columns(tidy: pd.DataFrame, scenario: Scenario) -> list[str]:
    """Numeric metric columns (everything numeric that is not a parameter)."""
    params = set(scenario.axes) | set(DATASET_COLUMNS) | NON_METRICS
    return [c for c in tidy.columns if c not in params and not c.startswith(("inference_", "exact_"))
            and pd.api.types.is_numeric_dtype(tidy[c]) and not pd.api.types.is_bool_dtype(tidy[c])]


def group_columns(tidy: pd.DataFrame, scenario: Scenario) -> list[str]:
    return [c for c in [*scenario.axes, "dataset"] if c in tidy.columns]


def included(tidy: pd.DataFrame) -> pd.Series:
    """Rows that enter means and fits: the point ran and its solve was optimal."""
    if "in_means" in tidy.columns:
        return tidy["in_means"].astype(bool)
    return tidy["ok"].astype(bool) & tidy["status"].isin(OPTIMAL)


def excluded_text(statuses: pd.Series) -> str:
    """'2 of 3 numerical_error' for the points of one cell left out of its mean ('' if none)."""
    left = statuses[~statuses.isin(OPTIMAL)]
    if left.empty:
        return ""
    counts = left.value_counts()
    return ", ".join(f"{n} of {len(statuses)} {st}" for st, n in counts.items())


def aggregate_frame(tidy: pd.DataFrame, scenario: Scenario) -> pd.DataFrame:
    """Per sweep cell: its points counted by kind, and mean, sd and count of every metric over
    the points of one kind (method.md section 7a: kinds are counted, never averaged together).

    A point is *not optimal* (failed, or its solve was not optimal), *degenerate* (optimal,
    every inferred force zero: ``degenerate``) or *regular*. The means run over the regular
    points, or over the degenerate ones in a cell without a regular point (f = 0 is then the
    method's answer); ``n_replicates`` counts them and ``{metric}_n`` counts those with a
    finite value of each metric (theta_e has none at f = 0). ``n_points``, ``n_optimal``,
    ``n_not_optimal``, ``n_degenerate`` and the two fractions (of ``n_points``) count the
    kinds; ``mixed_kinds``: the cell's points differ in kind, so its sd describes only the
    averaged ones; ``excluded`` says which points were left out and why. A cell with no
    optimal point keeps its row, with NaN means."""
    groups = group_columns(tidy, scenario)
    metrics = metric_columns(tidy, scenario)
    if tidy.empty:
        return pd.DataFrame(columns=groups)
    optimal = included(tidy)
    degen = optimal & degenerate(tidy)
    t = tidy.assign(_optimal=optimal, _degenerate=degen, _regular=optimal & ~degen)
    g_all = t.groupby(groups, sort=False, dropna=False)
    averaged = t["_regular"] | (t["_degenerate"] & ~g_all["_regular"].transform("any").astype(bool))
    cells = g_all.size().rename("n_points").to_frame()
    cells["n_optimal"] = g_all["_optimal"].sum().astype(int)
    cells["n_not_optimal"] = cells["n_points"] - cells["n_optimal"]
    cells["n_degenerate"] = g_all["_degenerate"].sum().astype(int)
    cells["degenerate_fraction"] = cells["n_degenerate"] / cells["n_points"]
    cells["not_optimal_fraction"] = cells["n_not_optimal"] / cells["n_points"]
    n_regular = g_all["_regular"].sum()
    cells["mixed_kinds"] = (((cells["n_degenerate"] > 0) & (n_regular > 0))
                            | ((cells["n_not_optimal"] > 0) & (cells["n_optimal"] > 0)))
    left_degenerate = pd.Series(np.where(n_regular > 0, cells["n_degenerate"], 0), index=cells.index)
    cells = cells.join(optimum_cells(t, groups))
    cells["excluded"] = [", ".join(x for x in (text, f"{k} of {n} f ≡ 0" if k else "") if x)
                         for text, k, n in zip(g_all["status"].agg(excluded_text), left_degenerate, cells["n_points"])]
    g = t[averaged].groupby(groups, sort=False, dropna=False)
    if metrics and averaged.any():
        agg = g[metrics].agg(["mean", "std", "count"])
        agg.columns = [f"{m}_{_STAT_SUFFIX[s]}" for m, s in agg.columns]
        agg = cells.join(pd.concat([g.size().rename("n_replicates"), agg], axis=1), how="left")
    else:  # no point to average: the cells keep their counts and reasons
        agg = cells.assign(n_replicates=0)
    counts = ["n_replicates", *(f"{m}_n" for m in metrics if f"{m}_n" in agg.columns)]
    agg[counts] = agg[counts].fillna(0).astype(int)
    agg = agg.copy().reset_index()  # one block again: the column-wise assignments fragment it
    extra = [c for c in DATASET_COLUMNS[1:] if c in tidy.columns and c not in groups]
    first = g_all[extra].first().reset_index(drop=True)
    lead = list(CELL_COLUMNS)
    return pd.concat([agg[groups], first, agg[lead], agg.drop(columns=groups + lead)], axis=1)


def optimum_cells(t: pd.DataFrame, groups: list[str]) -> pd.DataFrame:
    """Per cell, what the optimum says (method.md section 7a): ``n_not_identified`` (optimal
    points whose optimum does not pin the forces), ``identified`` (every optimal point was
    tested and pinned; False when any was not; empty when none was tested),
    ``certified`` (the true forces attain the optimum at every point: the method's exact
    answer is known, whatever the solves gave), and ``exact_<metric>`` with ``n_exact``: the
    mean of the exact answer's metrics over the points that have one, optimal or not."""
    ident = t.get("identified", pd.Series(np.nan, index=t.index)).map(_tristate)
    cert = t.get("certified", pd.Series(np.nan, index=t.index)).map(_tristate)
    frame = pd.DataFrame({"_no": t["_optimal"] & (ident == 0.0), "_tested": t["_optimal"] & ident.notna(),
                          "_cert": cert}, index=t.index).join(t[groups])
    g = frame.groupby(groups, sort=False, dropna=False)
    out = pd.DataFrame({"n_not_identified": g["_no"].sum().astype(int)})
    tested = g["_tested"].sum()
    out["identified"] = [False if no else (True if n else None) for no, n in zip(out["n_not_identified"], tested)]
    lo, hi = g["_cert"].min(), g["_cert"].max()
    out["certified"] = [True if a == 1.0 else (False if b >= 0.0 else None) for a, b in zip(lo, hi)]
    # the method's exact answer does not depend on a solve: every point with one counts
    exact = [c for c in t.columns if c.startswith("exact_")]
    if exact:
        known = t[[*groups, *exact]].groupby(groups, sort=False, dropna=False)
        out = out.join(known[exact].mean())
        out["n_exact"] = known[exact[0]].count().astype(int)
    return out


def _tristate(v: Any) -> float:
    """True/False (as read from JSON or a CSV) as 1.0/0.0, anything else NaN."""
    if isinstance(v, (bool, np.bool_)):
        return float(v)
    if isinstance(v, str) and v in ("True", "False"):
        return float(v == "True")
    return np.nan


def fmt(mean: float, sd: float | None = None) -> str:
    """'mean ± sd' with three significant figures."""
    if mean is None or (isinstance(mean, float) and np.isnan(mean)):
        return "—"
    text = f"{mean:.3g}"
    if sd is not None and np.isfinite(sd) and sd > 0:
        text += f" ± {sd:.2g}"
    return text


def markdown_table(header: list[str], rows: list[list[str]]) -> str:
    lines = ["| " + " | ".join(header) + " |", "|" + "|".join("---" for _ in header) + "|"]
    lines += ["| " + " | ".join(str(c) for c in r) + " |" for r in rows]
    return "\n".join(lines) + "\n"


def with_zeroed(metrics: list[str], agg: pd.DataFrame) -> list[str]:
    """``metrics`` with zeroed_fraction right after theta_e_deg (theta_e leaves those contacts out)."""
    if "theta_e_deg" not in metrics or "zeroed_fraction" in metrics or "zeroed_fraction_mean" not in agg.columns:
        return list(metrics)
    i = metrics.index("theta_e_deg") + 1
    return [*metrics[:i], "zeroed_fraction", *metrics[i:]]


def shown_metrics(scenario: Scenario, agg: pd.DataFrame) -> list[str]:
    wanted = with_zeroed(scenario.outputs.get("metrics") or ["f_e", "theta_e_deg"], agg)
    return [m for m in wanted if f"{m}_mean" in agg.columns]


def cell_text(row: pd.Series, metric: str, factor: float = 1.0) -> str:
    """One cell: 'mean ± sd', with the points left out of it and a degenerate optimum labelled.

    Every point excluded: '— (2 of 2 numerical_error)'; some: 'mean ± sd (1 of 3 inaccurate
    excluded)', '0.215 (2 of 3 f ≡ 0 excluded)'; every inferred force zero: 'mean (f ≡ 0)';
    a metric with a value on fewer of the averaged points than the others: 'mean (n = 1)'."""
    mean, sd = row.get(f"{metric}_mean", np.nan), row.get(f"{metric}_sd", np.nan)
    excluded = row.get("excluded", "")
    excluded = excluded if isinstance(excluded, str) else ""
    if int(row.get("n_replicates", 1)) == 0:
        return f"— ({excluded})" if excluded else "—"
    text = fmt(mean * factor, sd * factor if sd is not None else None)
    n = row.get(f"{metric}_n")
    if n is not None and 0 < int(n) < int(row.get("n_replicates", 1)):
        text += f" (n = {int(n)})"
    zeroed = row.get("zeroed_fraction_mean", np.nan)
    if isinstance(zeroed, float) and zeroed >= DEGENERATE_ZEROED:
        text += " (f ≡ 0)"
    if excluded:
        text += f" ({excluded} excluded)"
    return text


def aggregate_markdown(agg: pd.DataFrame, scenario: Scenario) -> str:
    groups = [c for c in [*scenario.axes, "dataset"] if c in agg.columns]
    metrics = shown_metrics(scenario, agg)
    rows = [[_cell(r[g]) for g in groups] + [cell_text(r, m) for m in metrics]
            + [int(r["n_replicates"])] for _, r in agg.iterrows()]
    return markdown_table(groups + metrics + ["n"], rows)


def percent(metric: str) -> bool:
    """Whether the paper-style tables show this metric in percent (its registered ``percent``;
    False for a column no metric registers)."""
    try:
        return metric_facts(metric).percent
    except KeyError:
        return False


def metric_heading(metric: str) -> str:
    """A table heading: the name with its registered display unit (theta_e_deg -> 'theta_e (deg)')."""
    try:
        facts = metric_facts(metric)
    except KeyError:
        return metric
    if facts.percent:
        return f"{metric} (%)"
    return f"{metric.removesuffix('_deg')} (deg)" if facts.unit == "deg" else metric


def pivot_markdown(agg: pd.DataFrame, scenario: Scenario) -> str | None:
    """The paper-style table: ``outputs.table = {rows = [...], columns = [...], metrics = [...]}``.

    ``layout = "per_metric"``: one table per metric, rows x columns, fractions in percent and
    angles in degrees as in the paper, with the published value beside each regenerated one
    when ``published`` names a table of harness/reference/published_values.toml."""
    spec = scenario.outputs.get("table")
    if not spec or agg.empty:
        return None
    rows_by, cols_by = list(spec.get("rows", [])), list(spec.get("columns", []))
    metrics = [m for m in with_zeroed(spec.get("metrics", shown_metrics(scenario, agg)), agg)
               if f"{m}_mean" in agg.columns]
    if spec.get("layout") == "per_metric":
        return _per_metric_markdown(agg, scenario, rows_by, cols_by, metrics)
    col_keys = list(dict.fromkeys(tuple(r[c] for c in cols_by) for _, r in agg.iterrows())) if cols_by else [()]
    row_keys = list(dict.fromkeys(tuple(r[c] for c in rows_by) for _, r in agg.iterrows()))
    header = rows_by + ["metric"] + [" / ".join(_cell(v) for v in ck) or "value" for ck in col_keys]
    out = []
    for rk in row_keys:
        sel = np.logical_and.reduce([agg[c] == v for c, v in zip(rows_by, rk)]) if rows_by else np.ones(len(agg), bool)
        sub = agg[sel]
        for m in metrics:
            cells = []
            for ck in col_keys:
                csel = np.logical_and.reduce([sub[c] == v for c, v in zip(cols_by, ck)]) if cols_by else np.ones(len(sub), bool)
                cell = sub[csel]
                cells.append(cell_text(cell.iloc[0], m) if len(cell) else "—")
            out.append([_cell(v) for v in rk] + [m] + cells)
    return markdown_table(header, out)


def _cell(v: Any) -> str:
    return f"{v:g}" if isinstance(v, float) else str(v)


def _keys(agg: pd.DataFrame, by: list[str]) -> list[tuple]:
    return list(dict.fromkeys(tuple(r[c] for c in by) for _, r in agg.iterrows())) if by else [()]


def _per_metric_markdown(agg: pd.DataFrame, scenario: Scenario, rows_by: list[str], cols_by: list[str],
                         metrics: list[str]) -> str:
    from .paper_tables import pivot_published

    published = pivot_published(scenario)
    row_keys, col_keys = _keys(agg, rows_by), _keys(agg, cols_by)
    index = {(tuple(r[c] for c in rows_by), tuple(r[c] for c in cols_by)): r for _, r in agg.iterrows()}
    parts = []
    for m in metrics:
        factor = 100.0 if percent(m) else 1.0
        header, beside = list(rows_by), any(k[2] == m for k in published)
        for ck in col_keys:
            name = " / ".join(_cell(v) for v in ck) or "value"
            header += [name, "paper"] if beside else [name]
        lines = []
        for rk in row_keys:
            cells = [_cell(v) for v in rk]
            for ck in col_keys:
                r = index.get((rk, ck))
                cells.append(cell_text(r, m, factor) if r is not None else "—")
                if beside:
                    value = published.get((rk, ck, m))
                    cells.append(f"{value:g}" if value is not None else "")
            lines.append(cells)
        parts += [f"**{metric_heading(m)}**" + (" — regenerated (mean ± sd over replicates) and the "
                                                 "paper's value" if beside else ""), "", markdown_table(header, lines)]
    return "\n".join(parts)


# ---- checks against what the spec says the paper found ---------------------------------

def _select(agg: pd.DataFrame, where: dict[str, Any]) -> pd.DataFrame:
    for k, v in (where or {}).items():
        agg = agg[agg[k].isin(v if isinstance(v, list) else [v])]
    return agg


def evaluate_checks(agg: pd.DataFrame, scenario: Scenario) -> list[dict[str, Any]]:
    """Test each ``[[expect]]`` entry: trend increasing/decreasing/flat, or below/above a value.

    increasing/decreasing: Spearman rank correlation of the cell means with ``vs`` >= 0.8
    in magnitude with the right sign; flat: every mean within ``rtol`` (default 0.25) of the
    reference cell ``ref`` (default the first); below/above: every mean beyond ``value``.
    """
    results = []
    for exp in scenario.expect:
        metric = exp["metric"]
        sub = _select(agg, exp.get("where", {}))
        col = f"{metric}_mean"
        res = {**exp, "holds": None, "detail": ""}
        if col not in sub.columns or sub.empty:
            res["detail"] = "no data"
            results.append(res)
            continue
        for_each = exp.get("for_each")
        subsets = [(k, s) for k, s in sub.groupby(for_each, sort=False)] if for_each else [("all", sub)]
        verdicts, details = [], []
        for label, s in subsets:
            ok, detail = _check_one(s, col, exp)
            verdicts.append(ok)
            details.append(f"{label}: {detail}" if for_each else detail)
        # a subset with nothing to compare (e.g. its other cells' datasets are missing) is untested
        holds = None if None in verdicts else all(verdicts)
        res.update(holds=holds, detail="; ".join(details))
        results.append(res)
    return results


def _check_one(s: pd.DataFrame, col: str, exp: dict[str, Any]) -> tuple[bool | None, str]:
    """(holds, detail); holds is None when the cells leave nothing to compare."""
    trend = exp["trend"]
    if trend in ("increasing", "decreasing"):
        m = s.groupby(exp["vs"], sort=True)[col].mean()
        if len(m) < 2:
            return None, "fewer than two values: not tested"
        with warnings.catch_warnings():  # constant means: rho is NaN, the check fails
            warnings.simplefilter("ignore", stats.ConstantInputWarning)
            rho = stats.spearmanr(m.index.to_numpy(float), m.to_numpy()).statistic
        sign = 1 if trend == "increasing" else -1
        return bool(sign * rho >= 0.8), f"Spearman rho = {rho:.2f} ({m.iloc[0]:.3g} -> {m.iloc[-1]:.3g})"
    if trend == "flat":
        axis, rtol = exp["vs"], float(exp.get("rtol", 0.25))
        ref = s[s[axis] == exp["ref"]] if "ref" in exp else s.iloc[:1]
        if ref.empty or s[axis].nunique() < 2:
            return None, f"nothing to compare with {exp.get('ref', 'the first cell')}: not tested"
        r = float(ref[col].mean())
        dev = float(np.max(np.abs(s[col] - r)) / abs(r)) if r else float("inf")
        return bool(dev <= rtol), f"max relative change {dev:.2f} vs {exp.get('ref', 'first')} (tolerance {rtol})"
    if trend in ("below", "above"):
        v = float(exp["value"])
        worst = float(s[col].max() if trend == "below" else s[col].min())
        ok = worst < v if trend == "below" else worst > v
        return bool(ok), f"{'max' if trend == 'below' else 'min'} = {worst:.3g} ({trend} {v:g} expected)"
    raise ValueError(f"unknown trend {trend!r}")


# ---- writing ----------------------------------------------------------------------------

def write_outputs(scenario: Scenario, records: list[PointRecord], summary: RunSummary | None,
                  out_dir: Path, run_info: dict[str, Any] | None = None) -> dict[str, Any]:
    """Write every result file of one scenario into a temporary sibling folder that then
    replaces ``out_dir`` whole (a killed run leaves the old results or the new ones);
    return the provenance dict written."""
    from ..files import atomic_folder

    with atomic_folder(out_dir) as tmp:
        return _write_outputs_into(scenario, records, summary, tmp, run_info)


def _write_outputs_into(scenario: Scenario, records: list[PointRecord], summary: RunSummary | None,
                        out_dir: Path, run_info: dict[str, Any] | None = None) -> dict[str, Any]:
    """Write every result file of one scenario into ``out_dir``; return the provenance dict written."""
    from .scenario_plots import plot_scenario

    out_dir.mkdir(parents=True, exist_ok=True)
    tidy = tidy_frame(scenario, records)
    tidy.to_csv(out_dir / "tidy.csv", index=False)
    agg = aggregate_frame(tidy, scenario)
    agg.to_csv(out_dir / "aggregate.csv", index=False)
    (out_dir / "aggregate.md").write_text(aggregate_markdown(agg, scenario) if not agg.empty else "no successful points\n")
    pivot = pivot_markdown(agg, scenario)
    if pivot:
        (out_dir / "table.md").write_text(pivot)
    # means and fits take the optimal points only (the plots and fits see no other)
    in_means = [r for r in records if r.ok and r.outcome.get("status") in OPTIMAL]
    used = tidy[included(tidy)] if not tidy.empty else tidy
    extras = plot_scenario(scenario, used, agg, in_means, out_dir) if not used.empty else {}
    checks = evaluate_checks(agg, scenario) if not agg.empty else []
    (out_dir / "checks.json").write_text(json.dumps(checks, indent=2, default=str) + "\n")
    failed = [r for r in records if not r.ok]
    prov = {
        "scenario": scenario.name, "title": scenario.title, "paper_ref": scenario.paper_ref,
        "scenario_file": str(scenario.path.name), "config": scenario.raw,
        "n_points": len(records), "n_failed": len(failed),
        "n_not_optimal": int((~included(tidy)).sum()) - len(failed) if not tidy.empty else 0,
        "not_optimal": [{"point": r.point.describe(), "status": r.outcome.get("status")}
                        for r in records if r.ok and r.outcome.get("status") not in OPTIMAL],
        "solver_status_counts": tidy["status"].value_counts().to_dict(),
        "failures": [{"point": r.point.describe(), "error": r.outcome.get("error")} for r in failed],
        "seeds": {"seed": scenario.seed, "replicates": scenario.replicates,
                  "rng": "numpy default_rng([seed, replicate, step index]) per perturbation step"},
        "datasets": sorted({dataset_meta(r.point.dataset)["dataset"] for r in records}),
        "dataset_sha256": sorted({r.material["dataset_sha256"] for r in records}),
        "source_sha256": sorted({r.material["source_sha256"] for r in records}),
        "solvers": sorted({f"{r.material['solver']['name']} {r.material['solver']['version']}" for r in records
                           if r.material.get("solver", {}).get("name")}),
        "methods": sorted({f"{r.material['method']['name']} {r.material['method']['version']}" for r in records
                           if r.material.get("method")}),
        "evaluators": sorted({f"{r.point.evaluator} (code {r.material['code']['evaluator'][:12]})" for r in records}),
        "code_sha256": {k: sorted({r.material["code"][k] for r in records if k in r.material["code"]})
                        for k in sorted({k for r in records for k in r.material["code"]})},
        "compute_s_total": float(np.nansum([o.get("elapsed_s", np.nan) for o in {r.key: r.outcome for r in records}.values()])),
        "n_from_cache": sum(r.cached for r in records),
        "extras": extras,
        **(run_info or {}),
        **provenance(),
    }
    (out_dir / "provenance.json").write_text(json.dumps(prov, indent=2, default=str) + "\n")
    return prov
