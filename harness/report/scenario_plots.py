"""The figure of a scenario, chosen by ``[outputs] plot = ...`` in its file.

curve       metric means (error bars: sd over replicates) vs an axis, one panel per metric
binned      per-contact errors binned by normalised true force (needs contact arrays)
pdf         PDFs of per-contact quantities, optionally with a zero-mean Gaussian fit
regression  f_e and theta_e vs A: the paper's fits and the chosen better form, with residuals (regression_figure)
Each returns a dict of extra numbers (fit coefficients, Gaussian widths) for the report.
"""

from __future__ import annotations

import logging
from pathlib import Path
from typing import Any

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402
import pandas as pd  # noqa: E402

from ..sweep.point_result import decode_array  # noqa: E402
from .labels import label, value_text  # noqa: E402
from .regression_figure import regression_figure  # noqa: E402

log = logging.getLogger(__name__)

def plot_scenario(scenario, tidy: pd.DataFrame, agg: pd.DataFrame, records, out_dir: Path) -> dict[str, Any]:
    """Draw the scenario's figure into out_dir/figure.{png,pdf}; return extra numbers."""
    kind = scenario.outputs.get("plot")
    if not kind:
        return {}
    fn = {"curve": _curve, "binned": _binned, "pdf": _pdf, "regression": _regression}.get(kind)
    if fn is None:
        raise ValueError(f"{scenario.path}: unknown plot {kind!r} (curve, binned, pdf, regression)")
    fig, extras = fn(scenario.outputs, tidy, agg, records)
    fig.suptitle(scenario.title, fontsize=10)
    fig.tight_layout()
    for ext in ("png", "pdf"):
        fig.savefig(out_dir / f"figure.{ext}", dpi=130)
    plt.close(fig)
    return extras


def _hue_list(hue) -> list[str]:
    return [hue] if isinstance(hue, str) else list(hue or [])


def _hue_text(hue: list[str], values) -> str:
    """A legend entry: the hue columns' values with their units (``uniaxial, P = 0.1 MPa``)."""
    return ", ".join(value_text(h, v) for h, v in zip(hue, values))


def _hue_groups(frame: pd.DataFrame, hue) -> list[tuple[str, pd.DataFrame]]:
    hue = _hue_list(hue)
    if not hue:
        return [("", frame)]
    return [(_hue_text(hue, np.atleast_1d(k)), g) for k, g in frame.groupby(hue, sort=False)]


def _panels(n: int, ncols: int | None = None):
    """n panels on a grid of at most 3 columns with no empty cell left over where avoidable (4 -> 2 x 2)."""
    ncols = ncols or int(np.ceil(n / np.ceil(n / 3)))
    nrows = int(np.ceil(n / ncols))
    fig, axes = plt.subplots(nrows, ncols, figsize=(4.2 * ncols, 3.4 * nrows), squeeze=False)
    for ax in axes.ravel()[n:]:
        ax.set_visible(False)
    return fig, axes.ravel()[:n]


def _curve(opts, tidy, agg, records):
    x, ys = opts["x"], list(opts["y"])
    xscale = float(opts.get("x_scale", 1.0))
    fig, axes = _panels(len(ys), opts.get("ncols"))
    for ax, y in zip(axes, ys):
        if not np.isfinite(agg[f"{y}_mean"].to_numpy(float)).any():
            ax.set_title(f"{label(y)}: no data", fontsize=8)
            continue
        for name, g in _hue_groups(agg, opts.get("hue")):
            g = g.sort_values(x)
            line = ax.errorbar(g[x].to_numpy(float) * xscale, g[f"{y}_mean"], yerr=g[f"{y}_sd"].fillna(0), marker="o",
                               ms=3, capsize=2, label=name or None)
            _mark_not_identified(ax, g, x, y, xscale, line.lines[0].get_color())
        ax.set_xlabel(opts.get("x_label", label(x)))
        ax.set_ylabel(label(y))
        if opts.get("logx") and agg[x].nunique() > 1:  # one x value (e.g. --set sweep.P=[0.1]): no log range
            ax.set_xscale("log")
        if opts.get("logy") and (agg[f"{y}_mean"] > 0).any():
            ax.set_yscale("log")
        ax.grid(alpha=0.3)
    if opts.get("hue") or any(ax.get_legend_handles_labels()[1] for ax in axes):
        axes[0].legend(fontsize=7)
    return fig, {}


