"""Turn one stage's LIGGGHTS dumps into a ground-truth Dataset (spec section 6).

Pair contacts: p = atom i, q = atom j, force on i, normal n = (c_i - c_j)/|c_i - c_j|,
contact point c_i - (R_i - delta/2) n, the middle of the overlap, which is where
LIGGGHTS's torques act (lever R - delta/2 on each sphere). For equal radii it is the
midpoint of the centres that LIGGGHTS dumps; for a bidisperse packing the dumped point
was ~1e-6 m off and left moment residuals of 1e-3. Wall contacts: point = particle centre projected on the wall, normal = the
wall's normal into the packing; entries of one particle on several triangles of the same
wall are summed; at a frictionless wall the force is projected on the normal.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from ..data.dataset import Dataset, positions_in
from ..data.derived_columns import pair_normals, pair_points, wall_points
from ..io.frame_dataset import PairContacts, WallContacts, frame_dataset
from ..io.frame_dataset import atom_force_mismatch as frame_atom_force_mismatch
from ..io.liggghts_dump import DumpFormatError, DumpFrame, read_last_frame
from .config import DemConfig
from .deck import WALLS, wall

PAIR = {"pos_i": (1, 2, 3), "pos_j": (4, 5, 6), "id_i": 7, "id_j": 8, "periodic": 9,
        "force": (10, 11, 12)}
WALLC = {"point": (1, 2, 3), "pos": (4, 5, 6), "mesh": 7, "tri": 8, "id": 9, "force": (10, 11, 12)}


def _cols(frame: DumpFrame, compute: str, idx) -> np.ndarray:
    names = [f"c_{compute}[{i}]" for i in np.atleast_1d(idx)]
    out = frame.columns_of(*names)
    return out[:, 0] if np.isscalar(idx) else out


def _indices(frame: DumpFrame, ids: np.ndarray, atom_ids: np.ndarray, what: str) -> np.ndarray:
    """Particle indices of the ``ids`` a dump row names; an unknown id is an error naming its line."""
    ids = ids.astype(np.int64)
    found, unknown = positions_in(atom_ids, ids)
    if unknown.any():
        row = int(np.flatnonzero(unknown)[0])
        raise DumpFormatError(
            f"{frame.path}: line {frame.line_of_row(row)}: {what} {ids[row]} is not an atom of the atom dump"
        )
    return found


def assemble_stage(stage_dir: Path, cfg: DemConfig, wall_positions: dict[str, float],
                   meta: dict) -> Dataset:
    """Dataset of one relaxed stage folder (atoms.dump, pairs.dump, walls.dump)."""
    atoms = read_last_frame(stage_dir / "atoms.dump")
    pairs = read_last_frame(stage_dir / "pairs.dump")
    walls = read_last_frame(stage_dir / "walls.dump")
    for frame in (pairs, walls):
        if frame.timestep != atoms.timestep:
            raise DumpFormatError(f"{frame.path}: last timestep {frame.timestep} differs from the atom dump's "
                                  f"{atoms.timestep} ({atoms.path})")
    meta = {**meta, "loading": {**meta.get("loading", {}), "dump_timestep": atoms.timestep}}
    order = np.argsort(atoms.column("id"))
    ids = atoms.column("id")[order].astype(np.int64)
    centre = atoms.columns_of("x", "y", "z")[order]
    radius = atoms.column("radius")[order]

    # pair contacts
    if np.any(_cols(pairs, "pgl", PAIR["periodic"]) != 0):
        raise DumpFormatError(f"{pairs.path}: periodic contacts are not supported (walls bound the box)")
    p_pair = _indices(pairs, _cols(pairs, "pgl", PAIR["id_i"]), ids, "atom id")
    q_pair = _indices(pairs, _cols(pairs, "pgl", PAIR["id_j"]), ids, "atom id")
    f_pair = _cols(pairs, "pgl", PAIR["force"])
    # the rules the dataset reader derives the normals and points with when a file leaves them out
    n_pair, dist = pair_normals(centre, p_pair, q_pair)
    x_pair = pair_points(centre, radius, p_pair, q_pair, n_pair, dist)

    # wall contacts, summed over the triangles of one wall
    p_wall = _indices(walls, _cols(walls, "wgl", WALLC["id"]), ids, "atom id")
    mesh = _cols(walls, "wgl", WALLC["mesh"]).astype(np.int64)
    if np.any((mesh < 0) | (mesh >= len(WALLS))):
        row = int(np.flatnonzero((mesh < 0) | (mesh >= len(WALLS)))[0])
        raise DumpFormatError(f"{walls.path}: line {walls.line_of_row(row)}: unknown mesh index {mesh[row]}")
    key, inverse = np.unique(p_wall * len(WALLS) + mesh, return_inverse=True)
    f_wall = np.zeros((len(key), 3))
    np.add.at(f_wall, inverse, _cols(walls, "wgl", WALLC["force"]))
    p_w, mesh_w = key // len(WALLS), key % len(WALLS)
    wall_normal = np.array([[(1.0 if wall(w).axis == a else 0.0) * (-1.0 if wall(w).high else 1.0)
                             for a in range(3)] for w in WALLS])
    level = np.array([wall_positions.get(w, cfg.box_edge_m if wall(w).high else 0.0) for w in WALLS])
    wall_point = wall_normal * 0.0
    for k, w in enumerate(WALLS):
        wall_point[k, wall(w).axis] = level[k]
    x_w = wall_points(centre, p_w, wall_point, wall_normal, mesh_w)  # the centre with the wall's coordinate
    return frame_dataset(ids, centre, radius, PairContacts(p_pair, q_pair, x_pair, n_pair, f_pair),
                         WallContacts(p_w, mesh_w, x_w, f_wall), WALLS, wall_normal, wall_point, cfg.friction_pp,
                         cfg.friction_pw, meta)


def atom_force_mismatch(stage_dir: Path, ds: Dataset) -> float:
    """max |sum of dumped contact forces - per-atom force fx fy fz| / <|f|> (a cross-check)."""
    atoms = read_last_frame(stage_dir / "atoms.dump")
    order = np.argsort(atoms.column("id"))
    return frame_atom_force_mismatch(ds, atoms.columns_of("fx", "fy", "fz")[order])
