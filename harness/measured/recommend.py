"""Which error estimate to trust at a given A, from the DEM validation (results/measured_validation/).

For each band of A (harness.analysis.regression_fit.BANDS, on the A of the measured, noisy
stresses, as infer-measured computes it) and each quantity, the validation cases give the
ratio estimate / true error of every estimate: Monte-Carlo, the paper's regression and the
chosen better regression (both leave-one-dataset-out, so the case's own packing never
entered the fit). The recommended estimate is the one whose worst ratio in the band is
closest to 1 (smallest max |ln ratio|); it is called reliable when that worst ratio lies
within [1/RELIABLE_FACTOR, RELIABLE_FACTOR].
"""

from __future__ import annotations

import json
import logging
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd

from ..analysis.regression_fit import BANDS, band_index, band_label
from .regression import REPO

log = logging.getLogger(__name__)

RECOMMENDATION = REPO / "results" / "measured_validation" / "recommendation.json"
#: an estimate is reliable in a band when every validation case is within this factor of the true error
RELIABLE_FACTOR = 2.0
#: estimate -> column of the validation table, per quantity ("{q}" is f_e or theta_e)
ESTIMATES = {"montecarlo": "{q}_mc", "regression_paper": "{q}_reg_loo", "regression_best": "{q}_best_loo"}
LABELS = {"montecarlo": "Monte-Carlo", "regression_paper": "regression (paper's form)",
          "regression_best": "regression (better form)"}


def recommendations(table: pd.DataFrame) -> dict[str, Any]:
    """Per band and quantity: every estimate's median and worst ratio and the recommended one."""
    A = table["A"].to_numpy(float)
    idx = band_index(A)
    bands = []
    for i in range(len(BANDS) - 1):
        sel = idx == i
        if not sel.any():
            continue
        entry: dict[str, Any] = {"band": band_label(i), "lo": BANDS[i], "hi": BANDS[i + 1], "n_cases": int(sel.sum())}
        for q in ("f_e", "theta_e"):
            truth = table.loc[sel, f"{q}_true"].to_numpy(float)
            stats = {}
            for name, col in ESTIMATES.items():
                col = col.format(q=q)
                if col not in table:
                    continue
                r = table.loc[sel, col].to_numpy(float) / truth
                r = r[np.isfinite(r) & (r > 0)]
                if len(r):
                    k = int(np.argmax(np.abs(np.log(r))))
                    stats[name] = {"median_ratio": float(np.median(r)), "worst_ratio": float(r[k]),
                                   "min_ratio": float(r.min()), "max_ratio": float(r.max())}
            if not stats:
                continue
            use = min(stats, key=lambda n: abs(np.log(stats[n]["worst_ratio"])))
            best = stats[use]
            reliable = 1 / RELIABLE_FACTOR <= best["worst_ratio"] <= RELIABLE_FACTOR
            entry[q] = {"use": use, "reliable": bool(reliable), "lower_bound": bool(best["max_ratio"] < 1),
                        "estimates": stats}
        bands.append(entry)
    return {"rule": f"recommended: the estimate whose worst ratio estimate/true over the band's DEM cases is "
                    f"closest to 1; reliable when that worst ratio is within [1/{RELIABLE_FACTOR:g}, "
                    f"{RELIABLE_FACTOR:g}]; regressions leave-one-dataset-out",
            "bands": bands}


def write_recommendations(table: pd.DataFrame, path: Path, source: str = "") -> dict[str, Any]:
    """recommendations(table) with the name of the table it came from, written as JSON to ``path``."""
    rec = {**recommendations(table), "source": source}
    path.write_text(json.dumps(rec, indent=2) + "\n")
    return rec


def load_recommendations(path: Path | None = None) -> dict[str, Any] | None:
    """The stored advice (default RECOMMENDATION), or None when the validation has not been run."""
    path = path or RECOMMENDATION
    if not path.is_file():
        return None
    try:
        return json.loads(path.read_text())
    except json.JSONDecodeError as err:
        log.warning("%s: unreadable (%s); no recommendation", path, err)
        return None


def advice(rec: dict[str, Any] | None, A: float) -> dict[str, Any] | None:
    """The band entry of ``rec`` that holds A, each quantity with a one-line ``text``; None
    when there is no validation or no validated band holds A."""
    if rec is None or not np.isfinite(A):
        return None
    for b in rec["bands"]:
        if b["lo"] <= A < b["hi"]:
            out = {"band": b["band"], "n_cases": b["n_cases"], "source": rec.get("source", "")}
            for q in ("f_e", "theta_e"):
                if q in b:
                    out[q] = {**b[q], "text": advice_text(b[q], b["n_cases"])}
            return out
    return None


def advice_text(entry: dict[str, Any], n_cases: int) -> str:
    s = entry["estimates"][entry["use"]]
    what = (f"{LABELS[entry['use']]} (estimate/true over {n_cases} DEM cases: median {s['median_ratio']:.2f}, "
            f"worst {s['worst_ratio']:.2f})")
    if entry["reliable"]:
        return f"trust the {what}"
    tail = "; it is a lower bound" if entry["lower_bound"] else ""
    return f"no estimate is within {RELIABLE_FACTOR:g}x here; the least wrong is the {what}{tail}"
