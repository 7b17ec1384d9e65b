"""Write any Dataset in the measured-data format (docs/measured_data.md), ground truth removed.

The forces are never written; virtual-contact flags are dropped (a measurement cannot
tell them apart). Reading the folder back with read_measured gives the same inference
problem, to the rounding of the unit conversion.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from ..data.dataset import STRESS_COLUMNS, Dataset
from ..data.perturbations import NOISE_DIAGONAL, NOISE_OFF_DIAGONAL
from .config import CONFIG_NAME, DEFAULT_POINT_TOLERANCE, MeasuredConfig, config_toml
from .errors import MeasuredDataError
from .reader import FORMATS, surface_gaps
from .units import unit_factor


def export_measured(ds: Dataset, folder: str | Path, *, fmt: str = "csv", length_unit: str = "m",
                    stress_unit: str = "Pa", name: str | None = None, description: str = "",
                    noise_fraction: tuple[float, float] = (NOISE_DIAGONAL, NOISE_OFF_DIAGONAL)) -> Path:
    """Write ``ds`` to ``folder`` as particles/contacts/walls tables (``fmt`` csv or parquet)
    plus measured.toml; lengths in ``length_unit``, stresses and E in ``stress_unit``.
    ``noise_fraction``: the stress-noise level written to [noise], in units of E."""
    import pandas as pd  # here: importing the measured-data package (reading any dataset does) needs none

    if fmt not in FORMATS:
        raise MeasuredDataError(f"format {fmt!r}: expected one of {', '.join(FORMATS)}")
    L = unit_factor(length_unit, "length", "export length unit")
    S = unit_factor(stress_unit, "stress", "export stress unit")
    folder = Path(folder)
    folder.mkdir(parents=True, exist_ok=True)
    for stem in ("particles", "contacts", "walls"):
        for ext in FORMATS:
            (folder / f"{stem}.{ext}").unlink(missing_ok=True)

    particles = pd.DataFrame({"id": ds.particle_id, "x": ds.centre_m[:, 0] / L, "y": ds.centre_m[:, 1] / L,
                              "z": ds.centre_m[:, 2] / L, "radius": ds.radius_m / L,
                              "volume": ds.volume_m3 / L**3})
    for k, col in enumerate(STRESS_COLUMNS):
        particles[col] = ds.stress_pa[:, k] / S

    materials = ds.meta.get("materials", {})
    wall = ds.is_wall_contact
    mu_pp = float(materials.get("friction_pp", _mode(ds.contact_friction[~wall], 0.0)))
    mu_pw = float(materials.get("friction_pw", _mode(ds.contact_friction[wall], 0.0)))
    p_ids, q_ids, wall_names = ds.contact_bodies()
    body2 = np.where(wall, wall_names, q_ids.astype(str).astype(object))
    contacts = pd.DataFrame({
        "id": np.arange(1, ds.n_contacts + 1), "body1": p_ids, "body2": body2,
        "x": ds.contact_point_m[:, 0] / L, "y": ds.contact_point_m[:, 1] / L, "z": ds.contact_point_m[:, 2] / L,
        "nx": ds.contact_normal[:, 0], "ny": ds.contact_normal[:, 1], "nz": ds.contact_normal[:, 2],
    })
    if not np.array_equal(ds.contact_friction, np.where(wall, mu_pw, mu_pp)):
        contacts["mu"] = ds.contact_friction
    tables = {"particles": particles, "contacts": contacts}
    if ds.wall_name:
        tables["walls"] = pd.DataFrame({
            "name": list(ds.wall_name), "nx": ds.wall_normal[:, 0], "ny": ds.wall_normal[:, 1],
            "nz": ds.wall_normal[:, 2], "x": ds.wall_point_m[:, 0] / L, "y": ds.wall_point_m[:, 1] / L,
            "z": ds.wall_point_m[:, 2] / L})
    for stem, frame in tables.items():
        if fmt == "csv":
            frame.to_csv(folder / f"{stem}.csv", index=False)
        else:
            frame.to_parquet(folder / f"{stem}.parquet", index=False)

    e = ds.youngs_modulus_pa
    # DEM overlaps grow with P/E (a wall contact point sits 0.3 radii inside a sphere at
    # 10 MPa and E = 1 GPa): the exported tolerance covers the data's own contact points
    tolerance = max(DEFAULT_POINT_TOLERANCE, 1.05 * _largest_surface_gap(ds))
    cfg = MeasuredConfig(
        length_unit=length_unit, stress_unit=stress_unit, length_unit_m=L, stress_unit_pa=S,
        youngs_modulus_pa=e, friction_pp=mu_pp, friction_pw=mu_pw if wall.any() or "friction_pw" in materials else None,
        poisson_ratio=materials.get("poisson_ratio"),
        stress_noise_sd_pa=(noise_fraction[0] * e, noise_fraction[1] * e),
        name=name if name is not None else str(ds.meta.get("name") or folder.name), description=description,
        contact_point_tolerance=tolerance,
    )
    (folder / CONFIG_NAME).write_text(config_toml(cfg))
    return folder


def _largest_surface_gap(ds: Dataset) -> float:
    """Largest distance of a contact point from either body's surface, as the reader measures it."""
    if not ds.n_contacts:
        return 0.0
    gaps = surface_gaps(ds.contact_point_m, ds.centre_m, ds.radius_m, ds.contact_p, ds.contact_q,
                        ds.is_wall_contact, ds.contact_wall, ds.wall_point_m, ds.wall_normal)
    return float(max(g.max() for g in gaps))


def _mode(values: np.ndarray, default: float) -> float:
    if not len(values):
        return default
    vals, counts = np.unique(values, return_counts=True)
    return float(vals[np.argmax(counts)])
