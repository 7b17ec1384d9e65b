"""The on-disk schema of a dataset folder, and the validating reader behind ``Dataset.load``.

Layered as the measured-data reader: find the files -> parse ``dataset.json`` -> read each
table and check its columns against :data:`SCHEMA` (names, types) -> convert and check
values row-wise with boolean masks (finite, positive, unit normals, ids) -> resolve the
bodies of each contact -> check the geometry (self-contacts, duplicates, normals into
p, contact points near both surfaces) -> counts and sign convention. Columns marked
``derived`` may be left out (the shipped ground truth leaves them out): the reader then
computes them from the others with the rules of :mod:`harness.data.derived_columns`, bit for
bit as the DEM assembler did; a file that has them keeps its own values. The first
violation raises :class:`DatasetError` (a ``UserError``: exit code 2) naming the file,
the row (and particle or contact), the column and the rule; nothing invalid reaches a
solver. :func:`schema_markdown` renders the schema as the README's table.
"""

from __future__ import annotations

import json
import logging
import math
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from .conventions import VOIGT, WALL
from .derived_columns import NORMAL_RULE, POINT_RULE, STRESS_RULE, contact_normals, contact_points, contact_stresses
from ..errors import UserError
from .sign_convention import force_sign_problem, stress_sign_problem
from .table_checks import (Table, did_you_mean, find_table, first_duplicates, pair_keys, positions_in, read_frame, show,
                           surface_gaps)

log = logging.getLogger(__name__)

STRESS_COLUMNS = [f"s{c}" for c in VOIGT]
FORMAT_VERSION = 1
SIDECAR = "dataset.json"
#: a contact point may lie this far (in radii) from the surface of either body
POINT_TOLERANCE = 0.75
#: |n| must be 1 to within this
UNIT_TOLERANCE = 1e-6
#: the largest stress magnitude (Pa) a grain may carry, and that a contact force may put on
#: the cross-section pi r_p^2 of its particle p: 1 TPa, about the Young's modulus of diamond
#: (beyond it a value is a unit or overflow error, and its squares overflow in the solvers)
MAX_STRESS_PA = 1e12
_FORMATS = ("parquet", "csv")


class DatasetError(UserError, ValueError):
    """A dataset on disk is missing, malformed or inconsistent."""


@dataclass(frozen=True)
class Column:
    """One column of a table: its name, type, unit and the rule the reader enforces."""

    name: str
    dtype: str
    unit: str
    rule: str
    required: bool = True
    #: how the reader computes the column when the file leaves it out ("" = it cannot);
    #: columns with the same rule come together: all of them or none
    derived: str = ""


def _xyz(prefix: str, unit: str, rule: str, required: bool = True, derived: str = "") -> tuple[Column, ...]:
    return tuple(Column(f"{prefix}{c}", "float64", unit, rule, required and not derived, derived) for c in "xyz")


SCHEMA: dict[str, tuple[Column, ...]] = {
    "particles": (
        Column("id", "int64", "", "integer >= 0, unique"),
        *_xyz("", "m", "centre; finite"),
        Column("radius", "float64", "m", "finite, > 0"),
        Column("volume", "float64", "m³", "finite, > 0"),
        *(Column(s, "float64", "Pa", f"Voigt order; finite or NaN (= missing), at most {MAX_STRESS_PA:g} Pa in magnitude; "
                 "tension positive: a compressed packing has negative normal stresses", False, STRESS_RULE)
          for s in STRESS_COLUMNS),
    ),
    "contacts": (
        Column("p", "int64", "", "a particle id"),
        Column("q", "int64", "", "a particle id other than p, or -1 for a wall; one contact per pair of bodies"),
        Column("wall", "string", "", "a name in the walls table when q = -1, else empty"),
        *_xyz("", "m", f"contact point; finite, within {POINT_TOLERANCE:g} radii of the surface of p and of "
                       "q (of the wall's plane)", derived=POINT_RULE),
        *(Column(f"n{c}", "float64", "", "unit normal (to 1e-6) pointing into p; finite", False, NORMAL_RULE)
          for c in "xyz"),
        Column("mu", "float64", "", "friction coefficient used in the constraints; finite, >= 0"),
        *_xyz("f", "N", f"the force on p by q; all three or none (measured data); finite, each at most "
                        f"{MAX_STRESS_PA:g} Pa x pi r_p^2 in magnitude; not all zero; repulsive (f . n > 0) for most contacts",
              required=False),
        Column("virtual", "bool", "", "over-detected contact (true force 0: its fx, fy, fz must be 0)",
               required=False),
    ),
    "walls": (
        Column("name", "string", "", "non-empty, unique"),
        *(Column(f"n{c}", "float64", "", "unit normal (to 1e-6) pointing into the packing; finite") for c in "xyz"),
        *_xyz("", "m", "a point of the plane; finite"),
    ),
}
#: dataset.json keys the reader checks: (dotted key, JSON type, unit, rule, required)
SIDECAR_KEYS: tuple[tuple[str, str, str, str, bool], ...] = (
    ("name", "string", "", "non-empty; missing or null: the folder's name", False),
    ("materials.youngs_modulus_pa", "number", "Pa", "finite, > 0", True),
    ("materials.friction_pp", "number", "", "finite, >= 0", False),
    ("materials.friction_pw", "number", "", "finite, >= 0", False),
    ("materials.poisson_ratio", "number", "", "in (-1, 0.5]", False),
    ("loading.geometry", "string", "", "e.g. uniaxial, triaxial", False),
    ("loading.pressure_pa", "number", "Pa", "finite, >= 0", False),
    ("counts.particles", "integer", "", "the number of rows of particles", False),
    ("counts.contacts", "integer", "", "the number of rows of contacts", False),
    ("counts.walls", "integer", "", "the number of rows of walls", False),
    ("format_version", "integer", "", f"<= {FORMAT_VERSION}", False),
)


