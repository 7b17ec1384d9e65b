"""Compare two result folders cell by cell and say what got worse, what got better, and by how much.

A cell is one row of ``results/<scenario>/aggregate.csv`` (one point of the sweep, mean
and sd over replicates); a *cell-metric* is one metric of one cell. It **moved** when

    |mean_fresh - mean_base| > k * max(sd_base, sd_fresh) + rtol * max(|mean_base|, |mean_fresh|) + floor

``floor`` is the metric's registered absolute floor (``MetricFacts.floor``, the
solver-invariance tolerance: 1e-4 for fractions, 0.05 deg, 0.5 for counts), so a spread-free
cell (one replicate, or a deterministic chain) is judged against it instead of an sd of
zero; a column no metric registers (a custom evaluator's) has the floor UNREGISTERED_FLOOR.
A cell-metric whose baseline or fresh value is at the metric's exact level and the other
EXACT_JUMP times above it also moved, whatever the floor (``MetricFacts.leaves_exact``).

Direction: the registered one (``MetricFacts.direction``, the same that ``harness bench
--baseline`` reads): lower, higher, closer to zero (the signed errors), or none (counts, the
noise amplitude, the zeroed fraction), reported as ``changed``, neither worse nor better. A
metric that became NaN is worse; an unregistered column has no direction.
Timings (``solve_time_s``, ``elapsed_s``) are never compared across runs: see
``timing_ratios``, which compares two result folders computed in one run.
Moves are ranked by |change| divided by the metric's typical size (the median |baseline
mean| over the compared cells, at least the floor), which puts metrics of different
units on one scale.
"""

from __future__ import annotations

import difflib
import fnmatch
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import pandas as pd

from ..errors import UserError
from ..inference.metrics import MetricFacts, metric_facts
from .outputs import CELL_COLUMNS

_STATS = ("_mean", "_sd")
TIMINGS = ("solve_time_s", "elapsed_s")
#: what "better" means for each direction (for the printed legend)
DIRECTION_TEXT = {"lower": "lower is better", "higher": "higher is better", "zero": "closer to 0 is better",
                  "none": "no direction"}
#: the absolute floor of a column no metric registers (a custom evaluator's)
UNREGISTERED_FLOOR = 1e-9


def _facts(metric: str) -> MetricFacts | None:
    try:
        return metric_facts(metric)
    except KeyError:
        return None


def direction(metric: str) -> str:
    """The registered direction of a metric ("none" for an unregistered column)."""
    facts = _facts(metric)
    return facts.direction if facts else "none"


def floor(metric: str) -> float:
    """The absolute change below which a cell never counts as moved (units of the metric)."""
    facts = _facts(metric)
    return facts.floor if facts else UNREGISTERED_FLOOR


@dataclass(frozen=True)
class Move:
    """One cell-metric that moved beyond its spread."""

    scenario: str
    cell: str
    metric: str
    base_mean: float
    base_sd: float
    fresh_mean: float
    fresh_sd: float
    verdict: str  # "worse", "better" or "changed"
    score: float = 0.0  # |change| / the metric's typical size (for ranking)

    @property
    def delta(self) -> float:
        return self.fresh_mean - self.base_mean

    @property
    def relative(self) -> float:
        """Change / |baseline mean| (NaN when the baseline is 0 or NaN)."""
        return self.delta / abs(self.base_mean) if self.base_mean else float("nan")

    @property
    def spread(self) -> float:
        return max(self.base_sd, self.fresh_sd)

    def describe(self) -> str:
        rel = self.relative
        if not np.isfinite(rel):
            rel = ""
        elif abs(rel) > 10:
            rel = f", x{self.fresh_mean / self.base_mean:.3g}"
        else:
            rel = f", {rel:+.0%}"
        sd = f", {abs(self.delta) / self.spread:.1f} sd" if self.spread > 0 else ", no replicate spread"
        return (f"{self.verdict:<7} {self.scenario} [{self.cell}] {self.metric}: {self.base_mean:.4g} -> "
                f"{self.fresh_mean:.4g} ({self.delta:+.3g}{rel}{sd})")


@dataclass
class MetricTally:
    compared: int = 0
    worse: int = 0
    better: int = 0
    changed: int = 0


