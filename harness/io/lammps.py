"""Ground-truth Dataset from LAMMPS granular dumps (a second DEM engine).

A LAMMPS folder holds three files (names can be changed in the sidecar's ``[files]``):

``lammps.toml``
    what the dumps do not carry: ``name``, ``[materials]`` (``youngs_modulus_pa``,
    ``friction_pp``, ``friction_pw``; optional ``poisson_ratio``, ``density_kg_m3``),
    optional ``[loading]`` and ``[provenance]`` tables (copied into the dataset's meta),
    optional ``[pairs]`` column names, and one ``[[walls]]`` entry per ``fix wall/gran``
    plane: ``name``, ``fix`` (the fix ID), ``normal`` (unit, into the packing), ``point``
    (a point of the plane, m).
``atoms.dump``
    ``dump custom``: ``id x y z radius fx fy fz`` and, for each wall fix W (declared with
    the ``contacts`` keyword, one plane per fix), ``f_W[1]`` ... ``f_W[7]``: 1 if the atom
    touches the wall, the force on the atom by the wall, the contact point on the wall.
``pairs.dump``
    ``dump local`` of ``compute property/local patom1 patom2 cutoff radius`` and
    ``compute pair/local fx fy fz p1 p2 p3 cutoff radius`` (pair_style granular): by
    default columns ``c_pid[1] c_pid[2]`` (ids i, j) and ``c_pf[1..3]`` (normal force on
    i), ``c_pf[4..6]`` (tangential force on i). ``tests/data/lammps_small/in.granular``
    is a deck that writes exactly these. Write both dumps with ``dump_modify ... format
    float %.17g``: LAMMPS's default 6 digits put a floor of ~1e-6 on every residual.

Conventions (spec section 2): p = atom i, q = atom j, f = normal + tangential force on i
by j, n = (c_i - c_j)/|c_i - c_j|, contact point c_i - (R_i - delta/2) n, where
pair_style granular applies its torques (lever ``radi - 0.5 delta`` on both spheres).
Wall contacts: p = the atom, point = the dumped point on the wall, n = the wall's normal;
at a frictionless wall (friction_pw = 0) the force is projected on the normal. Stresses
are exact: K_st f / V. The last frame of each dump is read; their timesteps must agree.
"""

from __future__ import annotations

import logging
from pathlib import Path
from typing import Any

import numpy as np

from ..data.dataset import Dataset
from ..mechanics.equilibrium import equilibrium_report
from ..errors import UserError
from ..data.table_checks import did_you_mean, positions_in
from ..files import read_toml
from .frame_dataset import PairContacts, WallContacts, atom_force_mismatch, frame_dataset
from .liggghts_dump import DumpFormatError, DumpFrame, read_last_frame

log = logging.getLogger(__name__)

SIDECAR = "lammps.toml"
DEFAULT_FILES = {"atoms": "atoms.dump", "pairs": "pairs.dump"}
DEFAULT_PAIR_COLUMNS: dict[str, Any] = {
    "id_i": "c_pid[1]", "id_j": "c_pid[2]",
    "normal_force": ["c_pf[1]", "c_pf[2]", "c_pf[3]"],
    "tangential_force": ["c_pf[4]", "c_pf[5]", "c_pf[6]"],
}
_KEYS = {
    "": {"name", "description", "materials", "loading", "provenance", "files", "pairs", "walls"},
    "materials": {"youngs_modulus_pa", "poisson_ratio", "density_kg_m3", "friction_pp", "friction_pw"},
    "files": set(DEFAULT_FILES),
    "pairs": set(DEFAULT_PAIR_COLUMNS),
    "walls": {"name", "fix", "normal", "point"},
}
_REQUIRED_MATERIALS = ("youngs_modulus_pa", "friction_pp", "friction_pw")
#: a dumped wall contact point may lie this far (relative to the atom radius) off its plane
PLANE_TOLERANCE = 1e-6


class LammpsInputError(UserError):
    """A LAMMPS folder's sidecar or dumps are missing, inconsistent or malformed."""


def is_lammps_folder(path: str | Path) -> bool:
    """True for a folder holding a ``lammps.toml`` sidecar."""
    return (Path(path) / SIDECAR).is_file()


