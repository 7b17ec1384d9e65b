"""Read and validate a measured-data folder into a Dataset (SI units, no forces).

Layered as in ASE's readers: find the table files -> read each into a frame of text or
numbers -> check and convert columns by their header name -> assemble the Dataset ->
check the geometry (bodies, duplicates, contact points, normals) -> warn about the
topology (particles without contacts, separate clusters). Every error names the file,
the row (line of a CSV file) and the id; warnings are returned and logged.
"""

from __future__ import annotations

import logging
from dataclasses import dataclass, field
from pathlib import Path

from typing import TYPE_CHECKING

import numpy as np

from ..data.conventions import WALL
from ..data.dataset import STRESS_COLUMNS, Dataset
from .config import CONFIG_NAME, MeasuredConfig, load_config
from ..data.sign_convention import stress_sign_problem
from ..data.table_checks import FORMATS, Columns, Table, did_you_mean, read_frame, show, surface_gaps
from ..data.table_checks import find_table as _find_table
from .errors import MeasuredDataError
from .unit_checks import contact_scale_mismatch, radius_volume_mismatch
from ..registry import READERS

if TYPE_CHECKING:  # pandas is imported by the functions that use it: reading any dataset loads
    import pandas as pd  # this module (a registered reader), and pandas takes ~0.3 s to import

log = logging.getLogger(__name__)

TABLE_COLUMNS = {
    "particles": (["id", "x", "y", "z", *STRESS_COLUMNS], ["radius", "volume"]),
    "contacts": (["id", "body1", "body2", "x", "y", "z"], ["nx", "ny", "nz", "mu"]),
    "walls": (["name", "nx", "ny", "nz", "x", "y", "z"], []),
}


@dataclass(frozen=True)
class MeasuredData:
    """A validated measured dataset: the Dataset (SI, ``force_n`` None), its constants,
    the contact ids of the contacts table (row order = Dataset contact order), the
    folder and the warnings raised while reading it."""

    dataset: Dataset
    config: MeasuredConfig
    contact_ids: np.ndarray
    folder: Path
    warnings: tuple[str, ...] = ()
    sources: dict[str, str] = field(default_factory=dict)

    @property
    def n_missing_stresses(self) -> int:
        return int(np.isnan(self.dataset.stress_pa).any(axis=1).sum())


def _table(path: Path, frame: Columns) -> Table:
    table = Table(path, frame, MeasuredDataError)
    table.blank_rule = " (only the stress columns s11 ... s12 may be blank, for a missing stress)"
    return table


def find_table(folder: Path, name: str, required: bool = True) -> Path | None:
    """folder/<name>.csv or folder/<name>.parquet (exactly one of them)."""
    return _find_table(folder, name, MeasuredDataError, required=required)


def read_table(path: Path, kind: str) -> Table:
    """Read one table and check its columns (missing ones named, with the close name)."""
    frame = read_frame(path, MeasuredDataError)
    required, optional = TABLE_COLUMNS[kind]
    known = required + optional
    unknown = [c for c in frame.columns if c not in known]
    for col in required:
        if col not in frame.columns:
            hint = did_you_mean(col, unknown)
            raise MeasuredDataError(f"{path}: missing column {col!r}{hint}; the {kind} table needs "
                                    f"{', '.join(required)}" + (f" (optional: {', '.join(optional)})" if optional else ""))
    if kind == "particles" and not {"radius", "volume"} & set(frame.columns):
        hint = did_you_mean("radius", unknown) or did_you_mean("volume", unknown)
        raise MeasuredDataError(f"{path}: needs a 'radius' or a 'volume' column{hint}")
    if kind == "contacts":
        normal = [c for c in ("nx", "ny", "nz") if c in frame.columns]
        if normal and len(normal) < 3:
            raise MeasuredDataError(f"{path}: give all of nx, ny, nz or none of them (found {', '.join(normal)})")
    for col in unknown:
        hint = did_you_mean(col, [c for c in known if c not in frame.columns])
        if hint:  # a probable misspelling of an optional column is an error, not a silent skip
            raise MeasuredDataError(f"{path}: unknown column {col!r}{hint}")
        log.info("%s: column %r is not used", path, col)
    return _table(path, frame)