@dataclass
class Comparison:
    """Everything ``harness compare`` found."""

    scenarios: list[str]
    n_cells: int
    moves: list[Move]
    missing: list[str]
    tally: dict[str, MetricTally] = field(default_factory=dict)

    @property
    def worse(self) -> list[Move]:
        return [m for m in self.moves if m.verdict == "worse"]

    @property
    def regression(self) -> bool:
        """Something got worse, or went missing."""
        return bool(self.worse or self.missing)


def _keys(frame: pd.DataFrame) -> list[str]:
    """The columns that name a cell: the sweep axes and the dataset's, which aggregate.csv puts
    before its counts (CELL_COLUMNS, from n_replicates on); what follows (statistics, counts,
    the optimum's columns such as exact_f_e) describes the cell."""
    cols = list(frame.columns)
    if "n_replicates" in cols:
        return cols[:cols.index("n_replicates")]
    return [c for c in cols if not c.endswith(_STATS) and c not in CELL_COLUMNS]


def metrics_of(frame: pd.DataFrame) -> list[str]:
    """Metric names of an aggregate table (timings left out)."""
    return [c[:-5] for c in frame.columns if c.endswith("_mean") and c[:-5] not in TIMINGS]


def select_metrics(available: list[str], patterns: list[str] | None) -> list[str]:
    """The metrics matching ``patterns`` (names or shell globs such as ``sigma_e_*``); all without."""
    if not patterns:
        return available
    chosen = [m for m in available if any(fnmatch.fnmatchcase(m, p) for p in patterns)]
    unmatched = [p for p in patterns if not any(fnmatch.fnmatchcase(m, p) for m in available)]
    if unmatched:
        hints = "; ".join(f"{p!r}: did you mean {', '.join(c)}?" for p in unmatched
                          if (c := difflib.get_close_matches(p, available, n=3)))
        raise UserError(f"--metrics {', '.join(unmatched)}: no such metric in the compared results"
                        + (f" ({hints})" if hints else "") + f"; available: {', '.join(available)}")
    return chosen


def _verdict(metric: str, base: float, fresh: float) -> str:
    facts = _facts(metric)
    if facts:
        return facts.verdict(base, fresh)
    return "worse" if np.isnan(fresh) else "changed"


def _cells(name: str, base: pd.DataFrame, fresh: pd.DataFrame, metrics: list[str], missing: list[str],
           subset: bool = False):
    """(cell label, baseline row, fresh row) of every cell present in both tables; ``subset``: the
    fresh run covers only some cells on purpose (a --set sweep), so the others are not missing."""
    keys = _keys(base)
    # the label: the sweep axes and the dataset name (the columns after it only describe the dataset)
    shown = keys[:keys.index("dataset") + 1] if "dataset" in keys else keys
    b = base.set_index(keys) if keys else base
    f = fresh.set_index([c for c in keys if c in fresh.columns]) if keys else fresh
    for cell, row in b.iterrows():
        label = ", ".join(f"{kk}={v}" for kk, v in zip(keys, np.atleast_1d(cell)) if kk in shown)
        if cell not in f.index:
            if not subset:
                missing.append(f"{name}: cell [{label}] missing from the fresh results")
            continue
        frow = f.loc[cell]
        if isinstance(frow, pd.DataFrame):
            frow = frow.iloc[0]
        # optimal points (n_replicates before aggregate.csv counted the degenerate ones apart)
        n_base, n_fresh = (int(r.get("n_optimal", r.get("n_replicates", 0)) or 0) for r in (row, frow))
        if n_fresh < n_base:  # failed (or non-optimal) points left the fresh means
            missing.append(f"{name}: [{label}] {n_fresh} of {n_base} optimal replicates in the fresh results")
        d_base, d_fresh = (int(r.get("n_degenerate", 0) or 0) for r in (row, frow))
        if "n_degenerate" in row.index and d_fresh > d_base:  # (a baseline from before the count: no test)  # more optima collapsed to f = 0: they left the fresh means, which may not move
            missing.append(f"{name}: [{label}] {d_fresh} replicate(s) with every force zero in the fresh results, "
                           f"{d_base} in the baseline")
        absent = [m for m in metrics if f"{m}_mean" in row.index and f"{m}_mean" not in frow.index]
        missing += [f"{name}: [{label}] metric {m} missing from the fresh results" for m in absent]
        yield label, row, frow


