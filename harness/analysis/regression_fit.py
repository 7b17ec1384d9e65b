"""Fits of the noise errors on A = Sigma / |<tr sigma>| (spec section 9): the paper's forms and better ones.

The paper (Eqs. 28-29) fits f_e = a A and theta_e = b - c / (A + d) by least squares on
the errors themselves. Over the E x P grid f_e spans four decades, so an unweighted fit
of f_e is set by its few largest points, and f_e / A is not constant. The other forms
here are fitted by least squares on ln(error), i.e. on relative residuals:

f_e          linear        f_e = a A                   (Eq. 28, least squares on f_e)
             power         f_e = a A^k
             floor_power   f_e = f0 + a A^k            (f0: the error left at A -> 0)
             banded        f_e = a_i A, one a_i per band of A (BANDS)
theta_e_deg  saturating    theta_e = b - c / (A + d)   (Eq. 29, least squares on theta_e)
             saturating_relative  the same form, least squares on ln(theta_e)

Each is scored by leave-one-dataset-out prediction (every replicate of the dataset left
out together): the rms of ln(estimate / true) over all points, and the median and worst
ratio estimate / true per band of A. The form with the lowest leave-one-out rms is the
``chosen`` one. f_e is a fraction of <|f_GT|>, theta_e in degrees, A dimensionless.
"""

from __future__ import annotations

import logging
import warnings
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

import numpy as np
import pandas as pd
from scipy.optimize import OptimizeWarning, curve_fit

log = logging.getLogger(__name__)

#: band edges of A for the banded fit and for the per-band residual summaries
BANDS = (0.0, 0.1, 1.0, 10.0, np.inf)
PAPER = {"f_e": "linear", "theta_e_deg": "saturating"}
SELECTION = "lowest leave-one-dataset-out rms of ln(estimate / true)"


def band_index(A: np.ndarray) -> np.ndarray:
    """Index of the band of BANDS that holds each A (the last band is open)."""
    return np.clip(np.searchsorted(BANDS, np.asarray(A, float), side="right") - 1, 0, len(BANDS) - 2)


def band_label(i: int) -> str:
    return f"[{BANDS[i]:g}, {BANDS[i + 1]:g})"


def theta_model(A, b, c, d):
    """theta_e = b - c / (A + d), degrees (paper's Eq. 29)."""
    return b - c / (np.asarray(A, float) + d)


def _banded(A, *a):
    return np.asarray(a, float)[band_index(A)] * np.asarray(A, float)


def _linear_lsq(A, y):
    """a of y = a A by least squares on y, with the curve_fit 1-sigma (residual variance, n - 1 dof)."""
    a = np.sum(A * y) / np.sum(A * A)
    s2 = np.sum((y - a * A) ** 2) / max(len(y) - 1, 1)
    return np.array([a]), np.array([np.sqrt(s2 / np.sum(A * A))])


def _power_lsq(A, y):
    """(a, k) of ln y = ln a + k ln A by least squares, 1-sigma of a by the delta method."""
    (k, lna), cov = np.polyfit(np.log(A), np.log(y), 1, cov="unscaled")
    s2 = np.sum((np.log(y) - lna - k * np.log(A)) ** 2) / max(len(y) - 2, 1)
    return np.array([np.exp(lna), k]), np.sqrt(s2 * np.array([cov[1, 1] * np.exp(2 * lna), cov[0, 0]]))


def _banded_lsq(A, y):
    """a_i = geometric mean of y / A in band i (least squares on ln y); NaN for an empty band."""
    idx, r = band_index(A), np.log(y / A)
    n = np.bincount(idx, minlength=len(BANDS) - 1)
    with np.errstate(invalid="ignore", divide="ignore"):
        mean = np.bincount(idx, weights=r, minlength=len(n)) / n
        s2 = np.sum((r - mean[idx]) ** 2) / max(len(y) - int((n > 0).sum()), 1)
        return np.exp(mean), np.exp(mean) * np.sqrt(s2 / n)


