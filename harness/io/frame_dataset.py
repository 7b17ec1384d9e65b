"""The ground-truth Dataset of one dumped DEM frame, whichever engine dumped it.

The LIGGGHTS stage assembler (``harness.dem.assemble``) and the LAMMPS reader
(``harness.io.lammps``) each read their own files into the same arrays; this module
turns those arrays into a Dataset (stresses from the forces, Eq. 1) and cross-checks
the forces against the engine's per-atom totals.
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np

from ..data.conventions import WALL
from ..data.dataset import Dataset
from ..mechanics.operators import stresses_from_forces


class PairContacts(NamedTuple):
    """Particle-particle contacts: indices p, q (into the particles), points (m), unit
    normals from q to p, forces on p (N)."""
    p: np.ndarray
    q: np.ndarray
    point_m: np.ndarray
    normal: np.ndarray
    force_n: np.ndarray


class WallContacts(NamedTuple):
    """Particle-wall contacts: particle indices, wall indices, points (m), forces on the
    particle (N); their normals are the walls'."""
    p: np.ndarray
    wall: np.ndarray
    point_m: np.ndarray
    force_n: np.ndarray


def frame_dataset(ids: np.ndarray, centre_m: np.ndarray, radius_m: np.ndarray, pairs: PairContacts,
                  walls: WallContacts, wall_name: tuple[str, ...], wall_normal: np.ndarray,
                  wall_point_m: np.ndarray, friction_pp: float, friction_pw: float, meta: dict) -> Dataset:
    """The Dataset of one frame, its stresses those of the forces; with frictionless walls
    (``friction_pw`` 0) a wall force keeps only its normal part."""
    n_w = wall_normal[walls.wall]
    f_w = walls.force_n
    if friction_pw == 0.0:
        f_w = np.sum(f_w * n_w, axis=1, keepdims=True) * n_w
    n_pp, n_pw = len(pairs.p), len(walls.p)
    ds = Dataset(
        particle_id=ids, centre_m=centre_m, radius_m=radius_m,
        volume_m3=4.0 / 3.0 * np.pi * radius_m**3,
        stress_pa=np.zeros((len(ids), 6)),
        contact_p=np.concatenate([pairs.p, walls.p]),
        contact_q=np.concatenate([pairs.q, np.full(n_pw, WALL)]),
        contact_wall=np.concatenate([np.full(n_pp, WALL), walls.wall]),
        contact_point_m=np.vstack([pairs.point_m, walls.point_m]),
        contact_normal=np.vstack([pairs.normal, n_w]),
        contact_friction=np.concatenate([np.full(n_pp, float(friction_pp)), np.full(n_pw, float(friction_pw))]),
        force_n=np.vstack([pairs.force_n, f_w]),
        wall_name=tuple(wall_name), wall_normal=wall_normal, wall_point_m=wall_point_m, meta=meta,
    )
    return ds.replace(stress_pa=stresses_from_forces(ds, ds.force_n))


def atom_force_mismatch(ds: Dataset, atom_force_n: np.ndarray) -> float:
    """max |sum of contact forces - dumped per-atom force| / <|f|>, the per-atom forces in
    the dataset's particle order: a cross-check that holds when contacts are the only
    forces (no gravity, no damping fix at the dump)."""
    total = np.zeros_like(atom_force_n)
    np.add.at(total, ds.contact_p, ds.force_n)
    pair = ds.contact_q >= 0
    np.add.at(total, ds.contact_q[pair], -ds.force_n[pair])
    return float(np.abs(total - atom_force_n).max() / np.linalg.norm(ds.force_n, axis=1).mean())