def compare_results(baseline: Path, fresh: Path, names: list[str], *, metrics: list[str] | None = None,
                    k: float = 1.0, rtol: float = 1e-3, subset: bool = False) -> Comparison:
    """Compare results/<name>/aggregate.csv of every named scenario; raise UserError when nothing is compared.
    ``subset``: baseline cells the fresh run did not cover are left out, not missing."""
    tables, missing = {}, []
    for name in names:
        bpath, fpath = baseline / name / "aggregate.csv", fresh / name / "aggregate.csv"
        if not bpath.is_file():
            missing.append(f"{name}: no aggregate.csv in the baseline {baseline}")
            continue
        if not fpath.is_file():
            missing.append(f"{name}: no fresh aggregate.csv (the fresh run wrote nothing for it)")
            continue
        tables[name] = (pd.read_csv(bpath), pd.read_csv(fpath))
    if not tables:
        raise UserError(f"nothing to compare: none of {', '.join(names) or 'no scenarios'} has results in both "
                        f"{baseline} and {fresh}" + ("".join(f"\n  {m}" for m in missing)))
    available = list(dict.fromkeys(m for b, _ in tables.values() for m in metrics_of(b)))
    chosen = select_metrics(available, metrics)
    rows: list[tuple[str, str, str, float, float, float, float]] = []
    n_cells = 0
    for name, (base, fr) in tables.items():
        for label, row, frow in _cells(name, base, fr, chosen, missing, subset):
            n_cells += 1
            for m in chosen:
                if f"{m}_mean" not in row.index or f"{m}_mean" not in frow.index:
                    continue
                bm, fm = float(row[f"{m}_mean"]), float(frow[f"{m}_mean"])
                bs, fs = (float(np.nan_to_num(v)) for v in (row[f"{m}_sd"], frow[f"{m}_sd"]))
                if np.isnan(bm) and np.isnan(fm):
                    continue
                rows.append((name, label, m, bm, bs, fm, fs))
    tally = {m: MetricTally() for m in chosen}
    for r in rows:
        tally[r[2]].compared += 1
    tally = {m: t for m, t in tally.items() if t.compared}
    if not tally:
        raise UserError(f"nothing to compare: {n_cells} cell(s) of {', '.join(tables)} but no value of the "
                        f"metric(s) {', '.join(chosen)} in both")
    scale = {m: max(float(np.nanmedian([abs(r[3]) for r in rows if r[2] == m] or [0.0])), floor(m)) for m in tally}
    moves = []
    for name, label, m, bm, bs, fm, fs in rows:
        tol = k * max(bs, fs) + rtol * np.nanmax([abs(bm), abs(fm)]) + floor(m)
        facts = _facts(m)
        # False when exactly one is NaN: that is a move
        if np.abs(fm - bm) <= tol and not (facts and facts.leaves_exact(bm, fm)):
            continue
        verdict = _verdict(m, bm, fm)
        setattr(tally[m], verdict, getattr(tally[m], verdict) + 1)
        score = abs(fm - bm) / scale[m] if np.isfinite(fm - bm) else np.inf
        moves.append(Move(name, label, m, bm, bs, fm, fs, verdict, score))
    moves.sort(key=lambda mv: (mv.verdict != "worse", -mv.score))
    return Comparison(scenarios=list(tables), n_cells=n_cells, moves=moves, missing=missing, tally=tally)


# ---- timings: two result folders of one run --------------------------------------------------

@dataclass(frozen=True)
class TimingRatio:
    """Solve time of a candidate over a reference, both computed in the same run (median over points)."""

    scenario: str
    n_points: int
    median: float
    low: float  # 10th percentile of the per-point ratios
    high: float  # 90th percentile


