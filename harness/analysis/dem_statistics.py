"""Table IV, Fig. 3 and Fig. 4 of the paper, regenerated from the shipped DEM datasets.

Table IV: per base state, std of |f|/<|f|>, std of sigma_vM/<sigma_vM> and the mean
coordination. Fig. 3: stress-strain and coordination-strain curves of the 1.0 MPa
runs, from the LIGGGHTS thermo table of each dataset's run (harness.dem.history). Fig. 4: PDFs of the
normalised contact-force magnitude and von Mises stress.
"""

from __future__ import annotations

import json
import logging
import time
from pathlib import Path

import numpy as np
import pandas as pd

from ..data.conventions import von_mises
from ..data.dataset import Dataset
from ..io.readers import SHIPPED
from ..dem.history import thermo_of
from .dem_protocols import TABLE_IV, paper_table_iv
from ..mechanics.equilibrium import COORDINATION_DEFINITION, contacts_per_particle
from ..errors import UserError
from ..provenance import provenance

log = logging.getLogger(__name__)

GEOMETRIES = ("uniaxial", "triaxial")
BASE_PRESSURES_MPA = (0.1, 0.5, 1.0)
THERMO_COORDINATION = ("pair contacts per particle, all particles, walls not counted "
                       "(LIGGGHTS compute contact/atom, averaged)")


def base_name(geometry: str, pressure_mpa: float) -> str:
    return f"{geometry}_E1GPa_P{pressure_mpa:g}MPa"


def _load(name: str, root: Path) -> Dataset:
    path = root / name
    if not (path / "dataset.json").is_file():
        raise UserError(f"{path}: shipped dataset missing (build it with `harness dataset build`)")
    return Dataset.load(path)


def table04(root: Path = SHIPPED) -> pd.DataFrame:
    """Table IV of the shipped base states, with the paper's values (``paper_*``) beside them."""
    paper = paper_table_iv()
    rows = []
    for geometry in GEOMETRIES:
        for p in BASE_PRESSURES_MPA:
            ds = _load(base_name(geometry, p), root)
            f = np.linalg.norm(ds.force_n, axis=1)
            vm = von_mises(ds.stress_pa)
            counts = contacts_per_particle(ds)
            rows.append({
                "geometry": geometry, "pressure_mpa": p, "dataset": base_name(geometry, p),
                "n_particles": ds.n_particles, "n_contacts": ds.n_contacts,
                "std_normalised_force": float(np.std(f / f.mean())),
                "std_normalised_von_mises": float(np.std(vm / vm.mean())),
                "mean_coordination": float(counts.mean()),
                "mean_coordination_non_rattlers": float(counts[counts >= 2].mean()),
                "n_rattlers": int(np.count_nonzero(counts < 2)),
                **{f"paper_{k}": v for k, v in zip(TABLE_IV, paper[(geometry, p * 1e6)])},
            })
    return pd.DataFrame(rows)


def fig03_curves(root: Path = SHIPPED) -> pd.DataFrame:
    """Stress-strain and coordination-strain curves of the 1.0 MPa runs (tidy rows)."""
    out = []
    for geometry in GEOMETRIES:
        name = base_name(geometry, 1.0)
        ds = _load(name, root)
        thermo = thermo_of(root / name)
        edge = ds.meta["provenance"]["dem_config"]["box_edge_m"]
        # drop each run's set-up row (LIGGGHTS counts wall forces twice there)
        thermo = thermo[(thermo["Atoms"] == ds.n_particles) & (thermo["run"].diff() == 0)]
        if geometry == "uniaxial":
            h = thermo["pos_zhi"]
            stress = thermo["fw_zhi"] / edge**2
            strain = 1.0 - h / edge
        else:
            x, y, z = thermo["pos_xhi"], thermo["pos_yhi"], thermo["pos_zhi"]
            stress = (thermo["fw_xhi"] / (y * z) + thermo["fw_yhi"] / (x * z) + thermo["fw_zhi"] / (x * y)) / 3
            strain = 1.0 - x * y * z / edge**3
        out.append(pd.DataFrame({"geometry": geometry, "step": thermo["Step"], "strain": strain,
                                 "stress_pa": stress, "coordination": thermo["coord"]}))
    return pd.concat(out, ignore_index=True)


def fig04_samples(root: Path = SHIPPED) -> dict[str, dict[str, np.ndarray]]:
    out = {}
    for geometry in GEOMETRIES:
        for p in BASE_PRESSURES_MPA:
            ds = _load(base_name(geometry, p), root)
            f = np.linalg.norm(ds.force_n, axis=1)
            vm = von_mises(ds.stress_pa)
            out[f"{geometry} {p:g} MPa"] = {"force": f / f.mean(), "von_mises": vm / vm.mean()}
    return out


