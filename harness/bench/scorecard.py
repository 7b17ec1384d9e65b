"""Scorecards: per method and error source, the errors (f_e, theta_e, zeroed fraction,
stress error), the solve time as a ratio to the suite's reference method in the same run,
and the failures; and the regression check of one scorecard against a stored one.

Only optimal points enter a cell's means; the others are counted in ``failed`` (a method
that raised, returned a wrong shape or NaN, or a solve that was not optimal).
"""

from __future__ import annotations

import json
import math
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd

from ..errors import UserError
from ..inference.metrics import metric_facts

#: what a scorecard reports per cell (means over the optimal points of the cell)
SCORE_METRICS = ("f_e", "theta_e_deg", "zeroed_fraction", "f_e_strong2", "sigma_e_33")
#: a cell moves when |change| > max(SPREADS x standard error of the change, the metric's
#: registered floor), or when it leaves the metric's exact level (MetricFacts.leaves_exact)
SPREADS = 3.0
#: a method's speed regresses when its time ratio to the reference grows by this factor
TIME_TOLERANCE = 1.5
FORMAT = 1


def tidy_points(records) -> pd.DataFrame:
    """One row per point: method, error, dataset, replicate, status, ok, metrics."""
    rows = []
    for r in records:
        out = r.outcome
        row = {"method": r.point.labels["method"], "error": r.point.labels["error"],
               "dataset": r.point.labels["dataset_name"], "replicate": r.point.replicate,
               "ok": bool(out.get("ok")), "status": out.get("status", "error"),
               "failure": out.get("error", ""), "cached": r.cached}
        row.update(out.get("metrics", {}))
        rows.append(row)
    return pd.DataFrame(rows)


def scorecard(tidy: pd.DataFrame, reference: str) -> dict[str, Any]:
    """The scorecard as a JSON-able dict: cells[method][error] and totals[method]."""
    good = tidy["ok"] & (tidy["status"] == "optimal")
    cells: dict[str, dict[str, Any]] = {}
    for (method, error), g in tidy.groupby(["method", "error"], sort=False):
        ok = g[good.loc[g.index]]
        cell: dict[str, Any] = {"n_points": int(len(g)), "n_optimal": int(len(ok)),
                                "failed": int(len(g) - len(ok)),
                                "failures": sorted({f"{s}: {f}"[:500] for s, f in zip(g["status"], g["failure"])
                                                    if s != "optimal"})}
        for m in SCORE_METRICS:
            if m in ok.columns and len(ok):
                cell[m] = float(ok[m].mean())
                cell[f"{m}_se"] = _standard_error(ok, m)
        if "solve_time_s" in ok.columns and len(ok):
            cell["solve_time_s"] = float(ok["solve_time_s"].median())
        cells.setdefault(method, {})[error] = cell
    totals: dict[str, dict[str, Any]] = {}
    ref_time = _total_time(tidy[good], reference)
    for method, g in tidy.groupby("method", sort=False):
        ok = g[good.loc[g.index]]
        t = _total_time(tidy[good], method)
        totals[method] = {"n_points": int(len(g)), "failed": int(len(g) - len(ok)),
                          "solve_time_s": t,
                          "time_ratio_to_reference": t / ref_time if ref_time and math.isfinite(t) else math.nan,
                          **{m: float(ok[m].mean()) if m in ok.columns and len(ok) else math.nan
                             for m in SCORE_METRICS}}
    return {"format": FORMAT, "reference": reference, "metrics": list(SCORE_METRICS), "cells": cells,
            "totals": totals}


def _standard_error(ok: pd.DataFrame, metric: str) -> float:
    """Standard error of a cell mean from its replicate spread within each dataset."""
    var = ok.groupby("dataset")[metric].var(ddof=1).fillna(0.0)
    n = len(ok)
    return float(math.sqrt(var.mean() / n)) if n else math.nan


def _total_time(good: pd.DataFrame, method: str) -> float:
    """Median solve time of a method over the points every method solved (same problems)."""
    if "solve_time_s" not in good.columns or method not in set(good["method"]):
        return math.nan
    return float(good.loc[good["method"] == method, "solve_time_s"].median())


# ---- regression mode -----------------------------------------------------------------------

