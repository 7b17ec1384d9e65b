"""The ``plot = "regression"`` figure (Fig. 17): f_e and theta_e vs A with the paper's fits
and the chosen better form (harness.analysis.regression_fit), and their residuals below."""

from __future__ import annotations

from typing import Any

import matplotlib.pyplot as plt
import numpy as np
import pandas as pd

from ..analysis.regression_fit import PAPER, evaluate, fit_regression


def regression_figure(opts: dict[str, Any], tidy: pd.DataFrame, agg, records, *, label, hue_groups):
    """Two columns (f_e, theta_e): data with the paper's fit and the best other form (lowest
    leave-one-out error) on top, ratio fit / data below; the chosen one is marked.

    ``label`` and ``hue_groups`` are the axis-label and hue helpers of scenario_plots."""
    on = opts.get("regress_on", "A_true")
    fit = fit_regression(tidy, on)
    ok = tidy[tidy["ok"].astype(bool)]
    fig, axes = plt.subplots(2, 2, figsize=(9.0, 6.4), sharex="col", gridspec_kw={"height_ratios": [2, 1]})
    grid = np.geomspace(ok[on].min(), ok[on].max(), 200)
    for col, q in enumerate(("f_e", "theta_e_deg")):
        ax, rx = axes[0, col], axes[1, col]
        others = {n: m.get("rms_log_loo", np.inf) for n, m in fit["models"][q].items() if n != PAPER[q] and "params" in m}
        names = [PAPER[q]] + ([min(others, key=others.get)] if others else [])
        for name, g in hue_groups(ok, opts.get("hue")):
            ax.scatter(g[on], g[q], s=8, label=name or None)
        for style, name in zip(("k-", "r--"), names):
            m = fit["models"][q][name]
            tag = ("paper" if name == PAPER[q] else "alternative") + (", chosen" if name == fit["chosen"][q] else "")
            par = ", ".join(f"{k}={v:.3g}" for k, v in m["params"].items())
            ax.plot(grid, evaluate(q, name, m["params"], grid), style, lw=1,
                    label=f"{tag}: {m['formula'].split(',')[0]} ({par}); LOO rms ln = {m.get('rms_log_loo', np.nan):.2f}")
            A = ok[on].to_numpy(float)
            rx.scatter(A, evaluate(q, name, m["params"], A) / ok[q].to_numpy(float), s=8, marker="o" if
                       name == PAPER[q] else "x", c="k" if name == PAPER[q] else "r", label=tag)
        ax.set_xscale("log")
        ax.set_ylabel(label(q))
        ax.grid(alpha=0.3)
        ax.legend(fontsize=5.5, loc="upper left" if q == "f_e" else "lower right")
        rx.axhline(1, color="0.4", lw=0.8)
        rx.axhspan(0.8, 1.25, color="0.9", zorder=0)
        rx.set_yscale("log")
        rx.set_xlabel(label("A") + ("" if on == "A" else f" [{on}]"))
        rx.set_ylabel("fit / data")
        rx.grid(alpha=0.3)
        rx.legend(fontsize=6)
    axes[0, 0].set_yscale("log")
    return fig, {"regression": fit}
