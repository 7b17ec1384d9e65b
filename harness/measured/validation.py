"""Validation of the measured-data error estimates on DEM ground truth (results/measured_validation/).

For each shipped E x P grid dataset: add stress noise (seeded, a seed not used by the
regression's fit), export it as a measured-data folder (forces removed), read it back,
run the infer-measured workflow, and compare its estimates of f_e and theta_e (regression
on A, in-sample and leave-one-dataset-out; Monte-Carlo) with the true errors against the
DEM forces. Also checks the per-contact Monte-Carlo spread: the fraction of contacts whose
true magnitude error is within 2 x the Monte-Carlo rms error.
"""

from __future__ import annotations

import json
import logging
import tempfile
import time
from concurrent.futures import ProcessPoolExecutor, as_completed
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd

from ..analysis.regression_fit import BANDS
from ..errors import UserError
from .recommend import RECOMMENDATION, advice_text, write_recommendations
from .regression import (OWN_FIT, OWN_POINTS, REPO, RegressionFit, fit_from_points, fit_points, grid_names,
                         load_regression, regression_points, write_own_fit)

log = logging.getLogger(__name__)

OUT = REPO / "results" / "measured_validation"
SHIPPED = REPO / "datasets"
#: seed of the validation noise (the regression's fit uses FIT_SEED = 2022)
VALIDATION_SEED = 7


#: --sweep name of the real 80-sphere LIGGGHTS packing kept in tests/data
SMALL80 = "small80"


def small_packing(out: Path) -> Path:
    """The 80-sphere packing of tests/data as a dataset folder (out/small80), built from its dumps."""
    from ..dem.assemble import assemble_stage
    from ..dem.config import DemConfig

    stage = REPO / "tests" / "data" / "small_uniaxial" / "stage0"
    cfg = DemConfig(geometry="uniaxial", n_particles=80, box_edge_m=0.006, pressures_pa=(1e5,))
    meta = {"name": SMALL80, "loading": {"geometry": "uniaxial", "pressure_pa": 1e5},
            "materials": {"youngs_modulus_pa": cfg.youngs_modulus_pa, "poisson_ratio": cfg.poisson_ratio,
                          "friction_pp": cfg.friction_pp, "friction_pw": cfg.friction_pw}}
    # servo wall position at the dump, as in tests/datafiles.py
    ds = assemble_stage(stage, cfg, {"zhi": 0.00246417804301872}, meta)
    return ds.save(Path(tempfile.mkdtemp()) / SMALL80)


def _meta(path: Path) -> dict[str, Any]:
    meta = json.loads((path / "dataset.json").read_text())
    return {"geometry": meta["loading"]["geometry"], "pressure_pa": meta["loading"]["pressure_pa"],
            "youngs_modulus_pa": meta["materials"]["youngs_modulus_pa"]}


