"""Files written by infer-measured: forces and stresses (CSV), the force network (VTK legacy
PolyData, for ParaView), the estimate (JSON) and a short Markdown report with PNG figures."""

from __future__ import annotations

import json
import math
from pathlib import Path

import numpy as np
import pandas as pd

from ..data.dataset import STRESS_COLUMNS
from .workflow import MeasuredResult
from ..files import jsonable

#: force-class bin edges in units of the mean inferred force magnitude
CLASS_EDGES = (0.0, 0.5, 1.0, 1.5, 2.0, 3.0, np.inf)


def write_outputs(res: MeasuredResult, out: str | Path) -> dict[str, Path]:
    """Write every output file into ``out`` (created); return them by kind."""
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    paths = {"forces": out / "forces.csv", "stresses": out / "stresses.csv", "vtk": out / "force_network.vtk",
             "estimate": out / "estimate.json", "report": out / "report.md"}
    force_table(res).to_csv(paths["forces"], index=False)
    stress_table(res).to_csv(paths["stresses"], index=False)
    paths["vtk"].write_text(vtk_polydata(res))
    paths["estimate"].write_text(json.dumps(jsonable(res.summary()), indent=2) + "\n")
    figs = write_figures(res, out)
    paths.update(figs)
    paths["report"].write_text(report_markdown(res, figs))
    return paths


def force_table(res: MeasuredResult) -> pd.DataFrame:
    """One row per contact: the force on `particle` by `other` (N) and its Monte-Carlo spread."""
    ds, f = res.data.dataset, res.forces_n
    wall = ds.is_wall_contact
    p_ids, q_ids, wall_names = ds.contact_bodies()
    other = np.where(wall, wall_names, q_ids.astype(str).astype(object))
    mag = np.linalg.norm(f, axis=1)
    fn = np.einsum("ij,ij->i", f, ds.contact_normal)
    table = pd.DataFrame({"id": res.data.contact_ids, "particle": p_ids, "other": other,
                          "fx": f[:, 0], "fy": f[:, 1], "fz": f[:, 2], "magnitude": mag, "normal": fn,
                          "tangential": np.sqrt(np.clip(mag**2 - fn**2, 0, None)),
                          "magnitude_over_mean": mag / mag.mean() if mag.mean() > 0 else np.nan})
    mc = res.montecarlo
    if mc is not None:
        table["magnitude_sd"] = mc.magnitude_sd_n
        table["magnitude_bias"] = mc.magnitude_bias_n
        table["direction_sd_deg"] = mc.direction_sd_deg
    return table


def stress_table(res: MeasuredResult) -> pd.DataFrame:
    """Recovered stresses K_st f / V of every particle (input stress unit) next to the measured ones."""
    ds, S = res.data.dataset, res.data.config.stress_unit_pa
    table = pd.DataFrame({"id": ds.particle_id})
    for k, c in enumerate(STRESS_COLUMNS):
        table[c] = res.inference.stress_pa[:, k] / S
    for k, c in enumerate(STRESS_COLUMNS):
        table[f"measured_{c}"] = ds.stress_pa[:, k] / S
    table["stress_missing"] = np.isnan(ds.stress_pa).any(axis=1)
    return table


def vtk_polydata(res: MeasuredResult) -> str:
    """ASCII legacy VTK: points = particle centres then wall contact points (input length
    unit); one line per contact (centre-centre, or centre-contact point for a wall) with
    the force magnitude, normal force and Monte-Carlo sd as cell data."""
    ds = res.data.dataset
    L = res.data.config.length_unit_m
    wall = ds.is_wall_contact
    wall_idx = np.flatnonzero(wall)
    points = np.vstack([ds.centre_m, ds.contact_point_m[wall_idx]]) / L
    end = np.where(wall, 0, ds.contact_q)
    end[wall_idx] = ds.n_particles + np.arange(len(wall_idx))
    f = res.forces_n
    n_c = ds.n_contacts
    lines = ["# vtk DataFile Version 3.0",
             f"force network of {ds.meta.get('name', '')} (harness infer-measured; forces in N)"[:255],
             "ASCII", "DATASET POLYDATA", f"POINTS {len(points)} double"]
    lines += [f"{x:.9g} {y:.9g} {z:.9g}" for x, y, z in points]
    lines.append(f"LINES {n_c} {3 * n_c}")
    lines += [f"2 {a} {b}" for a, b in zip(ds.contact_p, end)]
    lines.append(f"CELL_DATA {n_c}")

    def scalars(name, values):
        lines.extend([f"SCALARS {name} double 1", "LOOKUP_TABLE default"])
        lines.extend(f"{v:.9g}" for v in np.nan_to_num(values))

    scalars("force_magnitude_N", np.linalg.norm(f, axis=1))
    scalars("normal_force_N", np.einsum("ij,ij->i", f, ds.contact_normal))
    scalars("wall_contact", wall.astype(float))
    if res.montecarlo is not None:
        scalars("magnitude_sd_N", res.montecarlo.magnitude_sd_n)
        scalars("direction_sd_deg", res.montecarlo.direction_sd_deg)
    lines.append("VECTORS force_N double")
    lines += [f"{a:.9g} {b:.9g} {c:.9g}" for a, b, c in f]
    lines.append(f"POINT_DATA {len(points)}")
    lines.extend(["SCALARS radius double 1", "LOOKUP_TABLE default"])
    radius = np.concatenate([ds.radius_m / L, np.zeros(len(wall_idx))])
    lines.extend(f"{v:.9g}" for v in radius)
    return "\n".join(lines) + "\n"


