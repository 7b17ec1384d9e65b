"""Pictures of where the errors are: the 3D force network of a packing, each contact a line
between the bodies, coloured by the error of its inferred force magnitude
(||f| - |f_GT|| / <|f_GT|>) and as wide as its true force (results/force_networks/)."""

from __future__ import annotations

import json
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import Any

import numpy as np

from ..data.perturbations import add_stress_noise
from ..files import jsonable
from ..inference.api import InferenceSettings, infer
from ..inference.metrics import Evaluation
from ..io.readers import read_dataset
from ..provenance import provenance

#: the six base states of the paper (Table IV): uniaxial and triaxial at 0.1, 0.5, 1 MPa, E = 1 GPa
BASE_PACKINGS = tuple(f"{g}_E1GPa_P{p}MPa" for g in ("uniaxial", "triaxial") for p in ("0.1", "0.5", "1"))


def contact_segments(ds) -> np.ndarray:
    """(N_c, 2, 3) line ends per contact: centre of p to centre of q, or to the contact point
    for a wall contact (m)."""
    wall = ds.is_wall_contact
    end = np.where(wall[:, None], ds.contact_point_m, ds.centre_m[np.where(wall, 0, ds.contact_q)])
    return np.stack([ds.centre_m[ds.contact_p], end], axis=1)


def error_network_figure(ev: Evaluation, path: str | Path, *, title: str, vmax: float | None = None) -> Path:
    """Draw the network of ``ev`` (its true contacts) into ``path`` (PNG): colour = per-contact
    ||f| - |f_GT|| / <|f_GT|> on [0, vmax] (default its 99th percentile), width ~ |f_GT| / <|f_GT|>."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    from mpl_toolkits.mplot3d.art3d import Line3DCollection

    ds, true = ev.measured, ev.true_contacts
    arrays = ev.contact_arrays()
    err, strength = arrays["f_e_norm"], arrays["f_gt_norm"]
    segs = contact_segments(ds)[true] * 1e3  # mm
    order = np.argsort(err)  # the largest errors drawn last, on top
    vmax = float(np.percentile(err, 99)) if vmax is None else vmax
    fig = plt.figure(figsize=(6.6, 5.6))
    ax = fig.add_subplot(projection="3d")
    coll = Line3DCollection(segs[order], cmap="inferno_r", norm=plt.Normalize(0, vmax),
                            linewidths=0.2 + 1.0 * strength[order].clip(0, 3))
    coll.set_array(err[order])
    ax.add_collection(coll)
    lo, hi = segs.reshape(-1, 3).min(axis=0), segs.reshape(-1, 3).max(axis=0)
    ax.set_xlim(lo[0], hi[0]); ax.set_ylim(lo[1], hi[1]); ax.set_zlim(lo[2], hi[2])
    ax.set_box_aspect(hi - lo)
    ax.set_xlabel("x (mm)"); ax.set_ylabel("y (mm)"); ax.set_zlabel("z (mm)")
    fig.colorbar(coll, ax=ax, shrink=0.6, pad=0.1, extend="max",
                 label=r"$||f| - |f_{GT}|| \,/\, \langle |f_{GT}| \rangle$ per contact")
    fe = ev.force_errors["all"]
    ax.set_title(f"{title}\nf_e = {fe.f_e:.3f}, theta_e = {fe.theta_e:.1f} deg over {fe.n_contacts} contacts "
                 "(line width ~ true |f|)", fontsize=9)
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.tight_layout()
    fig.savefig(path, dpi=100)
    plt.close(fig)
    return path


def write_force_networks(out: str | Path, *, datasets: Sequence[str] = BASE_PACKINGS, noise_scale: float = 1.0,
                         seed: int = 0, settings: InferenceSettings = InferenceSettings(),
                         progress: Callable[[str], None] | None = None) -> dict[str, Any]:
    """One error picture per dataset into ``out`` (NAME.png) under the paper's stress noise
    times ``noise_scale`` (each dataset's noise drawn from ``default_rng(seed)``, as
    ``harness infer NAME --stress-noise SCALE --seed SEED`` does), one shared colour scale
    (the 99th percentile of all per-contact errors), and provenance.json; returns the provenance."""
    out = Path(out)
    evaluations, solves = {}, {}
    for name in datasets:
        ds = add_stress_noise(read_dataset(name), noise_scale, np.random.default_rng(seed))
        result = infer(ds, settings)
        evaluations[name] = result.evaluation
        solves[name] = {k: result.summary()[k] for k in ("status", "solver", "solver_version", "formulation",
                                                          "solve_seconds", "f_e", "theta_e_deg")}
        if progress is not None:
            progress(name)
    vmax = float(np.percentile(np.concatenate([ev.contact_arrays()["f_e_norm"] for ev in evaluations.values()]), 99))
    for name, ev in evaluations.items():
        error_network_figure(ev, out / f"{name}.png", vmax=vmax,
                             title=f"{name}: stress noise x {noise_scale:g} (seed {seed}), method {settings.method}")
    record = {"what": "force networks coloured by the per-contact error of the inferred force magnitude "
                      "(harness.report.force_networks)",
              "config": {"datasets": list(datasets), "noise_scale": noise_scale, "seed": seed,
                         "settings": settings.to_dict(), "colour_max": vmax},
              "solves": solves, "files": [f"{name}.png" for name in datasets], **provenance()}
    (out / "provenance.json").write_text(json.dumps(jsonable(record), indent=2) + "\n")
    return record