def read_measured(folder: str | Path) -> MeasuredData:
    """Read, check and convert a measured-data folder (docs/measured_data.md)."""
    folder = Path(folder)
    if not folder.is_dir():
        raise MeasuredDataError(f"{folder}: not a folder")
    cfg = load_config(folder / CONFIG_NAME)
    cfg.inference_settings()  # unknown [inference] keys fail now, not after reading the tables
    warnings: list[str] = []
    pa = _particles(folder, cfg, warnings)
    wa = _walls(folder, cfg, pa.index_of)
    ct = read_table(find_table(folder, "contacts"), "contacts")
    import pandas as pd

    cid = pd.Series(ct.text("id"))
    if not len(cid):
        raise MeasuredDataError(f"{ct.path}: no contacts (the table has only its header)")
    ct.ids = cid
    ct.fail((cid == "").to_numpy(), "blank contact id")
    ct.unique(cid, "contact id")
    p, q, w, swapped = _contact_bodies(ct, pa, wa)
    is_wall = q == WALL
    point = np.column_stack([ct.numbers(c) for c in ("x", "y", "z")]) * cfg.length_unit_m
    _check_duplicates(ct, pa, wa, p, q, w, cid)
    if is_wall.any() and not len(wa.name):
        raise MeasuredDataError(f"{folder}: contacts with walls need a walls table (walls.csv or walls.parquet)")
    _check_contact_points(ct, cfg, pa, wa, p, q, w, point)
    normal = _normals(ct, pa, wa, p, q, w, swapped, point)
    mu = _friction(ct, cfg, is_wall)
    ds = Dataset(
        particle_id=pa.pid, centre_m=pa.centre, radius_m=pa.radius, volume_m3=pa.volume, stress_pa=pa.stress,
        contact_p=p, contact_q=q, contact_wall=w, contact_point_m=point, contact_normal=normal,
        contact_friction=mu, force_n=None, wall_name=wa.name, wall_normal=wa.normal,
        wall_point_m=wa.point, meta=_meta(cfg, folder),
    )
    warnings += topology_warnings(ds, pa.table)
    for text in warnings:
        log.info("%s", text)
    sources = {"particles": str(pa.table.path), "contacts": str(ct.path), "config": cfg.path}
    if wa.path is not None:
        sources["walls"] = str(wa.path)
    return MeasuredData(ds, cfg, cid.to_numpy(str), folder, tuple(warnings), sources)


@dataclass(frozen=True)
class _Particles:
    """The particles table read and converted (SI), and each id's row (``index_of``: id text -> row)."""

    table: Table
    pid: np.ndarray
    centre: np.ndarray
    radius: np.ndarray
    volume: np.ndarray
    stress: np.ndarray
    index_of: pd.Series


@dataclass(frozen=True)
class _Walls:
    """The walls table (none: no walls) read and converted; ``index``: wall name -> row."""

    path: Path | None
    name: tuple[str, ...]
    normal: np.ndarray
    point: np.ndarray
    index: pd.Series


def _particles(folder: Path, cfg: MeasuredConfig, warnings: list[str]) -> _Particles:
    import pandas as pd

    L, S = cfg.length_unit_m, cfg.stress_unit_pa
    pt = read_table(find_table(folder, "particles"), "particles")
    pid = pt.numbers("id")
    pt.fail(pid != np.round(pid), lambda r: f"particle id {show(pid[r])} is not an integer")
    if not len(pid):
        raise MeasuredDataError(f"{pt.path}: no particles (the table has only its header)")
    pid = pid.astype(np.int64)
    pt.ids = pd.Series(pid)
    pt.unique(pt.ids, "particle id")
    centre = np.column_stack([pt.numbers(c) for c in ("x", "y", "z")]) * L
    radius = pt.numbers("radius") * L if "radius" in pt.frame else None
    volume = pt.numbers("volume") * L**3 if "volume" in pt.frame else None
    for arr, col in ((radius, "radius"), (volume, "volume")):
        if arr is not None:
            pt.fail(arr <= 0, lambda r, col=col: f"{col} must be > 0")
    if radius is not None and volume is not None:
        _radius_volume_check(pt, radius, volume, cfg, warnings)
    if radius is None:
        radius = np.cbrt(3 * volume / (4 * np.pi))
    if volume is None:
        volume = 4.0 / 3.0 * np.pi * radius**3
    stress = np.column_stack([pt.numbers(c, allow_blank=True) for c in STRESS_COLUMNS]) * S
    n_blank = np.isnan(stress).sum(axis=1)
    partial = (n_blank > 0) & (n_blank < 6)
    if partial.any():
        r = int(np.flatnonzero(partial)[0])
        warnings.append(f"{pt.where(r)}: {n_blank[r]} of the 6 stress components are blank; the whole stress "
                        f"of this particle is treated as missing ({int(partial.sum())} such particle(s))")
        stress[partial] = np.nan
    if np.isnan(stress).any(axis=1).all():
        raise MeasuredDataError(f"{pt.path}: every particle's stress is blank; the inference needs stresses")
    sign_error, sign_warning = stress_sign_problem(stress, cfg.stress_noise_sd_pa[0])
    if sign_error:
        raise MeasuredDataError(f"{pt.path}: {sign_error}")
    if sign_warning:
        warnings.append(f"{pt.path}: {sign_warning}")
    index_of = pd.Series(np.arange(len(pid)), index=pid.astype(str))
    return _Particles(pt, pid, centre, radius, volume, stress, index_of)