def validate_one(path: Path, k: int, replicates: int, fit: RegressionFit | None,
                 noise_scale: float = 1.0) -> dict[str, Any]:
    """One dataset (stress noise x noise_scale) through the measured workflow; true and estimated errors."""
    from ..dataset import Dataset
    from ..metrics import force_errors_by_class, magnitude_errors
    from ..perturbations import NOISE_DIAGONAL, NOISE_OFF_DIAGONAL, add_stress_noise
    from .export import export_measured
    from .reader import read_measured
    from .workflow import run_measured

    t0 = time.perf_counter()
    exact = Dataset.load(path)
    noisy = add_stress_noise(exact, noise_scale, np.random.default_rng([VALIDATION_SEED, k]))
    fraction = (noise_scale * NOISE_DIAGONAL, noise_scale * NOISE_OFF_DIAGONAL)
    with tempfile.TemporaryDirectory() as tmp:
        data = read_measured(export_measured(noisy, Path(tmp) / path.name, noise_fraction=fraction))
    res = run_measured(data, replicates=replicates, seed=k, regression=fit, recommendation=None)
    true = force_errors_by_class(res.forces_n, exact.force_n, exact.contact_normal)
    mc = res.montecarlo
    row: dict[str, Any] = {"dataset": path.name, **_meta(path), "noise_scale": noise_scale,
                           "n_contacts": exact.n_contacts, "A": res.A}
    for cls, tag in (("all", ""), ("above_mean", "_strong"), ("above_2mean", "_strong2")):
        row[f"f_e_true{tag}"] = true[cls].f_e
        row[f"theta_e_true{tag}"] = true[cls].theta_e
        row[f"f_e_mc{tag}"] = mc.per_class[cls]["f_e"]
        row[f"theta_e_mc{tag}"] = mc.per_class[cls]["theta_e_deg"]
    row["f_e_mc_sd"] = mc.per_class["all"]["f_e_sd"]
    row["theta_e_mc_sd"] = mc.per_class["all"]["theta_e_deg_sd"]
    if fit is not None:
        row["f_e_reg"] = float(fit.f_e(res.A))
        row["theta_e_reg"] = float(fit.theta_e_deg(res.A))
        if fit.has_best:
            row["f_e_best"] = float(fit.best("f_e", res.A))
            row["theta_e_best"] = float(fit.best("theta_e_deg", res.A))
    err = np.abs(magnitude_errors(res.forces_n, exact.force_n))
    row["coverage_2rmse"] = float(np.mean(err <= 2 * mc.magnitude_rmse_n))
    row["mc_failed"] = mc.n_failed
    row["seconds"] = time.perf_counter() - t0
    return row


def _pool_map(fn, jobs: list[tuple], workers: int, progress: bool, desc: str) -> list:
    from tqdm import tqdm

    out = [None] * len(jobs)
    bar = tqdm(total=len(jobs), desc=desc, disable=not progress)
    if workers <= 1:
        for i, job in enumerate(jobs):
            out[i] = fn(*job)
            bar.update(1)
    else:
        with ProcessPoolExecutor(max_workers=workers) as pool:
            futures = {pool.submit(fn, *job): i for i, job in enumerate(jobs)}
            for fut in as_completed(futures):
                out[futures[fut]] = fut.result()
                bar.update(1)
    bar.close()
    return out


def _points_one(path: Path, k: int, noise_scale: float = 1.0) -> pd.DataFrame:
    # same draws as regression_points over the full list: default_rng([seed, k, rep])
    from .regression import FIT_REPLICATES, FIT_SEED

    return regression_points([path], seed=FIT_SEED, replicates=FIT_REPLICATES, k_offset=k,
                             noise_scales=[noise_scale])


