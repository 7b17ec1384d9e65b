"""Compare two result folders cell by cell: a metric drifts when its mean moved beyond its spread.

Drift: |mean_fresh - mean_base| > k * max(sd_base, sd_fresh) + rtol * max(|mean_base|, |mean_fresh|)
(sd over replicates; timings are ignored). A sweep cell present in the baseline but
missing from the fresh results is reported too.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pandas as pd

_STATS = ("_mean", "_sd")


@dataclass(frozen=True)
class Drift:
    scenario: str
    cell: str
    metric: str
    base_mean: float
    base_sd: float
    fresh_mean: float
    fresh_sd: float

    @property
    def shift_in_sd(self) -> float:
        spread = max(self.base_sd, self.fresh_sd)
        return abs(self.fresh_mean - self.base_mean) / spread if spread > 0 else np.inf


def _is_timing(metric: str) -> bool:
    return metric.endswith("time_s") or metric == "elapsed_s"


def _keys(frame: pd.DataFrame) -> list[str]:
    return [c for c in frame.columns if not c.endswith(_STATS) and c != "n_replicates"]


def compare_frames(name: str, base: pd.DataFrame, fresh: pd.DataFrame, k: float = 1.0,
                   rtol: float = 1e-3) -> tuple[list[Drift], list[str]]:
    """Drifted metrics and missing cells of one scenario's aggregate tables."""
    keys = _keys(base)
    metrics = [c[:-5] for c in base.columns if c.endswith("_mean") and not _is_timing(c[:-5])]
    b = base.set_index(keys) if keys else base
    f = fresh.set_index([c for c in keys if c in fresh.columns]) if keys else fresh
    drifts, missing = [], []
    for cell, row in b.iterrows():
        label = ", ".join(f"{kk}={v}" for kk, v in zip(keys, np.atleast_1d(cell)))
        if cell not in f.index:
            missing.append(f"{name}: cell [{label}] missing from the fresh results")
            continue
        frow = f.loc[cell]
        if isinstance(frow, pd.DataFrame):
            frow = frow.iloc[0]
        for m in metrics:
            if f"{m}_mean" not in frow.index:
                missing.append(f"{name}: [{label}] metric {m} missing from the fresh results")
                continue
            bm, fm = float(row[f"{m}_mean"]), float(frow[f"{m}_mean"])
            bs, fs = (float(np.nan_to_num(v)) for v in (row[f"{m}_sd"], frow[f"{m}_sd"]))
            if np.isnan(bm) and np.isnan(fm):
                continue
            tol = k * max(bs, fs) + rtol * max(abs(bm), abs(fm)) + 1e-12
            if not np.abs(fm - bm) <= tol:  # also true when exactly one is NaN
                drifts.append(Drift(name, label, m, bm, bs, fm, fs))
    return drifts, missing


def compare_results(baseline: Path, fresh: Path, names: list[str], k: float = 1.0,
                    rtol: float = 1e-3) -> tuple[list[Drift], list[str]]:
    """Compare results/<name>/aggregate.csv of every named scenario."""
    drifts, missing = [], []
    for name in names:
        bpath, fpath = baseline / name / "aggregate.csv", fresh / name / "aggregate.csv"
        if not bpath.is_file():
            continue
        if not fpath.is_file():
            missing.append(f"{name}: no fresh aggregate.csv")
            continue
        d, m = compare_frames(name, pd.read_csv(bpath), pd.read_csv(fpath), k=k, rtol=rtol)
        drifts += d
        missing += m
    return drifts, missing


def format_drift(drifts: list[Drift], missing: list[str], baseline: Path, fresh: Path) -> str:
    lines = [f"baseline {baseline}  vs  fresh {fresh}"]
    if not drifts and not missing:
        lines.append("no metric moved beyond its replicate spread")
    for d in drifts:
        lines.append(f"DRIFT {d.scenario} [{d.cell}] {d.metric}: {d.base_mean:.4g} ± {d.base_sd:.2g} -> "
                     f"{d.fresh_mean:.4g} ± {d.fresh_sd:.2g} ({d.shift_in_sd:.1f} sd)")
    lines += [f"MISSING {m}" for m in missing]
    return "\n".join(lines)
