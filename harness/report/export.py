"""The force network for ParaView and OVITO: VTK XML files (written by meshio) and
LAMMPS-style text dumps of the same fields.

Files written into a folder (``export_network``):

- ``particles.vtu``: one vertex cell per particle at its centre, with point data.
- ``contacts.vtu``: one line cell per contact, centre of p to centre of q (to the contact
  point for a wall contact), with cell data; its points are the particle centres followed
  by the wall contacts' points.
- ``particles.dump``: LAMMPS ``dump custom`` style (OVITO: File > Load File), one row per
  particle (``type`` 1) and per wall contact point (``type`` 2, radius 0, ids after the
  largest particle id), so that every contact is a bond between two of its rows.
- ``contacts.dump``: LAMMPS ``dump local`` style with ``ITEM: BONDS`` and columns
  ``ParticleIdentifiers.A`` / ``.B`` that OVITO maps to the bond topology (add a Load
  trajectory modifier on particles.dump and pick this file).

Fields (SI units, lengths in ``length_unit_m``; NaN where a value is not defined):
particles ``id``, ``radius``, ``withheld`` (1: stress not given to the method),
``stress_measured_pa``, ``stress_inferred_pa`` and, with a ground truth,
``stress_true_pa`` and ``stress_error_pa`` (inferred - true), each Voigt (11, 22, 33, 23,
13, 12); contacts ``contact`` (row in the dataset), ``id_p``, ``id_q`` (-1: wall),
``wall``, ``virtual`` (1: over-detected, true force 0), ``normal``, ``force_inferred_n``
(on p) and, with a ground truth, ``force_true_n``, ``magnitude_error_n`` (|f| - |f_GT|),
``magnitude_error_rel`` (the same over <|f_GT|> of the true contacts), ``angle_error_deg``
(NaN where either force has no direction, harness.inference.metrics.directed) and
``zeroed`` (1: a true force with a direction inferred as zero).
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from ..data.dataset import Dataset
from ..data.conventions import VOIGT
from ..inference.metrics import Evaluation, directed, directed_angle_errors_deg, magnitude_errors

#: the files export_network writes, by kind
FILES = {"particles_vtu": "particles.vtu", "contacts_vtu": "contacts.vtu",
         "particles_dump": "particles.dump", "contacts_dump": "contacts.dump"}


def particle_fields(ds: Dataset, stress_pa: np.ndarray, true_stress_pa: np.ndarray | None = None
                    ) -> dict[str, np.ndarray]:
    """Per-particle fields (N_p,) or (N_p, 6) of the module docstring; ``stress_pa`` the
    inferred stresses K_st f / V, ``true_stress_pa`` the exact ones (Pa)."""
    out = {"id": ds.particle_id.astype(np.int64), "radius": ds.radius_m.astype(float),
           "withheld": np.isnan(ds.stress_pa).any(axis=1).astype(np.int32),
           "stress_measured_pa": ds.stress_pa.astype(float), "stress_inferred_pa": np.asarray(stress_pa, float)}
    if true_stress_pa is not None:
        out["stress_true_pa"] = np.asarray(true_stress_pa, float)
        out["stress_error_pa"] = out["stress_inferred_pa"] - out["stress_true_pa"]
    return out


def contact_fields(ds: Dataset, forces_n: np.ndarray) -> dict[str, np.ndarray]:
    """Per-contact fields (N_c,) or (N_c, 3) of the module docstring; the ground truth is
    ``ds.force_n`` (zero on virtual contacts) when ds carries forces."""
    f = np.asarray(forces_n, float)
    p_ids, q_ids, _ = ds.contact_bodies()
    virtual = ds.virtual_mask
    out = {"contact": np.arange(ds.n_contacts, dtype=np.int64), "id_p": p_ids.astype(np.int64),
           "id_q": q_ids.astype(np.int64), "wall": ds.is_wall_contact.astype(np.int32),
           "virtual": virtual.astype(np.int32), "normal": ds.contact_normal.astype(float), "force_inferred_n": f}
    if ds.force_n is not None:
        g = np.where(virtual[:, None], 0.0, ds.force_n)
        true = ~virtual
        mean = float(np.linalg.norm(g[true], axis=1).mean()) if true.any() else np.nan
        err = magnitude_errors(f, g)
        true_dir, inferred_dir = directed(f, g, mean)
        out.update({"force_true_n": g, "magnitude_error_n": err, "magnitude_error_rel": err / mean,
                    "angle_error_deg": np.where(true, directed_angle_errors_deg(f, g, mean), np.nan),
                    "zeroed": (true & true_dir & ~inferred_dir).astype(np.int32)})
    return out


def _segments(ds: Dataset) -> tuple[np.ndarray, np.ndarray]:
    """(points, lines): particle centres then wall contact points; one (2,) index pair per contact."""
    wall = ds.is_wall_contact
    wall_rows = np.flatnonzero(wall)
    points = np.vstack([ds.centre_m, ds.contact_point_m[wall_rows]])
    end = ds.contact_q.astype(np.int64).copy()
    end[wall_rows] = ds.n_particles + np.arange(len(wall_rows))
    return points, np.column_stack([ds.contact_p.astype(np.int64), end])


def export_network(folder: str | Path, ds: Dataset, forces_n: np.ndarray, stress_pa: np.ndarray, *,
                   true_stress_pa: np.ndarray | None = None, length_unit_m: float = 1.0,
                   extra_contact_fields: dict[str, np.ndarray] | None = None) -> dict[str, Path]:
    """Write the four files of the module docstring into ``folder`` (created); return them
    by kind. ``ds``: the geometry the method was given, with the true forces (or None);
    ``forces_n`` (N_c, 3) and ``stress_pa`` (N_p, 6) the inferred forces (N) and stresses
    (Pa); ``length_unit_m``: metres per written length unit (positions and radii);
    ``extra_contact_fields``: more (N_c,) per-contact fields, e.g. uncertainties."""
    import meshio

    folder = Path(folder)
    folder.mkdir(parents=True, exist_ok=True)
    paths = {k: folder / name for k, name in FILES.items()}
    parts = particle_fields(ds, stress_pa, true_stress_pa)
    parts["radius"] = parts["radius"] / length_unit_m
    contacts = contact_fields(ds, forces_n) | {k: np.asarray(v) for k, v in (extra_contact_fields or {}).items()}
    points, lines = _segments(ds)
    points = points / length_unit_m
    vertices = np.arange(ds.n_particles, dtype=np.int64)[:, None]
    meshio.write(paths["particles_vtu"], meshio.Mesh(points[:ds.n_particles], [("vertex", vertices)],
                                                     point_data=parts), binary=True, compression=None)
    meshio.write(paths["contacts_vtu"], meshio.Mesh(points, [("line", lines)],
                                                    cell_data={k: [v] for k, v in contacts.items()}),
                 binary=True, compression=None)
    _write_dumps(paths, ds, points, lines, parts, contacts)
    return paths


def export_evaluation(folder: str | Path, ev: Evaluation, *, length_unit_m: float = 1.0) -> dict[str, Path]:
    """export_network of one evaluated inference (harness.inference.metrics.Evaluation):
    the measured geometry with its true forces, the exact stresses as the truth."""
    return export_network(folder, ev.measured, ev.forces_n, ev.stress_pa, true_stress_pa=ev.exact.stress_pa,
                          length_unit_m=length_unit_m)


def export_point(folder: str | Path, point, forces_n: np.ndarray) -> dict[str, Path]:
    """export_network of one scenario point (harness.sweep.model.Point, evaluator "inference")
    and its inferred forces (N): its perturbed dataset, true forces and exact stresses;
    lengths in metres even when the point's chain changed the length unit."""
    from ..evaluators.inference import perturbed
    from ..mechanics.operators import stresses_from_forces

    exact, measured = perturbed(point)
    unit = float(measured.meta.get("length_unit_m", 1.0))
    stress = stresses_from_forces(measured, np.nan_to_num(forces_n)) / unit**2
    measured = measured.replace(stress_pa=measured.stress_pa / unit**2)  # back in Pa, like the others
    return export_evaluation(folder, Evaluation(exact, measured, forces_n, stress), length_unit_m=1.0 / unit)