@dataclass(frozen=True)
class Model:
    """One functional form: ``fn(A, *params)``, fitted on ln(y) when ``log_space`` else on y
    (by ``closed_form(A, y) -> (params, sd)`` when given, else by curve_fit from ``p0``)."""

    name: str
    quantity: str
    formula: str
    params: tuple[str, ...]
    fn: Callable[..., np.ndarray]
    log_space: bool
    p0: Callable[[np.ndarray, np.ndarray], list[float]] | None = None
    bounds: tuple[Any, Any] = (-np.inf, np.inf)
    closed_form: Callable[[np.ndarray, np.ndarray], tuple[np.ndarray, np.ndarray]] | None = None


MODELS: dict[str, dict[str, Model]] = {
    "f_e": {m.name: m for m in (
        Model("linear", "f_e", "f_e = a A", ("a",), lambda A, a: a * np.asarray(A, float), False,
              closed_form=_linear_lsq),
        Model("power", "f_e", "f_e = a A^k", ("a", "k"), lambda A, a, k: a * np.asarray(A, float) ** k, True,
              closed_form=_power_lsq),
        Model("floor_power", "f_e", "f_e = f0 + a A^k", ("f0", "a", "k"),
              lambda A, f0, a, k: f0 + a * np.asarray(A, float) ** k, True,
              lambda A, y: [float(np.min(y)) / 2, float(np.median(y / A)), 1.0], ([0, 0, 0], [np.inf, np.inf, 5])),
        Model("banded", "f_e", "f_e = a_i A for A in band i " + ", ".join(band_label(i) for i in range(len(BANDS) - 1)),
              tuple(f"a{i}" for i in range(len(BANDS) - 1)), _banded, True, closed_form=_banded_lsq),
    )},
    "theta_e_deg": {m.name: m for m in (
        Model("saturating", "theta_e_deg", "theta_e = b - c / (A + d)", ("b", "c", "d"), theta_model, False,
              lambda A, y: [float(y.max()) * 1.1, float(y.max()), 1.0], ([0, 0, 0], [180, np.inf, np.inf])),
        Model("saturating_relative", "theta_e_deg", "theta_e = b - c / (A + d), least squares on ln(theta_e)",
              ("b", "c", "d"), theta_model, True,
              lambda A, y: [float(y.max()) * 1.1, float(y.max()), 1.0], ([0, 0, 0], [180, np.inf, np.inf])),
    )},
}


def fit_model(model: Model, A: np.ndarray, y: np.ndarray, p0: np.ndarray | None = None) -> tuple[np.ndarray, np.ndarray]:
    """Least-squares parameters and their 1-sigma (NaN where undetermined, e.g. a band of the
    banded fit with no point, whose coefficient is NaN too). ``p0``: start of an iterative fit."""
    A, y = np.asarray(A, float), np.asarray(y, float)
    if model.closed_form is not None:
        p, sd = model.closed_form(A, y)
        return p, np.where(np.isfinite(sd), sd, np.nan)
    p0 = model.p0(A, y) if p0 is None else p0
    if model.log_space:
        def target(x, *p):
            return np.log(np.maximum(model.fn(x, *p), 1e-300))
        yy = np.log(y)
    else:
        target, yy = model.fn, y
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", OptimizeWarning)
        p, cov = curve_fit(target, A, yy, p0=p0, bounds=model.bounds, maxfev=20000)
    sd = np.sqrt(np.abs(np.diag(cov)))
    return p, np.where(np.isfinite(sd), sd, np.nan)


def evaluate(quantity: str, name: str, params: dict[str, float], A) -> np.ndarray:
    """The estimate of ``quantity`` by the stored fit ``name`` at A (a band the fit never
    saw takes the coefficient of the nearest band that it did)."""
    model = MODELS[quantity][name]
    p = np.array([params[k] for k in model.params], float)
    if model.name == "banded" and np.isnan(p).any():
        have = np.flatnonzero(np.isfinite(p))
        p = p[have[np.abs(have[:, None] - np.arange(len(p))[None, :]).argmin(axis=0)]]
    return model.fn(A, *p)