def run_validation(out: Path | None = None, replicates: int = 8, refit: bool = False, progress: bool = True,
                   root: Path = SHIPPED, workers: int | None = None,
                   sweep_dataset: str | Path | None = None, n_sweep: int = 12,
                   fit_path: Path = OWN_FIT, points_path: Path = OWN_POINTS) -> pd.DataFrame:
    """Regenerate results/measured_validation/ and return its table.

    Grid mode (default): every shipped E x P dataset at the spec's noise level; the
    regression is the cached own fit (made first when missing or ``refit``) or Fig. 17's.
    Sweep mode (``sweep_dataset``): one DEM dataset with the noise scaled so that A spans
    1e-3 .. 1e2 in ``n_sweep`` steps, for when the grid is not built; its regression is
    fitted on the same packing (other seeds), so only the Monte-Carlo column is a fair test."""
    import os

    from ..dataset_cli import resolve_dataset

    out = Path(out) if out is not None else OUT
    t0 = time.perf_counter()
    if sweep_dataset is None:
        names = grid_names(root)
        if not names:
            raise UserError(f"{root}: none of the E x P grid datasets is present (`harness dataset build` makes "
                            "them; --sweep DATASET validates on one dataset meanwhile)")
        paths, scales = [root / n for n in names], [1.0] * len(names)
        mode = "grid"
    else:
        from ..dataset import Dataset
        from ..perturbations import NOISE_DIAGONAL
        from .estimate import stress_amplitude

        path = small_packing(out) if str(sweep_dataset) == SMALL80 else resolve_dataset(str(sweep_dataset))
        exact = Dataset.load(path)
        a0 = stress_amplitude(exact, NOISE_DIAGONAL * exact.youngs_modulus_pa)
        scales = list(np.geomspace(1e-3, 1e2, n_sweep) / a0)
        paths, names, mode = [path] * n_sweep, [path.name] * n_sweep, "sweep"
    workers = workers or min(len(paths), os.cpu_count() or 1)
    jobs = [(p, k, sc) for k, (p, sc) in enumerate(zip(paths, scales))]
    if mode == "grid":
        if refit or not fit_path.is_file():
            points = pd.concat(_pool_map(_points_one, jobs, workers, progress, "regression fit"), ignore_index=True)
            write_own_fit(points, fit_path, points_path)
        fit = load_regression("fig17") if fit_path == OWN_FIT else None
        if fit is None:
            d = json.loads(fit_path.read_text())
            fit = RegressionFit(**{k: d[k] for k in RegressionFit.__dataclass_fields__ if k in d})
        points = fit_points(fit)  # the table this fit was made on, for the leave-one-out refits
        key = "dataset"
    else:
        points = pd.concat(_pool_map(_points_one, jobs, workers, progress, "regression fit"), ignore_index=True)
        points["case"] = np.repeat(np.arange(len(jobs)), len(points) // len(jobs))
        fit = fit_from_points(points[points["ok"]], f"{path.name} noise sweep (provisional, same packing)")
        key = "case"
    fit_seconds = time.perf_counter() - t0
    rows = _pool_map(validate_one, [(p, k, replicates, fit, sc) for p, k, sc in jobs], workers, progress,
                     "validation")
    table = pd.DataFrame(rows)
    table["case"] = np.arange(len(table))
    if points is not None and fit is not None:  # leave-one-out regression: the fit never saw this case
        loo = {c: [] for c in ("f_e_reg_loo", "theta_e_reg_loo", "f_e_best_loo", "theta_e_best_loo")}
        for _, r in table.iterrows():
            rest = points[(points[key] != r[key]) & points["ok"]]
            f = fit_from_points(rest, "leave-one-out", on=fit.A_column, loo=False, chosen=fit.chosen or None)
            loo["f_e_reg_loo"].append(float(f.f_e(r["A"])))
            loo["theta_e_reg_loo"].append(float(f.theta_e_deg(r["A"])))
            loo["f_e_best_loo"].append(float(f.best("f_e", r["A"])) if f.has_best else np.nan)
            loo["theta_e_best_loo"].append(float(f.best("theta_e_deg", r["A"])) if f.has_best else np.nan)
        for c, v in loo.items():
            table[c] = v
    table = table.sort_values("A").reset_index(drop=True)
    out.mkdir(parents=True, exist_ok=True)
    stem = "validation" if mode == "grid" else f"sweep_{path.name}"
    table.to_csv(out / f"{stem}.csv", index=False)
    head = (f"# Measured-data error estimates vs true errors ({mode} mode: "
            + ("shipped E x P grid, stress noise x 1" if mode == "grid" else
               f"{path.name}, stress noise scaled to span A") + ")\n\n"
            f"Regression: {fit.source if fit else 'none'}; Monte-Carlo: {replicates} replicates per case.\n\n")
    rec = None
    if mode == "grid":
        rec = write_recommendations(table, out / RECOMMENDATION.name, f"{out.name}/{stem}.csv")
    (out / f"{stem}.md").write_text(head + table_markdown(table) + recommendation_markdown(rec))
    plot_validation(table, fit, out / f"{stem}.png",
                    "DEM E x P grid, stress noise" if mode == "grid" else f"{path.name}, noise scaled over A")
    if mode == "sweep":
        points.to_csv(out / f"{stem}_regression_points.csv", index=False)
    from ..provenance import provenance

    prov = {**provenance(), "mode": mode, "replicates": replicates, "validation_seed": VALIDATION_SEED,
            "datasets": sorted(set(names)), "noise_scales": scales, "regression": fit.to_dict() if fit else None,
            "workers": workers, "fit_seconds": fit_seconds, "total_seconds": time.perf_counter() - t0,
            "command": "harness measured-validate" + (" --refit" if refit else "")
            + (f" --sweep {sweep_dataset}" if mode == "sweep" else "") + f" --replicates {replicates}"}
    (out / f"{stem}_provenance.json").write_text(json.dumps(prov, indent=2, default=str) + "\n")
    return table


def _ratio(est, true):
    with np.errstate(divide="ignore", invalid="ignore"):
        return np.asarray(est, float) / np.asarray(true, float)


def recommendation_markdown(rec: dict[str, Any] | None) -> str:
    """The per-band advice that infer-measured prints (recommendation.json), as Markdown."""
    if rec is None:
        return ""
    lines = ["Which estimate to trust, by band of A (written to `recommendation.json`, printed by "
             f"`harness infer-measured`; rule: {rec['rule']}):", "",
             "| A band | n | f_e | theta_e |", "|---|---|---|---|"]
    for b in rec["bands"]:
        cells = [advice_text(b[q], b["n_cases"]) if q in b else "-" for q in ("f_e", "theta_e")]
        lines.append(f"| {b['band']} | {b['n_cases']} | " + " | ".join(cells) + " |")
    return "\n".join(lines + [""]) + "\n"


def table_markdown(t: pd.DataFrame) -> str:
    cols = ["dataset", "A", "f_e_true", "f_e_reg", "f_e_reg_loo", "f_e_best_loo", "f_e_mc", "theta_e_true",
            "theta_e_reg", "theta_e_reg_loo", "theta_e_best_loo", "theta_e_mc", "f_e_true_strong", "f_e_mc_strong", "theta_e_true_strong",
            "theta_e_mc_strong", "coverage_2rmse"]
    cols = [c for c in cols if c in t]
    lines = ["| " + " | ".join(cols) + " |", "|" + "---|" * len(cols)]
    for _, r in t.iterrows():
        lines.append("| " + " | ".join(str(r[c]) if c == "dataset" else f"{r[c]:.3g}" for c in cols) + " |")
    lines += ["", "f_e: fraction of the mean true force; theta_e: degrees. `_reg`: regression on A, paper's form "
              "(in-sample fit); `_reg_loo`: the same fit without this dataset's points; `_best_loo`: the better "
              "form chosen on the Fig. 17 data (harness.analysis.regression_fit), refitted without this dataset's "
              "points; `_mc`: Monte-Carlo; `_strong`: "
              "contacts with |f| > <|f|> (true forces for `_true`, inferred forces for `_mc`). coverage_2rmse: "
              "fraction of contacts whose true magnitude error is within 2 x the Monte-Carlo rms error.", ""]
    lines += summary_lines(t)
    return "\n".join(lines) + "\n"


def summary_lines(t: pd.DataFrame) -> list[str]:
    """Median |estimate/true - 1| per estimate, in A bands."""
    bands = list(zip(BANDS[:-1], BANDS[1:]))
    est = [c for c in ("f_e_reg", "f_e_reg_loo", "f_e_best_loo", "f_e_mc", "theta_e_reg", "theta_e_reg_loo",
                       "theta_e_best_loo", "theta_e_mc", "f_e_mc_strong", "theta_e_mc_strong") if c in t]
    head = ["A band", "n"] + [f"{c}/true" for c in est]
    lines = ["Median and worst ratio estimate / true, by band of A:", "",
             "| " + " | ".join(head) + " |", "|" + "---|" * len(head)]
    for lo, hi in bands:
        s = t[(t["A"] >= lo) & (t["A"] < hi)]
        if s.empty:
            continue
        cells = [f"[{lo:g}, {hi:g})", str(len(s))]
        for c in est:
            truth = s[c.replace("_reg_loo", "_true").replace("_best_loo", "_true").replace("_reg", "_true")
                      .replace("_mc", "_true")]
            r = _ratio(s[c], truth)
            worst = r[np.nanargmax(np.abs(np.log(r)))] if np.isfinite(r).any() else np.nan
            cells.append(f"{np.nanmedian(r):.2f} ({worst:.2f})")
        lines.append("| " + " | ".join(cells) + " |")
    return lines + [""]


def plot_validation(t: pd.DataFrame, fit: RegressionFit | None, path: Path,
                    title: str = "DEM E x P grid, stress noise") -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(2, 2, figsize=(9.6, 7.0))
    grid = np.geomspace(t["A"].min() * 0.7, t["A"].max() * 1.4, 200)
    for col, (q, unit) in enumerate((("f_e", ""), ("theta_e", " (deg)"))):
        ax, rx = axes[0, col], axes[1, col]
        for geom, marker in (("uniaxial", "o"), ("triaxial", "s")):
            s = t[t["geometry"] == geom]
            if s.empty:
                continue
            ax.scatter(s["A"], s[f"{q}_true"], marker=marker, c="k", s=22, label=f"true ({geom})")
            ax.scatter(s["A"], s[f"{q}_mc"], marker=marker, facecolors="none", edgecolors="C1", s=40,
                       label=f"Monte-Carlo ({geom})")
            if f"{q}_reg_loo" in s:
                ax.scatter(s["A"], s[f"{q}_reg_loo"], marker="x", c="C0", s=22,
                           label="regression, leave-one-out" if geom == t["geometry"].iloc[0] else None)
            rx.scatter(s["A"], _ratio(s[f"{q}_mc"], s[f"{q}_true"]), marker=marker, facecolors="none",
                       edgecolors="C1", s=40, label=f"Monte-Carlo ({geom})")
            if f"{q}_reg_loo" in s:
                rx.scatter(s["A"], _ratio(s[f"{q}_reg_loo"], s[f"{q}_true"]), marker="x", c="C0", s=22,
                           label="regression, paper's form (LOO)" if geom == t["geometry"].iloc[0] else None)
            if f"{q}_best_loo" in s:
                ax.scatter(s["A"], s[f"{q}_best_loo"], marker="+", c="C3", s=30,
                           label="regression, better form, LOO" if geom == t["geometry"].iloc[0] else None)
                rx.scatter(s["A"], _ratio(s[f"{q}_best_loo"], s[f"{q}_true"]), marker="+", c="C3", s=30,
                           label="regression, better form (LOO)" if geom == t["geometry"].iloc[0] else None)
        if fit is not None:
            ax.plot(grid, fit.f_e(grid) if q == "f_e" else fit.theta_e_deg(grid), "C0-", lw=1,
                    label="regression fit, paper's form")
            if fit.has_best:
                ax.plot(grid, fit.best("f_e" if q == "f_e" else "theta_e_deg", grid), "C3--", lw=1,
                        label="regression fit, better form")
        ax.set_xscale("log")
        if q == "f_e":
            ax.set_yscale("log")
        ax.set_ylabel(("$f_e$" if q == "f_e" else r"$\theta_e$") + unit)
        rx.axhline(1, color="k", lw=0.8)
        rx.axhspan(0.8, 1.25, color="0.9", zorder=0)
        rx.set_xscale("log")
        rx.set_yscale("log")
        rx.set_ylabel(("$f_e$" if q == "f_e" else r"$\theta_e$") + " estimate / true")
        for a in (ax, rx):
            a.set_xlabel(r"$A = \Sigma / |\langle \mathrm{tr}\,\sigma \rangle|$")
    axes[0, 0].legend(fontsize=7)
    axes[1, 0].legend(fontsize=7)
    fig.suptitle(f"Error estimates without ground truth vs true errors ({title})", fontsize=10)
    fig.tight_layout()
    fig.savefig(path, dpi=130)
    plt.close(fig)