def _walls(folder: Path, cfg: MeasuredConfig, index_of: pd.Series) -> _Walls:
    import pandas as pd

    L = cfg.length_unit_m
    wall_path = find_table(folder, "walls", required=False)
    wall_name: tuple[str, ...] = ()
    wall_normal, wall_point = np.zeros((0, 3)), np.zeros((0, 3))
    if wall_path is not None:
        wt = read_table(wall_path, "walls")
        names = pd.Series(wt.text("name"))
        wt.ids = names
        wt.fail((names == "").to_numpy(), "blank wall name")
        wt.unique(names, "wall name")
        clash = names.isin(index_of.index).to_numpy()
        wt.fail(clash, lambda r: f"wall name {names.iloc[r]!r} is also a particle id; rename the wall")
        wall_name = tuple(names)
        wall_normal = np.column_stack([wt.numbers(c) for c in ("nx", "ny", "nz")])
        length = np.linalg.norm(wall_normal, axis=1)
        wt.fail(length < 1e-9, "zero-length wall normal")
        wall_normal = wall_normal / length[:, None]
        wall_point = np.column_stack([wt.numbers(c) for c in ("x", "y", "z")]) * L
    wall_of = pd.Series(np.arange(len(wall_name)), index=list(wall_name), dtype=np.int64)
    return _Walls(wall_path, wall_name, wall_normal, wall_point, wall_of)


def _contact_bodies(ct: Table, pa: _Particles, wa: _Walls) -> tuple[np.ndarray, ...]:
    """(p, q, wall, swapped) per contact: p the particle, q the other particle or WALL, the
    wall's row (WALL when none), and whether body1 was the wall."""
    import pandas as pd

    index_of, wall_of, wall_name, pid = pa.index_of, wa.index, wa.name, pa.pid
    body_index, body_wall = [], []
    for col in ("body1", "body2"):
        txt = pd.Series(ct.text(col))
        part = txt.map(index_of).to_numpy(float, copy=True)
        wall = txt.map(wall_of).to_numpy(float, copy=True)
        # "12.0" written by a spreadsheet is particle 12
        retry = np.isnan(part) & np.isnan(wall)
        if retry.any():
            alt = pd.to_numeric(txt[retry], errors="coerce")
            alt = alt.where(alt == alt.round()).map(lambda v: "" if np.isnan(v) else str(int(v)))
            part[retry] = alt.map(index_of).to_numpy(float)
        unknown = np.isnan(part) & np.isnan(wall)

        def message(r, col=col, txt=txt):
            value = txt.iloc[r]
            if value == "":
                return f"{col} is blank"
            hint = did_you_mean(value, wall_name) if wall_name else ""
            walls = (f"wall names: {', '.join(wall_name)}" if wall_name
                     else "no walls table, so no wall names")
            return f"{col} = {value!r} is neither a particle id nor a wall name{hint} ({walls})"

        ct.fail(unknown, message)
        body_index.append(np.where(np.isnan(part), -1, part).astype(np.int64))
        body_wall.append(np.where(np.isnan(wall), -1, wall).astype(np.int64))
    (p1, p2), (w1, w2) = body_index, body_wall
    ct.fail((p1 < 0) & (p2 < 0), "both bodies are walls; a contact needs at least one particle")
    ct.fail((p1 >= 0) & (p1 == p2), lambda r: f"body1 and body2 are the same particle {pid[p1[r]]}")
    swapped = p1 < 0  # body1 is the wall: p(a) must be the particle
    p = np.where(swapped, p2, p1)
    q = np.where(swapped, WALL, p2)
    w = np.where(swapped, w1, np.where(p2 < 0, w2, WALL))
    return p, q, w, swapped


