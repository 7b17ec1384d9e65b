"""The ground-truth (or measured) dataset: particles, contacts, walls, provenance.

On disk a dataset is a folder of three Parquet tables and a JSON sidecar
(documented in README.md, readable with pandas alone):
particles.parquet, contacts.parquet, walls.parquet, dataset.json. ``save(lean=True)``
(the shipped ground truth) leaves out the columns the reader derives bit for bit
(harness.data.derived_columns).
"""

from __future__ import annotations

import dataclasses
import json
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from ..files import atomic_folder
from .conventions import WALL
from .schema import FORMAT_VERSION, STRESS_COLUMNS, DatasetError, read_dataset
from .derived_columns import derivable
from .parquet_files import write_parquet
from .table_checks import positions_in

#: what a dataset folder may hold (Dataset.save replaces only such folders)
DATASET_FILES = frozenset({"particles.parquet", "contacts.parquet", "walls.parquet", "dataset.json",
                           "particles.csv", "contacts.csv", "walls.csv", "thermo.csv.gz"})

#: the array fields of a Dataset (what bit_differences compares)
ARRAY_FIELDS = ("particle_id", "centre_m", "radius_m", "volume_m3", "stress_pa", "contact_p", "contact_q",
                "contact_wall", "contact_point_m", "contact_normal", "contact_friction", "force_n", "contact_virtual",
                "wall_normal", "wall_point_m")

__all__ = ["ARRAY_FIELDS", "Dataset", "DatasetError", "FORMAT_VERSION", "STRESS_COLUMNS", "bit_differences",
           "positions_in"]


def bit_differences(a: "Dataset", b: "Dataset") -> list[str]:
    """The fields in which two datasets differ: arrays compared as raw bytes with dtype and
    shape (so NaN payloads and -0.0 count), wall names and meta by equality."""
    bad = [k for k in ARRAY_FIELDS if not _same_bits(getattr(a, k), getattr(b, k))]
    return bad + [k for k in ("wall_name", "meta") if getattr(a, k) != getattr(b, k)]


def _same_bits(x: np.ndarray | None, y: np.ndarray | None) -> bool:
    if x is None or y is None:
        return x is None and y is None
    return x.dtype == y.dtype and x.shape == y.shape and x.tobytes() == y.tobytes()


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

    def contact_bodies(self) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Per contact: the id of particle p, the id of q (-1 for a wall) and the wall's
        name ("" for a pair contact): how contacts name their bodies in every table."""
        wall = self.is_wall_contact
        names = np.array(tuple(self.wall_name) + ("",), dtype=object)
        q = np.where(wall, -1, self.particle_id[np.where(wall, 0, self.contact_q)])
        return self.particle_id[self.contact_p], q, names[np.where(wall, self.contact_wall, -1)]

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

    def save(self, folder: str | Path, *, lean: bool = False) -> Path:
        """Write the dataset to ``folder`` and return it.

        The files are written into a temporary sibling folder that then replaces ``folder``
        whole (harness.files), so a killed writer leaves the old dataset or the new one.
        An existing ``folder`` that holds anything but a dataset's files is refused.
        ``lean`` (the shipped ground truth) leaves out the contact normals, contact points
        and stresses where the reader's rules (harness.data.derived_columns) give them back bit
        for bit (harness.data.derived_columns.derivable); the written folder is then read back and
        those arrays compared bit for bit with this dataset's before it replaces ``folder``.
        """
        folder = Path(folder)
        if folder.is_dir():
            foreign = sorted(p.name for p in folder.iterdir() if p.name not in DATASET_FILES)
            if foreign:
                raise DatasetError(f"{folder}: exists and holds more than a dataset ({', '.join(foreign[:3])}"
                                   f"{' ...' if len(foreign) > 3 else ''}); not replacing it")
        leave_out = derivable(self) if lean else frozenset()
        with atomic_folder(folder) as tmp:
            self._write(tmp, leave_out)
            if leave_out:
                back = Dataset.load(tmp)
                fields = {"normal": "contact_normal", "point": "contact_point_m", "stress": "stress_pa"}
                differ = [fields[g] for g in sorted(leave_out)
                          if not _same_bits(getattr(self, fields[g]), getattr(back, fields[g]))]
                if differ:  # a rule the writer checked and the reader does not follow: never expected
                    raise RuntimeError(f"{folder}: the columns left out do not read back bit for bit "
                                       f"({', '.join(differ)})")
        return folder

    def _write(self, folder: Path, leave_out: frozenset[str] = frozenset()) -> None:
        """Write the four files of the on-disk format into ``folder`` (which exists), without
        the derivable column groups named in ``leave_out`` ("normal", "point", "stress")."""
        import pandas as pd  # here: reading a dataset needs no pandas (0.3 s of start-up)

        particles = pd.DataFrame(
            {"id": self.particle_id, "x": self.centre_m[:, 0], "y": self.centre_m[:, 1],
             "z": self.centre_m[:, 2], "radius": self.radius_m, "volume": self.volume_m3}
        )
        if "stress" not in leave_out:
            for k, name in enumerate(STRESS_COLUMNS):
                particles[name] = self.stress_pa[:, k]
        p_ids, q_ids, wall_names = self.contact_bodies()
        contacts = pd.DataFrame(
            {
                "p": p_ids, "q": q_ids, "wall": wall_names,
                "x": self.contact_point_m[:, 0], "y": self.contact_point_m[:, 1],
                "z": self.contact_point_m[:, 2],
                "nx": self.contact_normal[:, 0], "ny": self.contact_normal[:, 1],
                "nz": self.contact_normal[:, 2], "mu": self.contact_friction,
            }
        )
        contacts = contacts.drop(columns=[*("xyz" if "point" in leave_out else ""),
                                          *(("nx", "ny", "nz") if "normal" in leave_out else ())])
        if self.force_n is not None:
            contacts["fx"], contacts["fy"], contacts["fz"] = self.force_n.T
        if self.contact_virtual is not None:
            contacts["virtual"] = self.contact_virtual
        walls = pd.DataFrame(
            {"name": list(self.wall_name),
             "nx": self.wall_normal[:, 0], "ny": self.wall_normal[:, 1], "nz": self.wall_normal[:, 2],
             "x": self.wall_point_m[:, 0], "y": self.wall_point_m[:, 1], "z": self.wall_point_m[:, 2]}
        )
        write_parquet(particles, folder / "particles.parquet")
        write_parquet(contacts, folder / "contacts.parquet")
        write_parquet(walls, folder / "walls.parquet")
        counts = {"particles": self.n_particles, "contacts": self.n_contacts, "walls": len(self.wall_name)}
        meta = {"format_version": FORMAT_VERSION, **self.meta, "counts": counts}
        (folder / "dataset.json").write_text(json.dumps(meta, indent=2, sort_keys=True) + "\n")

    @classmethod
    def load(cls, folder: str | Path) -> "Dataset":
        """Read and validate a dataset folder (README "Dataset format"); a violation raises
        DatasetError naming the file, row, column and rule."""
        return read_dataset(folder, cls)