def schema_markdown() -> str:
    """The schema as a Markdown table (the README's dataset-format table is this text);
    consecutive columns with the same type, unit and rule share a row."""
    lines = ["| file | column | type | unit | rule |", "|---|---|---|---|---|"]
    for table, columns in SCHEMA.items():
        groups: list[list[Column]] = []
        for c in columns:
            last = groups[-1][0] if groups else None
            if last is not None and (last.dtype, last.unit, last.rule, last.required, last.derived) == (
                    c.dtype, c.unit, c.rule, c.required, c.derived):
                groups[-1].append(c)
            else:
                groups.append([c])
        for g in groups:
            c = g[0]
            names = " ".join(f"`{x.name}`" for x in g)
            rule = f"{'' if c.required or c.derived else 'optional; '}{c.rule}"
            rule += f"; **derived when absent**: {c.derived}" if c.derived else ""
            lines.append(f"| `{table}.parquet` | {names} | {c.dtype} | {c.unit} | {rule} |")
    for key, kind, unit, rule, required in SIDECAR_KEYS:
        lines.append(f"| `{SIDECAR}` | `{key}` | {kind} | {unit} | {'required; ' if required else ''}{rule} |")
    return "\n".join(lines) + "\n"


# ---- dataset.json -----------------------------------------------------------------------

def _lookup(meta: dict, dotted: str) -> tuple[bool, Any]:
    node: Any = meta
    for part in dotted.split("."):
        if not isinstance(node, dict) or part not in node:
            return False, None
        node = node[part]
    return True, node


def read_sidecar(path: Path) -> dict[str, Any]:
    """dataset.json as a dict (format_version removed), its checked keys validated."""
    try:
        meta = json.loads(path.read_bytes())
    except json.JSONDecodeError as err:
        raise DatasetError(f"{path}, line {err.lineno} column {err.colno}: not valid JSON ({err.msg}); "
                           "a truncated or hand-edited file?") from None
    except (UnicodeDecodeError, OSError) as err:
        raise DatasetError(f"{path}: cannot be read ({err})") from None
    if not isinstance(meta, dict):
        raise DatasetError(f"{path}: must hold a JSON object {{...}}, not a {type(meta).__name__}")
    for part in ("materials", "loading", "counts"):
        if part in meta and not isinstance(meta[part], dict):
            raise DatasetError(f"{path}: key {part!r} must be an object {{...}}, not {show(meta[part])}")
    for key, kind, unit, rule, required in SIDECAR_KEYS:
        present, value = _lookup(meta, key)
        if not present:
            if required:
                raise DatasetError(f"{path}: key {key!r} is missing ({kind}{', ' + unit if unit else ''}; {rule})")
            continue
        if kind == "string":
            ok = isinstance(value, str) and (not rule.startswith("non-empty") or value.strip() != "")
            ok = ok or (key == "name" and value is None)
        elif kind == "integer":
            ok = isinstance(value, int) and not isinstance(value, bool) and value >= 0
            ok = ok and (key != "format_version" or value <= FORMAT_VERSION)
        else:
            ok = isinstance(value, (int, float)) and not isinstance(value, bool) and math.isfinite(value)
            if ok and key.endswith("poisson_ratio"):
                ok = -1 < value <= 0.5
            elif ok:
                ok = value > 0 if rule.endswith("> 0") else value >= 0
        if not ok:
            raise DatasetError(f"{path}: key {key!r} = {json.dumps(value)} breaks the rule: {kind}, {rule}")
    return meta


