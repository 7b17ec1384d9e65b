"""The report's view of the published comparison: counts per verdict class, the hypotheses with
their measured outcomes, the largest differences with their cause, and per-section tables. Every
sentence about a cause is rendered from harness/reference/hypotheses.toml and results/."""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd

from ..sweep.spec import Scenario
from .published import PAPER_TABLES, RULE, VERDICTS, fit_readings, load_published, regression_rows, tolerance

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


def _text(v: Any) -> str:
    return v if isinstance(v, str) else ""


def comparison_markdown(rows: pd.DataFrame) -> str:
    """Published beside regenerated (mean ± sd), with the verdict and its hypotheses, as a Markdown table."""
    head = ("| row | column | published | regenerated (mean ± sd) | n | verdict | hypothesis | note |\n"
            "|---|---|---|---|---|---|---|---|\n")
    body = "".join(f"| {r.row} | {r.column} | {_num(r.published)} | {_num(r.regenerated, r.regenerated_sd)} | "
                   f"{r.n_replicates} | {r.verdict} | {_text(r.hypothesis)} | {_text(r.note)} |\n"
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


def _first_cause(cause: Any) -> str:
    """The deciding hypothesis's outcome, and how many more were tested on the row."""
    parts = [c for c in _text(cause).split(" | ") if c]
    if not parts:
        return ""
    return parts[0] + (f" (+{len(parts) - 1} more tested, see `published_comparison.csv`)" if len(parts) > 1 else "")


def _class_table(frame: pd.DataFrame) -> list[str]:
    lines = ["| source | " + " | ".join(VERDICTS) + " |", "|---|" + "---|" * len(VERDICTS)]
    for t, v in frame.groupby("table", sort=False)["verdict"]:
        counts = v.value_counts()
        lines.append(f"| {t} | " + " | ".join(str(int(counts.get(k, 0))) for k in VERDICTS) + " |")
    return lines + [""]


def hypotheses_lines(frame: pd.DataFrame) -> list[str]:
    """Each hypothesis with its measured outcome (from the rows it was tested on)."""
    entries = frame.attrs.get("hypotheses", [])
    if not entries:
        return []
    lines = ["Hypotheses (`harness/reference/hypotheses.toml`; outcomes computed from the results when this "
             "report is written):", "", "| id | statement | tested by | outcome | rows | a measurement |",
             "|---|---|---|---|---|---|"]
    for h, t in entries:
        n = t["supported"] + t["refuted"]
        status = ("untested" if n == 0 else "supported" if t["refuted"] == 0 else "refuted" if t["supported"] == 0
                  else f"supported on {t['supported']}, refuted on {t['refuted']}")
        example = t["example"].text() if t["example"] is not None else "—"
        lines.append(f"| `{h.id}` | {h.statement} | {', '.join(f'`{x}`' for x in h.tested_by)} | {status} | "
                     f"{n} | {example} |")
    return lines + [""]


def summary_markdown(frame: pd.DataFrame, results: Path, top: int = 14, per_source: int = 3) -> list[str]:
    """The head of results/README.md: counts per verdict class, the hypotheses, the largest differences."""
    lines = [f"**Published numbers** (`published_comparison.csv`, {len(frame)} numbers from "
             "`harness/reference/published_values.toml`): " + verdict_counts(frame) + f". Rule: {RULE}.", ""]
    lines += _class_table(frame) + hypotheses_lines(frame)
    untested = frame[(frame["verdict"] == "differs_cause_unknown") & (frame["hypothesis"].fillna("") == "")]
    if len(untested):
        lines += [f"**{len(untested)} differing numbers have no tested hypothesis**: " + ", ".join(
            f"{r.table} {r.row} {r.column} {r.metric}" for r in untested.itertuples()) + ".", ""]
    differs = frame[~frame["verdict"].isin(["agrees", "not_comparable"]) & frame["abs_diff"].notna()].copy()
    if differs.empty:
        return lines
    differs["excess"] = _excess(differs)
    # the worst few of each source, so one table's many differences do not hide the others'
    differs = differs.sort_values("excess", ascending=False).groupby("table", sort=False).head(per_source).head(top)
    lines += ["Largest differences (|diff| in units of the agreement band), with the verdict and the outcome of "
              "the hypothesis that decided it:", "",
              "| source | row | column | metric | published | regenerated | × band | verdict | cause |",
              "|---|---|---|---|---|---|---|---|---|"]
    for _, r in differs.iterrows():
        lines.append(f"| {r['table']} | {r['row']} | {r['column']} | {r['metric']} | {_num(r['published'])} | "
                     f"{_num(r['regenerated'], r['regenerated_sd'])} | {r['excess']:.1f} | {r['verdict']} | "
                     f"{_first_cause(r['cause'])} |")
    return lines + [""]


def fit_readings_markdown(results: Path, published: dict[str, Any]) -> list[str]:
    """Eq. 28's a and Eq. 29's b, c, d under each reading of the fit (``fit_readings``), beside the paper's."""
    rows = fit_readings(results)
    if not rows:
        return ["*Eq. 28-29 readings: results/fig17 not regenerated.*", ""]
    reg = regression_rows(published["regression"], results)
    lines = ["| reading | points | A range | a (Eq. 28) | b | c | d |", "|---|---|---|---|---|---|---|"]
    for r in rows:
        lines.append(f"| {r['reading']} | {r['n_points']} | {r['A_range'][0]:.2g} – {r['A_range'][1]:.3g} | "
                     f"{r['a']:.3f} ± {r['a_sd']:.2g} | " + " | ".join(
                         f"{r[k]:.3g}" if k in r else "—" for k in "bcd") + " |")
    lines.append("| paper | | | " + " | ".join(f"{x.published:g}" for x in reg) + " |")
    return lines + [""]


def differences_markdown(results: Path, frame: pd.DataFrame, published: dict[str, Any] | None = None) -> str:
    """The report's section on the published numbers that do not agree: each row grouped under the
    hypotheses tested on it, with the outcome on that row."""
    published = published or load_published()
    out = ["## Published numbers that do not agree, by hypothesis", "",
           "Each row's verdict, the hypotheses tested on it and their outcome on that row "
           "(`published_comparison.csv`, columns `verdict`, `hypothesis`, `cause`).", ""]
    rows = frame[~frame["verdict"].isin(["agrees"])]
    for h, t in frame.attrs.get("hypotheses", []):
        mine = rows[rows["hypothesis"].fillna("").str.split("; ").map(lambda ids: h.id in ids)]
        if mine.empty:
            continue
        out += [f"### `{h.id}`", "", h.statement + f" Tested by {', '.join(f'`{x}`' for x in h.tested_by)}.", "",
                "| source | row | column | metric | published | regenerated | exact answer | verdict | outcome here |",
                "|---|---|---|---|---|---|---|---|---|"]
        for r in mine.itertuples():
            here = next((c.split(": ", 1)[1] for c in _text(r.cause).split(" | ") if c.startswith(h.id + ":")), "")
            out.append(f"| {r.table} | {r.row} | {r.column} | {r.metric} | {_num(r.published)} | "
                       f"{_num(r.regenerated, r.regenerated_sd)} | {_num(r.exact)} | {r.verdict} | {here} |")
        out.append("")
    out += ["### Eqs. 28-29: the fit under each reading", ""] + fit_readings_markdown(results, published)
    return "\n".join(out)