def read_lammps(path: str | Path) -> Dataset:
    """The ground-truth Dataset of a LAMMPS folder (see the module docstring for its files)."""
    folder = Path(path)
    if not folder.is_dir():
        raise LammpsInputError(f"{folder}: not a folder (a LAMMPS dataset is a folder with {SIDECAR})")
    side = _read_sidecar(folder / SIDECAR)
    files = {**DEFAULT_FILES, **side.get("files", {})}
    atoms = read_last_frame(folder / files["atoms"])
    pairs = read_last_frame(folder / files["pairs"])
    if pairs.timestep != atoms.timestep:
        raise DumpFormatError(f"{pairs.path}: last timestep {pairs.timestep} differs from the atom dump's "
                              f"{atoms.timestep} ({atoms.path})")
    cols = {**DEFAULT_PAIR_COLUMNS, **side.get("pairs", {})}

    order = np.argsort(atoms.column("id"))
    ids = atoms.column("id")[order].astype(np.int64)
    if np.any(np.diff(ids) == 0):
        dup = int(ids[np.flatnonzero(np.diff(ids) == 0)[0]])
        raise DumpFormatError(f"{atoms.path}: atom id {dup} appears twice in the frame at timestep {atoms.timestep}")
    centre = atoms.columns_of("x", "y", "z")[order]
    radius = atoms.column("radius")[order]

    p, q, f_pair = _pair_rows(pairs, cols, ids)
    d = centre[p] - centre[q]
    dist = np.linalg.norm(d, axis=1)
    n_pair = d / dist[:, None]
    overlap = radius[p] + radius[q] - dist
    x_pair = centre[p] - (radius[p] - overlap / 2)[:, None] * n_pair

    walls = side["walls"]
    wall_normal = np.array([w["normal"] for w in walls], float).reshape(-1, 3)
    wall_point = np.array([w["point"] for w in walls], float).reshape(-1, 3)
    per_wall = [_wall_rows(atoms, order, w, wall_normal[k], wall_point[k], centre, radius)
                for k, w in enumerate(walls)]  # one vectorised pass per wall plane
    p_w = np.concatenate([np.zeros(0, np.int64), *(rows for rows, _, _ in per_wall)])
    w_w = np.concatenate([np.zeros(0, np.int64), *(np.full(len(rows), k) for k, (rows, _, _) in enumerate(per_wall))])
    x_w = np.vstack([np.zeros((0, 3)), *(x for _, x, _ in per_wall)])
    f_w = np.vstack([np.zeros((0, 3)), *(f for _, _, f in per_wall)])
    mats = side["materials"]

    meta = {
        "name": side.get("name") or folder.name,
        "materials": dict(mats),
        "loading": {**side.get("loading", {}), "dump_timestep": atoms.timestep},
        "provenance": {"engine": "LAMMPS", **side.get("provenance", {}), "source_folder": str(folder)},
    }
    if "description" in side:
        meta["description"] = side["description"]
    ds = frame_dataset(ids, centre, radius, PairContacts(p, q, x_pair, n_pair, f_pair), WallContacts(p_w, w_w, x_w, f_w),
                       tuple(str(w["name"]) for w in walls), wall_normal, wall_point, mats["friction_pp"],
                       mats["friction_pw"], meta)
    report = equilibrium_report(ds).to_dict()
    report["atom_force_mismatch"] = atom_force_mismatch(ds, atoms.columns_of("fx", "fy", "fz")[order])
    log.info("%s: %d particles, %d contacts, |K_eq f|/|K_st f| = %.2e", folder, ds.n_particles,
             ds.n_contacts, report["equilibrium_residual"])
    return ds.replace(meta={**meta, "equilibrium": report})


# ---- dumps -> contact arrays -------------------------------------------------------------

def _atom_indices(frame: DumpFrame, values: np.ndarray, ids: np.ndarray) -> np.ndarray:
    values = values.astype(np.int64)
    found, unknown = positions_in(ids, values)
    if unknown.any():
        row = int(np.flatnonzero(unknown)[0])
        raise DumpFormatError(f"{frame.path}: line {frame.line_of_row(row)}: atom id {values[row]} "
                              "is not an atom of the atom dump")
    return found