# ---- tables -----------------------------------------------------------------------------

def _read(folder: Path, kind: str, counts: dict[str, int], required: bool = True) -> Table | None:
    """Read one table, check its columns (names, Parquet types) and its row count."""
    path = find_table(folder, kind, DatasetError, required=required, formats=_FORMATS)
    if path is None:
        return None
    frame = read_frame(path, DatasetError)
    columns = SCHEMA[kind]
    known = [c.name for c in columns]
    unknown = [c for c in frame.columns if c not in known]
    for c in columns:
        if c.required and c.name not in frame.columns:
            raise DatasetError(f"{path}: missing column {c.name!r}{did_you_mean(c.name, unknown)}; the {kind} "
                               f"table needs {', '.join(x.name for x in columns if x.required)}")
    for group in derived_groups(kind):
        absent = [c for c in group if c not in frame.columns]
        if 0 < len(absent) < len(group):
            raise DatasetError(f"{path}: missing column {absent[0]!r}{did_you_mean(absent[0], unknown)}; give all of "
                               f"{', '.join(group)} or none of them (then they are derived from the other columns)")
    for col in unknown:
        hint = did_you_mean(col, known)
        if hint:  # a probable misspelling of an optional column is an error, not a silent skip
            raise DatasetError(f"{path}: unknown column {col!r}{hint}")
        log.info("%s: column %r is not used", path, col)
    table = Table(path, frame, DatasetError)
    if not table.csv:  # Parquet keeps types: a number stored as text is a schema violation
        for c in columns:
            if c.name in frame.columns and c.dtype in ("int64", "float64"):
                s = frame[c.name]
                if s.dtype.kind not in "iuf":
                    raise DatasetError(f"{path}: column {c.name!r} is stored as {frame.stored[c.name]}, not as numbers "
                                       f"({c.dtype}{', ' + c.unit if c.unit else ''})")
    if kind in counts and counts[kind] != len(frame):
        raise DatasetError(f"{path}: {len(frame)} rows, but {SIDECAR} says counts.{kind} = {counts[kind]} "
                           "(a truncated or mixed-up table?)")
    return table


def derived_groups(kind: str) -> list[tuple[str, ...]]:
    """The columns of table ``kind`` the reader derives when absent, grouped by rule (all or none)."""
    groups: dict[str, list[str]] = {}
    for c in SCHEMA[kind]:
        if c.derived:
            groups.setdefault(c.derived, []).append(c.name)
    return [tuple(g) for g in groups.values()]


def _has(table: Table, columns) -> bool:
    return all(c in table.frame.columns for c in columns)


def _integers(table: Table, column: str) -> np.ndarray:
    values = table.numbers(column)
    table.fail(values != np.round(values), lambda r: f"column {column!r}: {show(values[r])} is not an integer")
    return values.astype(np.int64)


def _booleans(table: Table, column: str) -> np.ndarray:
    s = table.frame[column]
    if s.dtype == bool:
        return s.copy()
    txt = np.strings.lower(table.text(column).astype(str)).astype(object)
    table.fail(~np.isin(txt, ["true", "1", "false", "0", ""]),
               lambda r: f"column {column!r}: {txt[r]!r} is not true/false")
    return np.isin(txt, ["true", "1"])


def _unit_vectors(table: Table, names: tuple[str, str, str], what: str) -> np.ndarray:
    v = np.column_stack([table.numbers(c) for c in names])
    length = np.linalg.norm(v, axis=1)
    table.fail(length < 1e-12, f"zero-length {what} ({', '.join(names)})")
    table.fail(np.abs(length - 1) > UNIT_TOLERANCE,
               lambda r: f"{what} ({', '.join(names)}) has length {length[r]:.6g}; it must be a unit vector")
    return v


