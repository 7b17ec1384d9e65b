"""The ground-truth (or measured) dataset: particles, contacts, walls, provenance.

On disk a dataset is a folder of three Parquet tables and a JSON sidecar
(documented in README.md, readable with pandas alone):
particles.parquet, contacts.parquet, walls.parquet, dataset.json.
"""

from __future__ import annotations

import dataclasses
import json
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd

from .conventions import VOIGT, WALL
from .errors import UserError

STRESS_COLUMNS = [f"s{c}" for c in VOIGT]
FORMAT_VERSION = 1


class DatasetError(UserError, ValueError):
    """A dataset on disk is missing, malformed or inconsistent."""


@dataclass(frozen=True)
class Dataset:
    """A static packing in SI units.

    Particles (N_p): ``particle_id``, ``centre_m`` (N_p, 3), ``radius_m``, ``volume_m3``,
    ``stress_pa`` (N_p, 6) Voigt (11, 22, 33, 23, 13, 12), NaN where missing.
    Contacts (N_c): ``contact_p`` / ``contact_q`` are particle *indices* (q = -1 for a
    wall contact, then ``contact_wall`` indexes ``wall_name``), ``contact_point_m``,
    ``contact_normal`` (unit, into p), ``contact_friction`` (mu used in the
    constraints), ``force_n`` (N_c, 3) the force on p, or None when unknown,
    ``contact_virtual`` (N_c,) bool, True for over-detected contacts (true force 0).
    Walls (N_w): ``wall_name``, ``wall_normal`` (unit, into the packing), ``wall_point_m``.
    ``meta``: materials, loading, provenance and equilibrium figures (JSON-able).
    """

    particle_id: np.ndarray
    centre_m: np.ndarray
    radius_m: np.ndarray
    volume_m3: np.ndarray
    stress_pa: np.ndarray
    contact_p: np.ndarray
    contact_q: np.ndarray
    contact_wall: np.ndarray
    contact_point_m: np.ndarray
    contact_normal: np.ndarray
    contact_friction: np.ndarray
    force_n: np.ndarray | None
    #: True for contacts that exist only in the measurement (over-detection); None = none
    contact_virtual: np.ndarray | None = None
    wall_name: tuple[str, ...] = ()
    wall_normal: np.ndarray = field(default_factory=lambda: np.zeros((0, 3)))
    wall_point_m: np.ndarray = field(default_factory=lambda: np.zeros((0, 3)))
    meta: dict[str, Any] = field(default_factory=dict)

    @property
    def n_particles(self) -> int:
        return len(self.particle_id)

    @property
    def n_contacts(self) -> int:
        return len(self.contact_p)

    @property
    def is_wall_contact(self) -> np.ndarray:
        return self.contact_q == WALL

    @property
    def virtual_mask(self) -> np.ndarray:
        """(N_c,) True for virtual (over-detected) contacts."""
        if self.contact_virtual is None:
            return np.zeros(self.n_contacts, bool)
        return self.contact_virtual

    @property
    def youngs_modulus_pa(self) -> float:
        return float(self.meta["materials"]["youngs_modulus_pa"])

    def replace(self, **changes: Any) -> "Dataset":
        """A copy with some fields changed (the dataset itself is never mutated)."""
        return dataclasses.replace(self, **changes)

    def select_contacts(self, keep: np.ndarray) -> "Dataset":
        """A copy with only the contacts selected by a boolean mask or index array."""
        return self.replace(
            contact_p=self.contact_p[keep],
            contact_q=self.contact_q[keep],
            contact_wall=self.contact_wall[keep],
            contact_point_m=self.contact_point_m[keep],
            contact_normal=self.contact_normal[keep],
            contact_friction=self.contact_friction[keep],
            force_n=None if self.force_n is None else self.force_n[keep],
            contact_virtual=None if self.contact_virtual is None else self.contact_virtual[keep],
        )

    # ---- on-disk format -------------------------------------------------------------

    def save(self, folder: str | Path) -> Path:
        """Write the dataset to ``folder`` (created) and return it."""
        folder = Path(folder)
        folder.mkdir(parents=True, exist_ok=True)
        particles = pd.DataFrame(
            {"id": self.particle_id, "x": self.centre_m[:, 0], "y": self.centre_m[:, 1],
             "z": self.centre_m[:, 2], "radius": self.radius_m, "volume": self.volume_m3}
        )
        for k, name in enumerate(STRESS_COLUMNS):
            particles[name] = self.stress_pa[:, k]
        wall = self.is_wall_contact
        names = np.array(self.wall_name + ("",), dtype=object)
        contacts = pd.DataFrame(
            {
                "p": self.particle_id[self.contact_p],
                "q": np.where(wall, -1, self.particle_id[np.where(wall, 0, self.contact_q)]),
                "wall": names[np.where(wall, self.contact_wall, -1)],
                "x": self.contact_point_m[:, 0], "y": self.contact_point_m[:, 1],
                "z": self.contact_point_m[:, 2],
                "nx": self.contact_normal[:, 0], "ny": self.contact_normal[:, 1],
                "nz": self.contact_normal[:, 2], "mu": self.contact_friction,
            }
        )
        if self.force_n is not None:
            contacts["fx"], contacts["fy"], contacts["fz"] = self.force_n.T
        if self.contact_virtual is not None:
            contacts["virtual"] = self.contact_virtual
        walls = pd.DataFrame(
            {"name": list(self.wall_name),
             "nx": self.wall_normal[:, 0], "ny": self.wall_normal[:, 1], "nz": self.wall_normal[:, 2],
             "x": self.wall_point_m[:, 0], "y": self.wall_point_m[:, 1], "z": self.wall_point_m[:, 2]}
        )
        opts = dict(index=False, compression="zstd")
        particles.to_parquet(folder / "particles.parquet", **opts)
        contacts.to_parquet(folder / "contacts.parquet", **opts)
        walls.to_parquet(folder / "walls.parquet", **opts)
        meta = {"format_version": FORMAT_VERSION, **self.meta}
        (folder / "dataset.json").write_text(json.dumps(meta, indent=2, sort_keys=True) + "\n")
        return folder

    @classmethod
    def load(cls, folder: str | Path) -> "Dataset":
        """Read a dataset folder written by :meth:`save`."""
        folder = Path(folder)
        paths = {k: folder / f"{k}.parquet" for k in ("particles", "contacts", "walls")}
        sidecar = folder / "dataset.json"
        for path in [*paths.values(), sidecar]:
            if not path.is_file():
                raise DatasetError(f"{folder}: not a dataset folder ({path.name} is missing)")
        particles = pd.read_parquet(paths["particles"])
        contacts = pd.read_parquet(paths["contacts"])
        walls = pd.read_parquet(paths["walls"])
        meta = json.loads(sidecar.read_text())
        meta.pop("format_version", None)

        ids = particles["id"].to_numpy(np.int64)
        p = _indices_of(ids, contacts["p"].to_numpy(np.int64), paths["contacts"], "p")
        is_wall = contacts["q"].to_numpy() < 0
        q = np.full(len(contacts), WALL)
        q[~is_wall] = _indices_of(ids, contacts["q"].to_numpy(np.int64)[~is_wall], paths["contacts"], "q",
                                  rows=np.flatnonzero(~is_wall))
        wall_names = tuple(walls["name"].astype(str))
        w = np.full(len(contacts), WALL)
        names = contacts["wall"].to_numpy(str)[is_wall]
        lookup = np.array(wall_names, dtype=str)
        w[is_wall] = _indices_of(lookup, names, paths["contacts"], "wall", rows=np.flatnonzero(is_wall))
        force = contacts[["fx", "fy", "fz"]].to_numpy(float) if "fx" in contacts else None
        return cls(
            particle_id=ids,
            centre_m=particles[["x", "y", "z"]].to_numpy(float),
            radius_m=particles["radius"].to_numpy(float),
            volume_m3=particles["volume"].to_numpy(float),
            stress_pa=particles[STRESS_COLUMNS].to_numpy(float),
            contact_p=p,
            contact_q=q,
            contact_wall=w,
            contact_point_m=contacts[["x", "y", "z"]].to_numpy(float),
            contact_normal=contacts[["nx", "ny", "nz"]].to_numpy(float),
            contact_friction=contacts["mu"].to_numpy(float),
            force_n=force,
            contact_virtual=contacts["virtual"].to_numpy(bool) if "virtual" in contacts else None,
            wall_name=wall_names,
            wall_normal=walls[["nx", "ny", "nz"]].to_numpy(float),
            wall_point_m=walls[["x", "y", "z"]].to_numpy(float),
            meta=meta,
        )


def positions_in(keys: np.ndarray, values: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(positions of ``values`` in ``keys``, mask of the values not in keys), vectorised."""
    order = np.argsort(keys)
    pos = np.clip(np.searchsorted(keys, values, sorter=order), 0, max(len(keys) - 1, 0))
    found = order[pos] if len(keys) else pos
    bad = (keys[found] != values) if len(keys) else np.ones(len(values), bool)
    return found, bad


def _indices_of(keys: np.ndarray, values: np.ndarray, path: Path, column: str,
                rows: np.ndarray | None = None) -> np.ndarray:
    """Positions of ``values`` in ``keys``; a value not in keys is an error naming its row."""
    found, bad = positions_in(keys, values)
    if bad.any():
        k = int(np.flatnonzero(bad)[0])
        row = int(rows[k]) if rows is not None else k
        raise DatasetError(f"{path}: row {row + 1}: contact refers to unknown body {column} = {values[k].item()!r}")
    return found