@dataclass(frozen=True)
class Move:
    method: str
    error: str
    metric: str
    baseline: float
    current: float
    threshold: float
    verdict: str  # "worse", "better" or "changed" (a metric without a direction, MetricFacts.verdict)

    @property
    def worse(self) -> bool:
        return self.verdict == "worse"

    def line(self) -> str:
        d = self.current - self.baseline
        rel = f", {d / self.baseline:+.0%}" if self.baseline else ""
        return (f"{self.verdict.upper() if self.worse else self.verdict:<6} {self.method} / {self.error} / {self.metric}: "
                f"{self.baseline:.4g} -> {self.current:.4g} ({d:+.3g}{rel}; threshold {self.threshold:.2g})")


def compare(current: dict[str, Any], baseline: dict[str, Any], check_time: bool = True) -> tuple[list[Move], list[str]]:
    """(cells that moved beyond their spread or floor, notes). Methods are matched by label;
    a method of this run that the baseline lacks is compared with the baseline's only method
    when it has one (e.g. ``method3(lam=100)`` against a baseline of ``method3``)."""
    notes: list[str] = []
    pairs = []
    for c in current["cells"]:
        if c in baseline["cells"]:
            pairs.append((c, c))
        elif len(baseline["cells"]) == 1:
            (b,) = baseline["cells"]
            pairs.append((c, b))
            notes.append(f"comparing method {c!r} with the baseline's {b!r}")
    if not pairs:
        raise UserError(f"no method of this run ({', '.join(current['cells'])}) is in the baseline "
                        f"({', '.join(baseline['cells'])}): nothing to compare")
    moves: list[Move] = []
    for cur_m, base_m in pairs:
        for error, base in baseline["cells"][base_m].items():
            cur = current["cells"][cur_m].get(error)
            if cur is None:
                notes.append(f"{cur_m} / {error}: in the baseline, not in this run")
                continue
            if cur["failed"] > base["failed"]:
                moves.append(Move(cur_m, error, "failed", base["failed"], cur["failed"], 0, "worse"))
            for m in baseline.get("metrics", SCORE_METRICS):
                if m not in base or m not in cur:
                    continue
                b, c = base[m], cur[m]
                if not (math.isfinite(b) and math.isfinite(c)):
                    continue
                facts = metric_facts(m)
                se = math.hypot(base.get(f"{m}_se", 0.0) or 0.0, cur.get(f"{m}_se", 0.0) or 0.0)
                threshold = max(SPREADS * se, facts.floor)
                if abs(c - b) > threshold or facts.leaves_exact(b, c):
                    moves.append(Move(cur_m, error, m, b, c, threshold, facts.verdict(b, c)))
        if not check_time:
            continue
        rb = baseline["totals"][base_m].get("time_ratio_to_reference", math.nan)
        rc = current["totals"][cur_m].get("time_ratio_to_reference", math.nan)
        if math.isfinite(rb) and math.isfinite(rc) and rb > 0 and rc / rb > TIME_TOLERANCE:
            moves.append(Move(cur_m, "(all)", "time ratio to reference", rb, rc, TIME_TOLERANCE * rb, "worse"))
    moves.sort(key=lambda mv: (("worse", "better", "changed").index(mv.verdict), -abs(mv.current - mv.baseline) / (mv.threshold or 1)))
    return moves, notes


# ---- writing -------------------------------------------------------------------------------

def markdown(card: dict[str, Any], suite_title: str) -> str:
    """The scorecard as Markdown: one table per method (error sources as rows), then totals."""
    lines = [f"# Scorecard: {suite_title}", "",
             f"Means over the optimal points of each cell (f_e, zeroed fraction and sigma_e as fractions, theta_e "
             f"in degrees); solve time: median seconds; time ratio: against `{card['reference']}` in the same run.", ""]
    head = ["method", "points", "failed", *card["metrics"], "median solve (s)", "time ratio"]
    lines += ["| " + " | ".join(head) + " |", "|" + "---|" * len(head)]
    for m, t in card["totals"].items():
        lines.append("| " + " | ".join([f"`{m}`", str(t["n_points"]), str(t["failed"]),
                                        *[_num(t.get(k)) for k in card["metrics"]],
                                        _num(t["solve_time_s"]), _num(t["time_ratio_to_reference"])]) + " |")
    errors = list(dict.fromkeys(e for cells in card["cells"].values() for e in cells))
    for metric in card["metrics"]:
        lines += ["", f"## {metric}", "", "| error | " + " | ".join(f"`{m}`" for m in card["cells"]) + " |",
                  "|---|" + "---|" * len(card["cells"])]
        for e in errors:
            row = []
            for m in card["cells"]:
                c = card["cells"][m].get(e, {})
                txt = _num(c.get(metric))
                if c.get("failed"):
                    txt += f" ({c['failed']} of {c['n_points']} failed)"
                row.append(txt)
            lines.append(f"| {e} | " + " | ".join(row) + " |")
    return "\n".join(lines) + "\n"