def read_dataset(folder: str | Path, dataset_type: type):
    """Read and validate a dataset folder (README, "Dataset format"); return it as a
    ``dataset_type`` (harness.data.dataset.Dataset, which passes itself: the schema does not
    import the data model it fills)."""
    folder = Path(folder)
    if not folder.is_dir():
        raise DatasetError(f"{folder}: not a dataset folder (no such folder)")
    sidecar = folder / SIDECAR
    if not sidecar.is_file():
        raise DatasetError(f"{folder}: not a dataset folder ({SIDECAR} is missing)")
    meta = read_sidecar(sidecar)
    if meta.get("name") is None:
        meta["name"] = folder.name
    counts = meta.pop("counts", {})  # properties of the files, not of the dataset
    meta.pop("format_version", None)

    pt = _read(folder, "particles", counts)
    pid, centre, radius, volume, stress = _particle_columns(pt)
    wall_name, wall_normal, wall_point = _wall_columns(_read(folder, "walls", counts, required=False))
    ct = _read(folder, "contacts", counts)
    if not len(ct.frame):
        raise DatasetError(f"{ct.path}: no contacts (the table has no rows); nothing to infer")
    p_id, q_id, p, q, w = _contact_bodies(folder, ct, pt, pid, wall_name)
    normal, point, virtual, measured = _contact_geometry(ct, (p_id, q_id, p, q, w), centre, radius,
                                                         (wall_name, wall_normal, wall_point))
    mu, force = _friction_and_forces(ct, p, radius, virtual)
    stress = _stresses(pt, ct, stress, force, centre, volume, p, q, point)
    # ---- conventions
    error, warning = stress_sign_problem(stress)
    if error:
        raise DatasetError(f"{pt.path}: {error}")
    if warning:
        log.warning("%s: %s", pt.path, warning)
    if force is not None:
        message = force_sign_problem(force[measured], normal[measured])
        if message:
            raise DatasetError(f"{ct.path}: {message}")
    return dataset_type(
        particle_id=pid, centre_m=centre, radius_m=radius, volume_m3=volume, stress_pa=stress,
        contact_p=p, contact_q=q, contact_wall=w, contact_point_m=point, contact_normal=normal,
        contact_friction=mu, force_n=force, contact_virtual=virtual, wall_name=wall_name,
        wall_normal=wall_normal, wall_point_m=wall_point, meta=meta,
    )


def _particle_columns(pt: Table) -> tuple[np.ndarray, ...]:
    """(ids, centres m, radii m, volumes m3, stresses Pa or None: derived from the forces)."""
    if not len(pt.frame):
        raise DatasetError(f"{pt.path}: no particles (the table has no rows)")
    pid = _integers(pt, "id")
    pt.ids = pid
    pt.fail(pid < 0, lambda r: f"column 'id': {pid[r]} is negative (-1 stands for a wall in contacts)")
    pt.unique(pt.ids, "particle id")
    centre = np.column_stack([pt.numbers(c) for c in "xyz"])
    radius, volume = pt.numbers("radius"), pt.numbers("volume")
    pt.fail(radius <= 0, lambda r: f"column 'radius': {show(radius[r])} m; a radius must be > 0")
    pt.fail(volume <= 0, lambda r: f"column 'volume': {show(volume[r])} m³; a volume must be > 0")
    stress = (np.column_stack([pt.numbers(c, allow_blank=True) for c in STRESS_COLUMNS])
              if _has(pt, STRESS_COLUMNS) else None)  # None: derived from the forces below
    return pid, centre, radius, volume, stress


def _wall_columns(wt: Table | None) -> tuple[tuple[str, ...], np.ndarray, np.ndarray]:
    """(names, unit normals, points m) of the walls table (none: no walls)."""
    wall_name: tuple[str, ...] = ()
    wall_normal, wall_point = np.zeros((0, 3)), np.zeros((0, 3))
    if wt is not None and len(wt.frame):
        names = wt.text("name")
        wt.ids = names
        wt.fail(names == "", "column 'name': blank wall name")
        wt.unique(names, "wall name")
        wall_name = tuple(names)
        wall_normal = _unit_vectors(wt, ("nx", "ny", "nz"), "wall normal")
        wall_point = np.column_stack([wt.numbers(c) for c in "xyz"])
    return wall_name, wall_normal, wall_point