def _pair_rows(pairs: DumpFrame, cols: dict[str, Any], ids: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(p, q, force on p) of every pair row; a self or repeated pair is an error naming its line."""
    p = _atom_indices(pairs, pairs.column(cols["id_i"]), ids)
    q = _atom_indices(pairs, pairs.column(cols["id_j"]), ids)
    force = pairs.columns_of(*cols["normal_force"]) + pairs.columns_of(*cols["tangential_force"])
    same = p == q
    if same.any():
        row = int(np.flatnonzero(same)[0])
        raise DumpFormatError(f"{pairs.path}: line {pairs.line_of_row(row)}: atom {ids[p[row]]} in contact with itself")
    key = np.minimum(p, q) * len(ids) + np.maximum(p, q)
    _, first, counts = np.unique(key, return_index=True, return_counts=True)
    if np.any(counts > 1):
        k = int(np.flatnonzero(counts > 1)[0])
        row = int(np.flatnonzero(key == key[first[k]])[1])
        raise DumpFormatError(f"{pairs.path}: line {pairs.line_of_row(row)}: pair {ids[p[row]]}-{ids[q[row]]} "
                              "appears twice (newton off across processors? run serial or with newton on)")
    return p, q, force


def _wall_rows(atoms: DumpFrame, order: np.ndarray, wall: dict, normal: np.ndarray, point: np.ndarray,
               centre: np.ndarray, radius: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(atom indices, contact points, forces on the atoms) of one fix wall/gran plane."""
    fix = wall["fix"]
    missing = [c for c in (f"f_{fix}[{k}]" for k in range(1, 8)) if c not in atoms.columns]
    if missing:
        raise LammpsInputError(f"{atoms.path}: wall {wall['name']!r} of {SIDECAR} names fix {fix!r}, but the atom "
                               f"dump has no column {missing[0]} (dump f_{fix}[1] ... f_{fix}[7] of a fix "
                               f"wall/gran with the contacts keyword)")
    flag = atoms.column(f"f_{fix}[1]")[order]
    force = atoms.columns_of(*(f"f_{fix}[{k}]" for k in (2, 3, 4)))[order]
    x = atoms.columns_of(*(f"f_{fix}[{k}]" for k in (5, 6, 7)))[order]
    touching = np.flatnonzero(flag != 0.0)
    x, force = x[touching], force[touching]
    off = np.abs((x - point) @ normal)
    side = np.einsum("ij,j->i", centre[touching] - x, normal)
    bad = (off > PLANE_TOLERANCE * radius[touching]) | (side <= 0.0)
    if bad.any():
        k = int(np.flatnonzero(bad)[0])
        row = int(order[touching[k]])
        what = (f"is {off[k]:.3e} m off the plane declared for wall {wall['name']!r}" if off[k] >
                PLANE_TOLERANCE * radius[touching[k]] else
                f"has its centre behind wall {wall['name']!r} (normal {normal.tolist()} must point into the packing)")
        raise LammpsInputError(f"{atoms.path}: line {atoms.line_of_row(row)}: the contact point f_{fix}[5..7] "
                               f"of atom {int(atoms.column('id')[row])} {what}")
    return touching, x, force


# ---- sidecar ------------------------------------------------------------------------------

def _read_sidecar(path: Path) -> dict[str, Any]:
    if not path.is_file():
        raise LammpsInputError(f"{path.parent}: no {SIDECAR} (the sidecar naming materials, files and walls)")
    side = read_toml(path, "LAMMPS sidecar", LammpsInputError)
    _check_keys(path, "", side)
    for table in ("materials", "files", "pairs", "loading", "provenance"):
        if table in side and not isinstance(side[table], dict):
            raise LammpsInputError(f"{path}: [{table}] must be a table")
        if table in _KEYS and table in side:
            _check_keys(path, table, side[table])
    mats = side.get("materials")
    if mats is None:
        raise LammpsInputError(f"{path}: no [materials] table (needs {', '.join(_REQUIRED_MATERIALS)})")
    for key in _REQUIRED_MATERIALS:
        if key not in mats:
            raise LammpsInputError(f"{path}: [materials] has no {key}")
    for key, value in mats.items():
        if isinstance(value, bool) or not isinstance(value, (int, float)) or not np.isfinite(value) or value < 0 \
                or (key == "youngs_modulus_pa" and value == 0):
            raise LammpsInputError(f"{path}: [materials] {key} = {value!r} must be a finite number "
                                   f"{'> 0' if key == 'youngs_modulus_pa' else '>= 0'}")
    for key in ("normal_force", "tangential_force"):
        value = side.get("pairs", {}).get(key)
        if value is not None and (not isinstance(value, list) or len(value) != 3):
            raise LammpsInputError(f"{path}: [pairs] {key} must list three column names")
    walls = side.get("walls", [])
    if not isinstance(walls, list):
        raise LammpsInputError(f"{path}: walls must be [[walls]] entries")
    for k, w in enumerate(walls):
        where = f"{path}: [[walls]] entry {k + 1}"
        _check_keys(path, "walls", w, where)
        for key in _KEYS["walls"]:
            if key not in w:
                raise LammpsInputError(f"{where} has no {key}")
        for key in ("normal", "point"):
            v = np.asarray(w[key], dtype=object)
            if v.shape != (3,) or not all(isinstance(c, (int, float)) and not isinstance(c, bool) for c in v):
                raise LammpsInputError(f"{where} ({w['name']!r}): {key} must be three numbers")
        if abs(np.linalg.norm(np.asarray(w["normal"], float)) - 1.0) > 1e-9:
            raise LammpsInputError(f"{where} ({w['name']!r}): normal {w['normal']} is not a unit vector")
    names = [w["name"] for w in walls]
    if len(set(names)) != len(names):
        raise LammpsInputError(f"{path}: two [[walls]] entries share a name ({names})")
    side["walls"] = walls
    return side


def _check_keys(path: Path, table: str, values: dict, where: str | None = None) -> None:
    for key in values:
        if key not in _KEYS[table]:
            hint = did_you_mean(key, _KEYS[table]) or f" (allowed: {', '.join(sorted(_KEYS[table]))})"
            raise LammpsInputError(f"{where or path}: unknown key {key!r}" + (f" in [{table}]" if table else "")
                                   + hint)