def _num(v: Any) -> str:
    return "—" if v is None or (isinstance(v, float) and not math.isfinite(v)) else f"{v:.3g}"


def figures(card: dict[str, Any], out_dir: Path) -> list[str]:
    """heatmap.png (methods x error sources, f_e and theta_e) and error_vs_time.png."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    methods = list(card["cells"])
    errors = list(dict.fromkeys(e for cells in card["cells"].values() for e in cells))
    width = 4 + 1.1 * len(errors) + 0.06 * max(len(m) for m in methods)
    fig, axes = plt.subplots(1, 2, figsize=(width, 2 + 0.5 * len(methods)), squeeze=False, layout="constrained")
    for ax, metric in zip(axes[0], ("f_e", "theta_e_deg")):
        data = np.array([[card["cells"][m].get(e, {}).get(metric, np.nan) for e in errors] for m in methods])
        im = ax.imshow(data, aspect="auto", cmap="viridis")
        ax.set_xticks(range(len(errors)), errors, rotation=45, ha="right", fontsize=8)
        ax.set_yticks(range(len(methods)), methods, fontsize=8)
        for (i, j), v in np.ndenumerate(data):
            ax.text(j, i, "—" if np.isnan(v) else f"{v:.3g}", ha="center", va="center", fontsize=7, color="w")
        ax.set_title(metric_facts(metric).label, fontsize=9)
        fig.colorbar(im, ax=ax, shrink=0.8)
    fig.savefig(out_dir / "heatmap.png", dpi=130)
    plt.close(fig)
    fig, ax = plt.subplots(figsize=(5, 3.5))
    for m, t in card["totals"].items():
        ax.scatter(t["time_ratio_to_reference"], t["f_e"], label=m)
    ax.set_xlabel(f"median solve time / {card['reference']}'s (same run)")
    ax.set_ylabel(r"$f_e$ (mean over the suite)")
    _log_ticks(ax, [t["time_ratio_to_reference"] for t in card["totals"].values()])
    ax.grid(alpha=0.3)
    ax.legend(fontsize=7)
    fig.tight_layout()
    fig.savefig(out_dir / "error_vs_time.png", dpi=130)
    plt.close(fig)
    return ["heatmap.png", "error_vs_time.png"]


def _log_ticks(ax, ratios: list[float]) -> None:
    """A log x-axis around ``ratios`` (and 1, the reference) with plain labels (0.6 0.7 ... in
    half a decade, 0.2 0.5 1 2 in two, powers of ten beyond) that do not overlap, no minor labels."""
    from matplotlib.ticker import FuncFormatter, LogLocator, NullFormatter

    good = [r for r in ratios if np.isfinite(r) and r > 0] + [1.0]
    lo, hi = min(good) / 1.5, max(good) * 1.5
    decades = np.log10(hi / lo)  # the denser the labels, the narrower the range they fit in
    subs = next(s for span, s in ((0.7, tuple(range(1, 10))), (1.2, (1, 2, 3, 5)), (2.5, (1, 2, 5)),
                                  (np.inf, (1,))) if decades <= span)
    ticks = np.array([v * 10.0**k for k in range(int(np.floor(np.log10(lo))) - 1, int(np.ceil(np.log10(hi))) + 1)
                      for v in subs])
    ax.set_xscale("log")
    ax.set_xlim(ticks[ticks <= lo].max(), ticks[ticks >= hi].min())  # both ends labelled
    ax.xaxis.set_major_locator(LogLocator(base=10, subs=[float(v) for v in subs], numticks=12 if len(subs) > 1 else 6))
    ax.xaxis.set_major_formatter(FuncFormatter(lambda v, _: f"{v:g}"))
    ax.xaxis.set_minor_formatter(NullFormatter())


def load_scorecard(path: Path) -> dict[str, Any]:
    """A stored scorecard (scorecard.json, or a folder holding one)."""
    path = Path(path)
    if path.is_dir():
        path = path / "scorecard.json"
    try:
        card = json.loads(path.read_text())
    except FileNotFoundError:
        raise UserError(f"--baseline {path}: no such scorecard (write one with --save-baseline)") from None
    except ValueError as err:
        raise UserError(f"--baseline {path}: not a scorecard JSON file ({err})") from None
    for key in ("cells", "totals", "metrics"):
        if key not in card:
            raise UserError(f"--baseline {path}: not a scorecard (no {key!r})")
    return card