def _mark_not_identified(ax, g: pd.DataFrame, x: str, y: str, xscale: float, colour) -> None:
    """Cells whose optimum does not pin the forces: an open marker, and a band of the spread
    of ``y`` between the two selections of the optimal set (harness.inference.optimal_set)."""
    if "identified" not in g.columns:
        return
    loose = g[g["identified"].astype(str) == "False"]
    if loose.empty:
        return
    xs, ys = loose[x].to_numpy(float) * xscale, loose[f"{y}_mean"].to_numpy(float)
    ax.plot(xs, ys, "o", ms=7, mfc="white", mec=colour, zorder=3,
            label="optimum does not pin the forces" if not ax.get_legend_handles_labels()[1].count(
                "optimum does not pin the forces") else None)
    spread = loose.get(f"spread_{y}_mean")
    if spread is not None and np.isfinite(spread.to_numpy(float)).any():
        s = np.nan_to_num(spread.to_numpy(float))
        ax.fill_between(xs, ys - s, ys + s, color=colour, alpha=0.15, lw=0)


def _arrays_by_hue(opts, tidy, records):
    """Concatenate per-contact arrays over replicates (and cells) for each hue value.

    ``tidy`` has one row per record, in the same order (its labels and dataset columns name the hue)."""
    hue = _hue_list(opts.get("hue"))
    groups: dict[str, list[dict[str, np.ndarray]]] = {}
    for rec, (_, row) in zip(records, tidy.iterrows()):
        if not (rec.ok and rec.outcome.get("arrays")):
            continue
        arrays = {k: decode_array(v) for k, v in rec.outcome["arrays"].items()}
        groups.setdefault(_hue_text(hue, [row[h] for h in hue]), []).append(arrays)
    return {k: {name: np.concatenate([a[name] for a in v]) for name in v[0]} for k, v in groups.items()}


def _binned(opts, tidy, agg, records):
    ys = list(opts.get("y", ["f_e_norm", "theta_deg"]))
    edges = np.asarray(opts.get("bins", [0, 0.25, 0.5, 0.75, 1, 1.5, 2, 3, 5]), float)
    centres = 0.5 * (edges[1:] + edges[:-1])
    fig, axes = _panels(len(ys))
    extras = {}
    for name, arr in _arrays_by_hue(opts, tidy, records).items():
        idx = np.digitize(arr["f_gt_norm"], edges) - 1
        valid = (idx >= 0) & (idx < len(centres))
        for ax, y in zip(axes, ys):
            v = arr[y].astype(float)
            use = valid & np.isfinite(v)  # theta_deg is NaN where a force has no direction
            count = np.bincount(idx[use], minlength=len(centres))
            mean = np.bincount(idx[use], weights=v[use], minlength=len(centres)) / np.maximum(count, 1)
            mean[count < 5] = np.nan
            ax.plot(centres, mean, marker="o", ms=3, label=name or None)
            extras.setdefault(y, {})[name] = dict(zip([f"{c:g}" for c in centres], np.round(mean, 5).tolist()))
    for ax, y in zip(axes, ys):
        ax.set_xlabel(label("f_gt_norm"))
        ax.set_ylabel(f"mean {label(y)} in bin")
        ax.grid(alpha=0.3)
    axes[0].legend(fontsize=7)
    return fig, {"binned_means": extras, "bin_edges": edges.tolist()}


def _pdf(opts, tidy, agg, records):
    ys = list(opts["y"])
    fig, axes = _panels(len(ys))
    extras: dict[str, dict[str, float]] = {}
    ranges = opts.get("ranges", {})
    for name, arr in _arrays_by_hue(opts, tidy, records).items():
        for ax, y in zip(axes, ys):
            v = arr[y].astype(float)
            v = v[np.isfinite(v)]
            lo, hi = ranges.get(y, [np.quantile(v, 0.001), np.quantile(v, 0.999)])
            h, e = np.histogram(v, bins=int(opts.get("n_bins", 60)), range=(lo, hi), density=True)
            c = 0.5 * (e[1:] + e[:-1])
            line, = ax.plot(c, h, drawstyle="steps-mid", label=name or None)
            if opts.get("gaussian") and y in opts.get("gaussian_of", ys):
                sd = float(np.sqrt(np.mean(v**2)))  # zero-mean Gaussian: ML width
                ax.plot(c, np.exp(-c**2 / (2 * sd**2)) / (sd * np.sqrt(2 * np.pi)), ls="--", lw=0.8,
                        color=line.get_color())
                extras.setdefault(f"{y}_gaussian_sd", {})[name] = sd
            extras.setdefault(f"{y}_mean", {})[name] = float(np.mean(v))
            extras.setdefault(f"{y}_sd", {})[name] = float(np.std(v))
    for ax, y in zip(axes, ys):
        ax.set_xlabel(label(y))
        ax.set_ylabel("PDF")
        if opts.get("logy"):
            ax.set_yscale("log")
        ax.grid(alpha=0.3)
    axes[0].legend(fontsize=7)
    return fig, extras


def _regression(opts, tidy, agg, records):
    return regression_figure(opts, tidy, agg, records, label=label, hue_groups=_hue_groups)