def _write_provenance(out_dir: Path, name: str, started: float, extra: dict) -> None:
    info = {"scenario": name, "kind": "dem", "wall_seconds": round(time.time() - started, 2),
            **extra, **provenance()}
    (out_dir / "provenance.json").write_text(json.dumps(info, indent=2) + "\n")


def run(name: str, out_dir: Path, root: Path = SHIPPED) -> None:
    """Write the table or figure ``name`` (table04, fig03, fig04) into ``out_dir``."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    started = time.time()
    out_dir.mkdir(parents=True, exist_ok=True)
    sources = {}
    if name == "table04":
        table = table04(root)
        table.to_csv(out_dir / "table04.csv", index=False)
        shown = table[["geometry", "pressure_mpa", "std_normalised_force", "paper_std_normalised_force",
                       "std_normalised_von_mises", "paper_std_normalised_von_mises", "mean_coordination",
                       "paper_mean_coordination", "mean_coordination_non_rattlers", "n_rattlers"]]
        (out_dir / "table04.md").write_text(
            shown.to_markdown(index=False, floatfmt=".3f") + "\n\n"
            "paper_*: the paper's Table IV. Our packings use the default protocol (loading in stages, "
            "weak viscous damping until at rest); the preparation protocols tried to explain the gap, and "
            "why the default stays, are in results/dem_protocols/README.md.\n\n"
            f"Force: |f_GT| / <|f_GT|> over all contacts (pair and wall). Von Mises stress of the ground-truth "
            f"particle stresses / its mean over all particles. Coordination: {COORDINATION_DEFINITION}; "
            "the non-rattler column averages over particles with >= 2 contacts.\n")
        sources = {"datasets": list(table["dataset"])}
    elif name == "fig03":
        curves = fig03_curves(root)
        curves.to_csv(out_dir / "fig03.csv", index=False)
        fig, (ax1, ax2) = plt.subplots(1, 2, figsize=(9, 3.6))
        for geometry, g in curves.groupby("geometry", sort=False):
            ax1.plot(g["strain"], g["stress_pa"] / 1e6, label=geometry)
            line, = ax2.plot(g["strain"], g["coordination"], label=f"{geometry}: run, walls not counted")
            # the dataset's coordination as Table IV and `harness dataset info` count it: walls included
            z_walls = float(contacts_per_particle(_load(base_name(geometry, 1.0), root)).mean())
            ax2.plot(g["strain"].iloc[-1], z_walls, marker="*", ms=9, ls="none", color=line.get_color(),
                     label=f"{geometry}: dataset, walls counted (Table IV)")
        ax1.set(xlabel="strain (uniaxial: 1 - h/L; triaxial: 1 - V/L^3)", ylabel="wall stress (MPa)")
        ax2.set(xlabel="strain", ylabel="coordination Z (contacts / particle)")
        ax2.legend(fontsize=7)
        ax1.legend()
        ax1.set_title("Fig. 3a: stress-strain, 1.0 MPa runs", fontsize=9)
        ax2.set_title("Fig. 3b: coordination-strain", fontsize=9)
        fig.tight_layout()
        sources = {"datasets": [base_name(g, 1.0) for g in GEOMETRIES], "coordination": THERMO_COORDINATION}
    elif name == "fig04":
        samples = fig04_samples(root)
        rows = []
        fig, (ax1, ax2) = plt.subplots(1, 2, figsize=(9, 3.6))
        for label, s in samples.items():
            for key, ax in (("force", ax1), ("von_mises", ax2)):
                density, edges = np.histogram(s[key], bins=30, range=(0, 4), density=True)
                centres = (edges[1:] + edges[:-1]) / 2
                ax.plot(centres, density, label=label, ls="-" if "uniaxial" in label else "--")
                rows += [{"state": label, "quantity": key, "bin_centre": c, "pdf": d} for c, d in zip(centres, density)]
        ax1.set(xlabel="|f| / <|f|>", ylabel="PDF", yscale="log")
        ax2.set(xlabel="sigma_vM / <sigma_vM>", ylabel="PDF", yscale="log")
        ax1.legend(fontsize=7)
        ax1.set_title("Fig. 4a: normalised contact force", fontsize=9)
        ax2.set_title("Fig. 4b: normalised von Mises stress", fontsize=9)
        fig.tight_layout()
        pd.DataFrame(rows).to_csv(out_dir / "fig04.csv", index=False)
        sources = {"datasets": [base_name(g, p) for g in GEOMETRIES for p in BASE_PRESSURES_MPA]}
    else:
        raise UserError(f"unknown DEM statistics output {name!r} (table04, fig03, fig04)")
    if name != "table04":
        fig.savefig(out_dir / f"{name}.png", dpi=150)
        fig.savefig(out_dir / f"{name}.pdf")
        plt.close(fig)
    _write_provenance(out_dir, name, started, sources)