def _contact_bodies(folder: Path, ct: Table, pt: Table, pid: np.ndarray,
                    wall_name: tuple[str, ...]) -> tuple[np.ndarray, ...]:
    """(p ids, q ids, p rows, q rows or WALL, wall rows or WALL) of the contacts, checked,
    duplicates included."""
    p_id, q_id = _integers(ct, "p"), _integers(ct, "q")
    ct.label = lambda r: f"contact p={p_id[r]}, q={q_id[r]}"
    p, p_bad = positions_in(pid, p_id)
    ct.fail(p_bad, lambda r: f"column 'p': {p_id[r]} is not a particle id of {pt.name}")
    is_wall = q_id == WALL
    ct.fail(q_id < WALL, lambda r: f"column 'q': {q_id[r]} is neither a particle id nor -1 (a wall)")
    qpos, q_bad = positions_in(pid, q_id)
    ct.fail(q_bad & ~is_wall, lambda r: f"column 'q': {q_id[r]} is not a particle id of {pt.name} (nor -1, a wall)")
    ct.fail(~is_wall & (p_id == q_id), lambda r: f"columns 'p', 'q': a contact of particle {p_id[r]} with itself")
    q = np.where(is_wall, WALL, qpos)
    if is_wall.any() and not wall_name:
        raise DatasetError(f"{folder}: walls.parquet is missing (or empty), but {ct.name} has "
                           f"{int(is_wall.sum())} wall contacts (q = -1)")
    wall_txt = ct.text("wall")
    found, unknown = positions_in(np.array(wall_name, dtype=object), wall_txt)
    w_index = np.where(unknown, -1, found)
    known_walls = ", ".join(wall_name) if wall_name else "none: no walls table"

    def unknown_wall(r: int) -> str:
        name = wall_txt[r]
        if name == "":
            return "column 'wall' is empty, but q = -1 marks a wall contact"
        return f"column 'wall': {name!r} is not a wall{did_you_mean(name, wall_name)} (walls: {known_walls})"

    ct.fail(is_wall & (w_index < 0), unknown_wall)
    ct.fail(~is_wall & (wall_txt != ""),
            lambda r: f"column 'wall': {wall_txt[r]!r} given for a particle pair (q = {q_id[r]}); leave it empty")
    w = np.where(is_wall, w_index, WALL).astype(np.int64)
    dup, earlier = first_duplicates(pair_keys(p, q, is_wall, w))
    ct.fail(dup, lambda r: f"a second contact between the same bodies (first at {ct.place(int(earlier[r]))})")
    return p_id, q_id, p, q, w


def _contact_geometry(ct: Table, bodies: tuple[np.ndarray, ...], centre: np.ndarray, radius: np.ndarray,
                      walls: tuple) -> tuple[np.ndarray, np.ndarray, np.ndarray | None, np.ndarray]:
    """(normals, points m, virtual flags or None, measured mask) of the contacts (``bodies``:
    _contact_bodies'; ``walls``: _wall_columns'): read, else derived, and checked (normals
    into p, particles in front of walls, points near both surfaces)."""
    p_id, q_id, p, q, w = bodies
    wall_name, wall_normal, wall_point = walls
    is_wall = q == WALL
    qq = np.where(is_wall, 0, q)
    if _has(ct, ("nx", "ny", "nz")):
        normal = _unit_vectors(ct, ("nx", "ny", "nz"), "normal")
    else:
        with np.errstate(all="ignore"):
            normal = contact_normals(centre, p, qq, is_wall, w, wall_normal)
        ct.fail(~(np.abs(np.linalg.norm(normal, axis=1) - 1) <= UNIT_TOLERANCE),
                "no normal (nx, ny, nz) in the file, and the centres of p and q give none (they coincide)")
    if _has(ct, "xyz"):
        point = np.column_stack([ct.numbers(c) for c in "xyz"])
    else:
        with np.errstate(all="ignore"):
            point = contact_points(centre, radius, p, qq, is_wall, w, normal, wall_point, wall_normal)
        ct.fail(~np.isfinite(point).all(axis=1), "no contact point (x, y, z) in the file, and the one derived "
                                                 "from the centres and radii is not a finite number")
    towards = np.where(is_wall[:, None], centre[p] - point, centre[p] - centre[qq])
    backwards = np.einsum("ij,ij->i", normal, towards) <= 0
    ct.fail(backwards & ~is_wall, "normal (nx, ny, nz) does not point into p (from q towards p)")
    ct.fail(backwards & is_wall, "normal (nx, ny, nz) does not point into p (away from the wall)")
    if is_wall.any():
        side = np.einsum("ij,ij->i", centre[p] - wall_point[w.clip(0)], wall_normal[w.clip(0)]) <= 0
        ct.fail(side & is_wall, lambda r: f"particle {p_id[r]} is behind wall {wall_name[w[r]]!r}; a wall's "
                                          "normal must point into the packing")
    virtual = _booleans(ct, "virtual") if "virtual" in ct.frame else None
    gap_p, gap_q = surface_gaps(point, centre, radius, p, q, is_wall, w, wall_point, wall_normal)
    rule = f"(tolerance {POINT_TOLERANCE:g} radii)"
    measured = ~virtual if virtual is not None else np.ones(len(p), bool)  # a virtual contact's point is a guess
    gap_p, gap_q = np.where(measured, gap_p, 0.0), np.where(measured, gap_q, 0.0)
    ct.fail(gap_p > POINT_TOLERANCE, lambda r: f"contact point (x, y, z) is {gap_p[r]:.3g} radii from the surface "
                                               f"of particle p = {p_id[r]} {rule}")
    ct.fail(gap_q > POINT_TOLERANCE, lambda r: (
        f"contact point (x, y, z) is {gap_q[r]:.3g} radii of p from the plane of wall {wall_name[w[r]]!r}"
        if is_wall[r] else f"contact point (x, y, z) is {gap_q[r]:.3g} radii from the surface of particle "
                           f"q = {q_id[r]}") + f" {rule}")
    return normal, point, virtual, measured