def _check_duplicates(ct: Table, pa: _Particles, wa: _Walls, p: np.ndarray, q: np.ndarray, w: np.ndarray,
                      cid: pd.Series) -> None:
    """The same particle pair twice, or the same particle against the same wall twice."""
    import pandas as pd

    pid, wall_name, is_wall = pa.pid, wa.name, q == WALL
    lo = np.where(is_wall, p, np.minimum(p, q))
    hi = np.where(is_wall, -1 - w, np.maximum(p, q))
    key = pd.Series(list(zip(lo.tolist(), hi.tolist())))
    dup = key.duplicated().to_numpy()
    if dup.any():
        r = int(np.flatnonzero(dup)[0])
        target = key.iloc[r]
        first = int(np.flatnonzero(key.map(lambda k: k == target).to_numpy(bool))[0])
        bodies = (f"particle {pid[p[r]]} and wall {wall_name[w[r]]!r}" if is_wall[r]
                  else f"particles {pid[p[r]]} and {pid[q[r]]}")
        ct.fail(dup, f"duplicate contact between {bodies} (already contact id {cid.iloc[first]!r})")


def _check_contact_points(ct: Table, cfg: MeasuredConfig, pa: _Particles, wa: _Walls, p: np.ndarray,
                          q: np.ndarray, w: np.ndarray, point: np.ndarray) -> None:
    """Every contact point near both bodies' surfaces (within [validation] contact_point_tolerance radii)."""
    pid, centre, radius, wall_name, is_wall, L = pa.pid, pa.centre, pa.radius, wa.name, q == WALL, cfg.length_unit_m
    tol = cfg.contact_point_tolerance
    gap_p, gap_q = surface_gaps(point, centre, radius, p, q, is_wall, w, wa.point, wa.normal)
    far_p, far_q = gap_p > tol, gap_q > tol
    if unit_error := contact_scale_mismatch(centre, radius, p, q, is_wall, far_p | far_q, cfg.length_unit, L):
        raise MeasuredDataError(f"{ct.path}: {unit_error}")
    ct.fail(far_p, lambda r: f"contact point is {gap_p[r]:.3g} radii from the surface of particle {pid[p[r]]} "
                             f"(tolerance {tol:g}; [validation] contact_point_tolerance)")
    ct.fail(far_q, lambda r: (f"contact point is {gap_q[r]:.3g} radii (of particle {pid[p[r]]}) from the plane of "
                              f"wall {wall_name[w[r]]!r}" if is_wall[r] else
                              f"contact point is {gap_q[r]:.3g} radii from the surface of particle {pid[q[r]]}")
                             + f" (tolerance {tol:g}; [validation] contact_point_tolerance)")


def _normals(ct: Table, pa: _Particles, wa: _Walls, p: np.ndarray, q: np.ndarray, w: np.ndarray,
             swapped: np.ndarray, point: np.ndarray) -> np.ndarray:
    """Unit normals into p(a): as given (nx, ny, nz), else from the centres or the wall; checked."""
    pid, centre, wall_name, wall_normal, wall_point = pa.pid, pa.centre, wa.name, wa.normal, wa.point
    is_wall = q == WALL
    qq = np.where(is_wall, 0, q)  # a particle index for every row (walls masked below)
    if "nx" in ct.frame:
        normal = np.column_stack([ct.numbers(c) for c in ("nx", "ny", "nz")])
        length = np.linalg.norm(normal, axis=1)
        ct.fail(length < 1e-9, "zero-length normal (nx, ny, nz)")
        normal = normal / length[:, None]
        normal[swapped] *= -1  # given into body1 = the wall; we store it into the particle
    else:
        d = centre[p] - centre[qq]
        normal = d / np.linalg.norm(d, axis=1, keepdims=True).clip(1e-300)
        if is_wall.any():
            normal[is_wall] = wall_normal[w[is_wall]]
        ct.fail(~is_wall & (np.linalg.norm(centre[p] - centre[qq], axis=1) == 0),
                "the two particles have the same centre, so the normal is undefined")
    towards = np.where(is_wall[:, None], centre[p] - point, centre[p] - centre[qq])
    backwards = np.einsum("ij,ij->i", normal, towards) < 0
    ct.fail(backwards & ~is_wall & ~swapped, "the normal points into body2; it must point into body1")
    ct.fail(backwards & ~is_wall & swapped, "the normal points into body1 (a wall); it must point into body2")
    ct.fail(backwards & is_wall, lambda r: f"the normal points away from particle {pid[p[r]]}, "
                                           "into the wall; it must point into the particle")
    if is_wall.any():
        side = np.einsum("ij,ij->i", centre[p] - wall_point[w.clip(0)], wall_normal[w.clip(0)]) <= 0
        ct.fail(side & is_wall, lambda r: f"particle {pid[p[r]]} is behind wall {wall_name[w[r]]!r}; "
                                          "a wall's normal must point into the packing")
    return normal