def _band_ratios(A: np.ndarray, ratio: np.ndarray) -> dict[str, dict[str, float]]:
    out = {}
    idx = band_index(A)
    for i in range(len(BANDS) - 1):
        r = ratio[idx == i]
        if len(r):
            out[band_label(i)] = {"n": int(len(r)), "median": float(np.median(r)),
                                  "worst": float(r[np.argmax(np.abs(np.log(r)))])}
    return out


def _rms_log(ratio: np.ndarray) -> float:
    return float(np.sqrt(np.mean(np.log(ratio) ** 2)))


def compare_models(A: np.ndarray, y: np.ndarray, groups: np.ndarray, quantity: str,
                   loo: bool = True) -> dict[str, dict[str, Any]]:
    """Every form of ``quantity``: parameters with 1-sigma, in-sample and (``loo``) leave-one-group-out
    residuals (rms of ln(estimate / true); median and worst ratio per band of A)."""
    A, y, groups = np.asarray(A, float), np.asarray(y, float), np.asarray(groups)
    out = {}
    for name, model in MODELS[quantity].items():
        try:
            p, sd = fit_model(model, A, y)
        except (RuntimeError, ValueError) as err:
            out[name] = {"formula": model.formula, "error": str(err)}
            continue
        params = dict(zip(model.params, map(float, p)))
        pred = evaluate(quantity, name, params, A)
        entry: dict[str, Any] = {"formula": model.formula, "fit_space": "ln(y)" if model.log_space else "y",
                                 "params": params, "params_sd": dict(zip(model.params, map(float, sd))),
                                 "r2": float(1 - np.sum((y - pred) ** 2) / np.sum((y - y.mean()) ** 2)),
                                 "rms_log_in_sample": _rms_log(pred / y)}
        pred_loo = np.full(len(y), np.nan)
        uniq = np.unique(groups)
        if loo and len(uniq) > 1:
            try:
                for g in uniq:
                    out_g = groups == g
                    pg, _ = fit_model(model, A[~out_g], y[~out_g], p0=p)
                    pred_loo[out_g] = evaluate(quantity, name, dict(zip(model.params, pg)), A[out_g])
                entry["rms_log_loo"] = _rms_log(pred_loo / y)
                entry["loo_ratio_by_band"] = _band_ratios(A, pred_loo / y)
            except (RuntimeError, ValueError) as err:
                entry["loo_error"] = str(err)
        out[name] = entry
    return out


def choose(models: dict[str, dict[str, Any]]) -> str:
    """The form with the lowest leave-one-out rms of ln(estimate / true) (in-sample when no LOO ran)."""
    scored = {k: v.get("rms_log_loo", v.get("rms_log_in_sample")) for k, v in models.items() if "params" in v}
    scored = {k: s for k, s in scored.items() if s is not None and np.isfinite(s)}
    if not scored:
        raise ValueError("no fit of the errors on A succeeded")
    return min(scored, key=scored.get)