def _columns(fields: dict[str, np.ndarray], tags: dict[int, tuple[str, ...]]) -> tuple[list[str], list[np.ndarray]]:
    """Flatten fields to dump columns: a (n, k) field becomes k columns name_tag."""
    names, cols = [], []
    for name, v in fields.items():
        if v.ndim == 1:
            names.append(name)
            cols.append(v)
        else:
            names += [f"{name.removesuffix('_pa').removesuffix('_n')}_{t}" for t in tags[v.shape[1]]]
            cols += list(v.T)
    return names, cols


def _write_dump(path: Path, kind: str, box: np.ndarray, names: list[str], cols: list[np.ndarray]) -> None:
    integer = [np.issubdtype(c.dtype, np.integer) for c in cols]
    header = (f"ITEM: TIMESTEP\n0\nITEM: NUMBER OF {kind}\n{len(cols[0])}\nITEM: BOX BOUNDS ff ff ff\n"
              + "".join(f"{lo:.9g} {hi:.9g}\n" for lo, hi in box.T) + f"ITEM: {kind} " + " ".join(names))
    table = np.column_stack([c.astype(float) for c in cols]) if cols else np.zeros((0, 0))
    np.savetxt(path, table, fmt=["%d" if i else "%.9g" for i in integer], header=header, comments="")


def _write_dumps(paths: dict[str, Path], ds: Dataset, points: np.ndarray, lines: np.ndarray,
                 parts: dict[str, np.ndarray], contacts: dict[str, np.ndarray]) -> None:
    n_p, n_extra = ds.n_particles, len(points) - ds.n_particles
    first = int(ds.particle_id.max()) + 1 if n_p else 1
    ids = np.concatenate([parts["id"], first + np.arange(n_extra, dtype=np.int64)])

    def pad(v: np.ndarray, fill: float | int) -> np.ndarray:
        return np.concatenate([v, np.full((n_extra, *v.shape[1:]), fill, dtype=v.dtype)])

    radius = np.concatenate([parts["radius"], np.zeros(n_extra)])
    lo = np.minimum((points - radius[:, None]).min(axis=0), points.min(axis=0))
    hi = np.maximum((points + radius[:, None]).max(axis=0), points.max(axis=0))
    box = np.vstack([lo, hi])
    atoms = {"id": ids, "type": np.repeat(np.array([1, 2], np.int64), [n_p, n_extra]),
             "x": points[:, 0], "y": points[:, 1], "z": points[:, 2], "radius": radius}
    atoms.update({k: pad(v, 0 if np.issubdtype(v.dtype, np.integer) else np.nan)
                  for k, v in parts.items() if k not in ("id", "radius")})
    names, cols = _columns(atoms, {6: tuple(VOIGT)})
    _write_dump(paths["particles_dump"], "ATOMS", box, names, cols)
    bonds = {"ParticleIdentifiers.A": ids[lines[:, 0]], "ParticleIdentifiers.B": ids[lines[:, 1]], **contacts}
    names, cols = _columns(bonds, {3: ("x", "y", "z")})
    _write_dump(paths["contacts_dump"], "BONDS", box, names, cols)