def timing_ratios(candidate: Path, reference: Path, names: list[str],
                  reference_suffix: str = "") -> list[TimingRatio]:
    """Per scenario: median of candidate/reference ``solve_time_s`` over the points both computed now.

    The two folders must come from one run (same machine, same load); points served from the
    cache (``cached`` in tidy.csv) are left out, since they were timed in another run.
    """
    out = []
    for name in names:
        cpath, rpath = candidate / name / "tidy.csv", reference / f"{name}{reference_suffix}" / "tidy.csv"
        agg = candidate / name / "aggregate.csv"
        if not (cpath.is_file() and rpath.is_file() and agg.is_file()):
            continue
        on = [c for c in _keys(pd.read_csv(agg, nrows=1)) if c != "dataset"] + ["dataset", "replicate"]
        c, r = pd.read_csv(cpath), pd.read_csv(rpath)
        if "solve_time_s" not in c.columns or "solve_time_s" not in r.columns:
            continue
        c, r = c[c["ok"] & ~c["cached"]], r[r["ok"] & ~r["cached"]]
        both = c.merge(r, on=[x for x in on if x in c.columns and x in r.columns], suffixes=("_c", "_r"))
        ratio = (both["solve_time_s_c"] / both["solve_time_s_r"]).to_numpy(float)
        ratio = ratio[np.isfinite(ratio) & (ratio > 0)]
        if ratio.size:
            lo, med, hi = np.quantile(ratio, [0.1, 0.5, 0.9])
            out.append(TimingRatio(name, int(ratio.size), float(med), float(lo), float(hi)))
    return out


# ---- the printed summary ---------------------------------------------------------------------

def format_comparison(cmp: Comparison, *, baseline: str, fresh: str, top: int = 10,
                      timings: list[TimingRatio] | None = None, timing_note: str = "",
                      time_tol: float = 0.5) -> str:
    """A summary read in seconds: verdict, per-metric counts, the largest moves, timings."""
    n_cm = sum(t.compared for t in cmp.tally.values())
    slower = [t for t in timings or [] if t.median > 1 + time_tol]
    verdict = "REGRESSION" if cmp.regression or slower else "OK"
    n_w = len(cmp.worse)
    n_b = sum(m.verdict == "better" for m in cmp.moves)
    n_c = sum(m.verdict == "changed" for m in cmp.moves)
    lines = [f"{verdict}: {n_w} worse, {n_b} better, {n_c} changed (no direction), {len(cmp.missing)} missing"
             + (f", {len(slower)} scenario(s) slower" if slower else "")
             + f" -- {n_cm} cell-metrics in {cmp.n_cells} cells of {len(cmp.scenarios)} scenario(s)",
             f"baseline {baseline}  vs  fresh {fresh}"]
    moved = {m: t for m, t in cmp.tally.items() if t.worse or t.better or t.changed}
    if moved:
        width = max(len(m) for m in moved)
        lines.append(f"\n{'metric':<{width}}  worse better changed  same  direction")
        for m, t in sorted(moved.items(), key=lambda kv: (-kv[1].worse, kv[0])):
            same = t.compared - t.worse - t.better - t.changed
            lines.append(f"{m:<{width}}  {t.worse:>5} {t.better:>6} {t.changed:>7} {same:>5}  "
                         f"{DIRECTION_TEXT[direction(m)]}")
        still = len(cmp.tally) - len(moved)
        if still:
            lines.append(f"({still} other metric(s) did not move in any cell)")
    else:
        lines.append("no metric moved beyond its replicate spread (or the absolute floor)")
    if cmp.moves:
        shown = cmp.moves if top <= 0 else cmp.moves[:top]
        lines.append(f"\nlargest moves, worse first ({len(shown)} of {len(cmp.moves)}; --top N for more):")
        lines += [f"  {m.describe()}" for m in shown]
    if cmp.missing:
        lines.append("")
        lines += [f"MISSING {m}" for m in cmp.missing]
    if timings:
        lines.append(f"\nsolve time, candidate / reference, both computed in this run (slower beyond x{1 + time_tol:g}):")
        lines += [f"  {'SLOWER ' if t in slower else ''}{t.scenario}: x{t.median:.2f} median over {t.n_points} "
                  f"point(s) (10-90 %: x{t.low:.2f} - x{t.high:.2f})" for t in timings]
    elif timing_note:
        lines.append(f"\n{timing_note}")
    return "\n".join(lines)