def _friction(ct: Table, cfg: MeasuredConfig, is_wall: np.ndarray) -> np.ndarray:
    """The friction coefficient of every contact: the mu column, else the [material] constants."""
    if "mu" in ct.frame:
        mu = ct.numbers("mu")
        ct.fail(mu < 0, "friction coefficient mu must be >= 0")
    else:
        if is_wall.any() and cfg.friction_pw is None:
            raise MeasuredDataError(f"{cfg.path}: [material] friction_particle_wall is required: "
                                    f"{ct.path} has {int(is_wall.sum())} wall contacts (or give a mu column)")
        mu = np.where(is_wall, cfg.friction_pw if cfg.friction_pw is not None else 0.0, cfg.friction_pp)
    return mu


def _meta(cfg: MeasuredConfig, folder: Path) -> dict:
    materials = {"youngs_modulus_pa": cfg.youngs_modulus_pa, "friction_pp": cfg.friction_pp}
    if cfg.friction_pw is not None:
        materials["friction_pw"] = cfg.friction_pw
    if cfg.poisson_ratio is not None:
        materials["poisson_ratio"] = cfg.poisson_ratio
    meta = {"name": cfg.name or folder.name, "materials": materials,
            "measured": {"folder": str(folder), "length_unit": cfg.length_unit, "stress_unit": cfg.stress_unit,
                         "stress_noise_sd_pa": list(cfg.stress_noise_sd_pa)}}
    return meta


def _radius_volume_check(pt: Table, radius: np.ndarray, volume: np.ndarray, cfg: MeasuredConfig,
                         warnings: list[str]) -> None:
    """A unit mistake between the radius and volume columns is an error; single grains whose
    volume is not near their radius's sphere are a warning."""
    unit_error, off = radius_volume_mismatch(radius, volume, cfg.length_unit, cfg.length_unit_m)
    if unit_error:
        raise MeasuredDataError(f"{pt.path}: {unit_error}")
    if off.any():
        r = int(np.flatnonzero(off)[0])
        ratio = volume[r] / (4.0 / 3.0 * np.pi * radius[r] ** 3)
        warnings.append(f"{pt.where(r)}: volume is {ratio:.3g} times the sphere volume of its radius "
                        f"({int(off.sum())} such particle(s)); the volume enters the stresses, the radius "
                        "kappa and the contact-point check")


def topology_warnings(ds: Dataset, pt: Table | None = None) -> list[str]:
    """Particles without any contact, and particle clusters not connected to the largest one."""
    from scipy.sparse import coo_matrix
    from scipy.sparse.csgraph import connected_components

    out = []
    n = ds.n_particles
    count = np.bincount(ds.contact_p, minlength=n) + np.bincount(ds.contact_q[ds.contact_q >= 0], minlength=n)
    lonely = np.flatnonzero(count == 0)
    if len(lonely):
        ids = ", ".join(str(i) for i in ds.particle_id[lonely[:8]]) + (" ..." if len(lonely) > 8 else "")
        out.append(f"{len(lonely)} particle(s) have no contact (ids {ids}); they take no part in the "
                   "inference and their recovered stress is zero")
    pair = ds.contact_q >= 0
    graph = coo_matrix((np.ones(int(pair.sum())), (ds.contact_p[pair], ds.contact_q[pair])), shape=(n, n))
    n_comp, label = connected_components(graph, directed=False)
    sizes = np.bincount(label[count > 0], minlength=n_comp)
    clusters = np.flatnonzero(sizes > 0)
    if len(clusters) > 1:
        order = clusters[np.argsort(-sizes[clusters])]
        small = order[1:]
        example = ds.particle_id[np.flatnonzero(label == small[0])[:5]]
        out.append(f"the particle contacts form {len(clusters)} separate clusters (sizes "
                   f"{', '.join(str(sizes[c]) for c in order[:6])}{' ...' if len(order) > 6 else ''}); "
                   f"forces in the small ones (e.g. particles {', '.join(map(str, example))}) are held only "
                   "by walls or are unconstrained by their neighbours")
    return out


def _is_measured_folder(path: Path) -> bool:
    return (Path(path) / CONFIG_NAME).is_file()


@READERS.register("measured", detect=_is_measured_folder,
                  description="measured-data folder (measured.toml + particles/contacts tables), no true forces")
def read_measured_dataset(path: str | Path) -> Dataset:
    return read_measured(path).dataset