def class_table(res: MeasuredResult) -> pd.DataFrame:
    """Monte-Carlo uncertainty binned by |f| / <|f|> of the inferred forces."""
    mag = np.linalg.norm(res.forces_n, axis=1)
    mean = mag.mean()
    mc = res.montecarlo
    rows = []
    for lo, hi in zip(CLASS_EDGES[:-1], CLASS_EDGES[1:]):
        sel = (mag / mean >= lo) & (mag / mean < hi)
        rows.append({"class": f"[{lo:g}, {hi:g})" if np.isfinite(hi) else f">= {lo:g}",
                     "lo": lo, "n_contacts": int(sel.sum()),
                     "magnitude_sd_over_mean": float(mc.magnitude_sd_n[sel].mean() / mean) if sel.any() else np.nan,
                     "magnitude_rmse_over_mean": float(mc.magnitude_rmse_n[sel].mean() / mean) if sel.any() else np.nan,
                     "direction_sd_deg": _nanmean(mc.direction_sd_deg[sel])})
    return pd.DataFrame(rows)


def write_figures(res: MeasuredResult, out: Path) -> dict[str, Path]:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    from mpl_toolkits.mplot3d.art3d import Line3DCollection

    ds, L, unit = res.data.dataset, res.data.config.length_unit_m, res.data.config.length_unit
    mag = np.linalg.norm(res.forces_n, axis=1)
    mean = mag.mean() if mag.mean() > 0 else 1.0
    end = np.where(ds.is_wall_contact[:, None], ds.contact_point_m, ds.centre_m[np.where(ds.contact_q < 0, 0, ds.contact_q)])
    segs = np.stack([ds.centre_m[ds.contact_p], end], axis=1) / L
    order = np.argsort(mag)
    fig = plt.figure(figsize=(6.4, 5.4))
    ax = fig.add_subplot(projection="3d")
    norm = plt.Normalize(0, np.percentile(mag / mean, 99) if len(mag) else 1)
    coll = Line3DCollection(segs[order], cmap="viridis", norm=norm, linewidths=0.4 + 2.0 * (mag[order] / mean).clip(0, 3))
    coll.set_array(mag[order] / mean)
    ax.add_collection(coll)
    lo, hi = segs.reshape(-1, 3).min(axis=0), segs.reshape(-1, 3).max(axis=0)
    ax.set_xlim(lo[0], hi[0]); ax.set_ylim(lo[1], hi[1]); ax.set_zlim(lo[2], hi[2])
    ax.set_xlabel(f"x ({unit})"); ax.set_ylabel(f"y ({unit})")
    ax.set_zlabel(f"z ({unit})", labelpad=12)  # clear of the z tick labels
    fig.colorbar(coll, ax=ax, shrink=0.7, pad=0.12, label=r"$|f| / \langle |f| \rangle$ (inferred)")
    ax.set_title(f"inferred force network ({ds.n_contacts} contacts, <|f|> = {mean:.3g} N)", fontsize=9)
    paths = {"force_network_png": out / "force_network.png"}
    fig.tight_layout()
    fig.savefig(paths["force_network_png"], dpi=130)
    plt.close(fig)
    if res.montecarlo is None or res.montecarlo.n_failed == res.montecarlo.replicates:
        return paths
    table = class_table(res)
    table.to_csv(out / "uncertainty_by_class.csv", index=False)
    paths["uncertainty_by_class_csv"] = out / "uncertainty_by_class.csv"
    fig, (a1, a2) = plt.subplots(1, 2, figsize=(8.4, 3.4))
    x = np.arange(len(table))
    a1.bar(x - 0.2, table["magnitude_sd_over_mean"], 0.4, label="sd over replicates")
    a1.bar(x + 0.2, table["magnitude_rmse_over_mean"], 0.4, label="rms error vs inferred")
    a1.set_ylabel(r"$|f|$ uncertainty / $\langle |f| \rangle$")
    a2.bar(x, table["direction_sd_deg"], 0.6, color="C2")
    a2.set_ylabel("direction rms angle (deg)")
    for a in (a1, a2):
        a.set_xticks(x, table["class"], rotation=30, fontsize=8)
        a.set_xlabel(r"force class $|f| / \langle |f| \rangle$")
    a1.legend(fontsize=8)
    fig.suptitle(f"Monte-Carlo uncertainty by force class ({res.montecarlo.replicates} replicates)", fontsize=10)
    fig.tight_layout()
    paths["uncertainty_png"] = out / "uncertainty_by_class.png"
    fig.savefig(paths["uncertainty_png"], dpi=130)
    plt.close(fig)
    return paths