def fit_regression(tidy: pd.DataFrame, on: str = "A_true", group: str = "dataset", loo: bool = True,
                   chosen: dict[str, str] | None = None) -> dict[str, Any]:
    """Fit the errors on A over every successful point of ``tidy`` (columns ``on``, f_e,
    theta_e_deg, ok, and ``group`` for the leave-one-out folds).

    Returns the paper's fits under their historical keys ("f_e = a A", "theta_e = b - c / (A + d)",
    unweighted, 1-sigma from the covariance), every form with its residuals under "models",
    the "chosen" form per quantity, and the fitted range of A ("A_min", "A_max", on ``on``).
    ``loo=False`` skips the leave-one-out scoring (then ``chosen`` must name the forms)."""
    ok = tidy[tidy["ok"].astype(bool)] if "ok" in tidy else tidy
    ok = ok[np.isfinite(ok[on]) & (ok[on] > 0)]
    A = ok[on].to_numpy(float)
    groups = ok[group].to_numpy() if group in ok else np.arange(len(ok))
    out: dict[str, Any] = {"n_points": int(len(ok)), "A_column": on, "A_min": float(A.min()),
                           "A_max": float(A.max()), "n_groups": int(len(np.unique(groups))),
                           "selection": SELECTION, "models": {}, "chosen": {}}
    for q in ("f_e", "theta_e_deg"):
        y = ok[q].to_numpy(float)
        keep = np.isfinite(y) & (y > 0)
        out["models"][q] = compare_models(A[keep], y[keep], groups[keep], q, loo)
        out["chosen"][q] = chosen[q] if chosen else choose(out["models"][q])
    lin = out["models"]["f_e"]["linear"]
    out["f_e = a A"] = {"a": lin["params"]["a"], "a_sd": lin["params_sd"]["a"], "r2": lin["r2"]}
    th = out["models"]["theta_e_deg"]["saturating"]
    out["theta_e = b - c / (A + d)"] = ({**th["params"], **{f"{k}_sd": v for k, v in th["params_sd"].items()},
                                         "r2": th["r2"]} if "params" in th else {"error": th["error"]})
    return out


def report_lines(reg: dict[str, Any]) -> list[str]:
    """Markdown lines of a fit_regression() result: every form, its parameters and residuals."""
    lines = [f"Fits of the errors on `{reg.get('A_column', 'A')}` over {reg['n_points']} points"
             + (f" ({reg['n_groups']} datasets)" if "n_groups" in reg else "")
             + (f", A in [{reg['A_min']:.3g}, {reg['A_max']:.3g}]" if "A_min" in reg else "")
             + ". Parameters with 1-sigma from the least-squares covariance; residuals as ratio estimate / true, "
             "leave-one-dataset-out (median and worst per band of A).", ""]
    if "models" not in reg:  # a fit stored before the alternatives existed
        lin = reg["f_e = a A"]
        return lines + [f"- f_e = a A: a = {lin['a']:.4g} ± {lin['a_sd']:.2g} (R² = {lin['r2']:.3f})", ""]
    for q, models in reg["models"].items():
        bands = sorted({b for m in models.values() for b in m.get("loo_ratio_by_band", {})},
                       key=lambda s: float(s[1:].split(",")[0]))
        head = ["form", "parameters", "rms ln(est/true), in-sample", "leave-one-out"] + bands
        lines += ["| " + " | ".join(head) + " |", "|" + "---|" * len(head)]
        for name, m in models.items():
            mark = " **(chosen)**" if reg["chosen"].get(q) == name else ""
            paper = " (paper)" if PAPER[q] == name else ""
            if "params" not in m:
                lines.append(f"| {m['formula']}{paper} | fit failed: {m['error']} |" + " |" * (len(head) - 2))
                continue
            par = ", ".join(f"{k} = {v:.4g} ± {m['params_sd'][k]:.2g}" for k, v in m["params"].items())
            cells = [f"{m['formula']}{paper}{mark}", par, f"{m['rms_log_in_sample']:.3f}",
                     f"{m['rms_log_loo']:.3f}" if "rms_log_loo" in m else "-"]
            for b in bands:
                r = m.get("loo_ratio_by_band", {}).get(b)
                cells.append(f"{r['median']:.2f} ({r['worst']:.2f})" if r else "-")
            lines.append("| " + " | ".join(cells) + " |")
        lines.append("")
    lines += [f"Chosen ({reg['selection']}): f_e: `{reg['chosen']['f_e']}`, "
              f"theta_e: `{reg['chosen']['theta_e_deg']}`.", ""]
    return lines