def _friction_and_forces(ct: Table, p: np.ndarray, radius: np.ndarray,
                         virtual: np.ndarray | None) -> tuple[np.ndarray, np.ndarray | None]:
    """(friction coefficients, forces N or None: no ground truth), checked."""
    mu = ct.numbers("mu")
    ct.fail(mu < 0, lambda r: f"column 'mu': {show(mu[r])}; a friction coefficient must be in [0, inf)")
    force_cols = [c for c in ("fx", "fy", "fz") if c in ct.frame]
    force = None
    if force_cols:
        if len(force_cols) < 3:
            raise DatasetError(f"{ct.path}: give all of fx, fy, fz or none of them (found {', '.join(force_cols)})")
        force = np.column_stack([ct.numbers(c) for c in force_cols])
        size = np.abs(force).max(axis=1)  # the largest component: no overflow in squaring 1e300
        limit = MAX_STRESS_PA * np.pi * radius[p] ** 2
        ct.fail(~(size <= limit), lambda r: f"columns 'fx', 'fy', 'fz': |f_i| = {size[r]:.3g} N, more than "
                                            f"{MAX_STRESS_PA:g} Pa on the cross-section of p ({limit[r]:.3g} N): "
                                            "a unit or overflow error?")
        if not size.any():
            raise DatasetError(f"{ct.path}: every contact force (fx, fy, fz) is 0: a ground-truth dataset needs "
                               "the forces (leave the columns out for a dataset without ground truth)")
        if virtual is not None:
            ct.fail(virtual & (size > 0), lambda r: f"column 'virtual' is true, but the contact carries a force "
                                                    f"(|f_i| = {size[r]:.3g} N); a virtual contact has a true force "
                                                    "of 0")
    return mu, force


def _stresses(pt: Table, ct: Table, stress: np.ndarray | None, force: np.ndarray | None, centre: np.ndarray,
              volume: np.ndarray, p: np.ndarray, q: np.ndarray, point: np.ndarray) -> np.ndarray:
    """The stresses as read, else derived from the forces; bounded in magnitude."""
    if stress is None:
        if force is None:
            raise DatasetError(f"{pt.path}: no stresses ({', '.join(STRESS_COLUMNS)}), and no forces (fx, fy, fz) "
                               f"in {ct.name} to derive them from")
        with np.errstate(all="ignore"):
            stress = contact_stresses(centre, volume, p, q, point, force)
        pt.fail(~np.isfinite(stress).all(axis=1), "no stresses (s11 ... s12) in the file, and the ones derived "
                                                  "from the contact forces are not finite numbers")

    big = np.abs(np.nan_to_num(stress)).max(axis=1) > MAX_STRESS_PA
    pt.fail(big, lambda r: f"stress {show(float(np.nanmax(np.abs(stress[r]))))} Pa: more than {MAX_STRESS_PA:g} Pa "
                           "in magnitude (a unit or overflow error?)")
    return stress