def report_markdown(res: MeasuredResult, figs: dict[str, Path]) -> str:
    s = res.summary()
    mc, reg = res.montecarlo, res.regression
    name = res.data.dataset.meta.get("name", "")

    def f(v, spec=".3g"):
        return "n/a" if v is None or (isinstance(v, float) and not math.isfinite(v)) else format(v, spec)

    out = [f"# Force inference on measured data: {name}", "",
           f"Input: `{res.data.folder}`; {s['n_particles']} particles, {s['n_contacts']} contacts, "
           f"{s['n_missing_stresses']} missing stresses. Solver: {s['solve']['solver']} "
           f"({s['solve']['status']}, {s['solve']['solve_seconds']:.2f} s). Mean inferred force "
           f"{s['mean_force_n']:.4g} N.", "",
           f"**A = {f(res.A)}** (stress-noise sd {res.data.config.stress_noise_sd_pa[0]:.4g} Pa over "
           "|mean trace of the measured stresses|).", "",
           "| estimate | f_e (fraction of <abs f>) | theta_e (deg) |", "|---|---|---|"]
    if reg is not None:
        fitted = f"`{Path(reg.source).name}`, fitted on {reg.A_column} in [{f(reg.A_min)}, {f(reg.A_max)}]"
        out.append(f"| regression on A, paper's form ({fitted}) | {f(s['f_e_regression'])} | "
                   f"{f(s['theta_e_regression'])} |")
        if reg.has_best:
            out.append(f"| regression on A, better form ({reg.chosen['f_e']}, {reg.chosen['theta_e_deg']}) | "
                       f"{f(s['f_e_regression_best'])} | {f(s['theta_e_regression_best'])} |")
    if mc is not None and mc.per_class:
        labels = {"all": "all contacts", "above_mean": "abs f > <abs f>", "above_2mean": "abs f > 2 <abs f>"}
        for k, v in mc.per_class.items():
            out.append(f"| Monte-Carlo, {labels[k]} ({v['n_contacts']} contacts, {mc.replicates - mc.n_failed} "
                       f"replicates) | {f(v['f_e'])} ± {f(v['f_e_sd'], '.2g')} | {f(v['theta_e_deg'])} ± "
                       f"{f(v['theta_e_deg_sd'], '.2g')} |")
    out += ["", "f_e: mean over contacts of the error of the force magnitude, over the mean force magnitude; "
            "theta_e: mean angle between inferred and true force. See docs/measured_data.md for where "
            "each estimate can be trusted.", "",
            f"A lies in [{f(res.A_interval[0])}, {f(res.A_interval[1])}] (2 sigma, from the noise of the mean trace).",
            ""]
    rec = res.recommendation
    if rec is None:
        out += ["**Which to trust:** no DEM validation covers this A.", ""]
    else:
        out += [f"**Which to trust** (DEM validation `{rec['source']}`, A in {rec['band']}):", ""]
        out += [f"- {q}: {rec[q]['text']}" for q in ("f_e", "theta_e") if q in rec] + [""]
    if res.warnings:
        out += ["## Warnings", ""] + [f"- {w}" for w in res.warnings] + [""]
    out += ["## Figures", ""]
    for key, title in (("force_network_png", "Inferred force network"),
                       ("uncertainty_png", "Monte-Carlo uncertainty by force class")):
        if key in figs:
            out += [f"![{title}]({figs[key].name})", ""]
    out += ["## Files", "", "- `forces.csv`: force on `particle` by `other` (N), magnitude, normal and "
            "tangential parts, Monte-Carlo `magnitude_sd` (N), `magnitude_bias` (N), `direction_sd_deg`",
            f"- `stresses.csv`: recovered stresses K_st f / V of every particle ({res.data.config.stress_unit}), "
            "next to the measured ones; `stress_missing` marks the particles whose stress was not measured",
            "- `force_network.vtk`: ParaView (legacy VTK PolyData) lines with the forces as cell data",
            "- `estimate.json`: every number above", ""]
    return "\n".join(out)


def _nanmean(values: np.ndarray) -> float:
    """Mean over the contacts that have a value (the direction spread is NaN where the
    inferred force has no direction); NaN when none has."""
    values = values[np.isfinite(values)]
    return float(values.mean()) if len(values) else float("nan")
