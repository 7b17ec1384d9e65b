"""Dataset sources: every way to make a Dataset is a reader ``read(path) -> Dataset``
registered in ``harness.registry.READERS``, and ``load_dataset`` picks one by name or by
what the folder holds (each reader's ``detect``).

Built-in readers: "harness" (the shipped ground-truth folder format, README "Dataset
format") and "lammps" (LAMMPS granular dumps, harness.io.lammps) here; "liggghts" (a stage
folder of LIGGGHTS dumps written by ``harness dem run``) in harness.dem.stage_reader and
"measured" (a measured-data folder, docs/measured_data.md) in harness.measured.reader, each
registered where its format's code lives. A reader for another DEM engine or file format registers the
same way (entry-point group ``harness.readers``).
"""

from __future__ import annotations

from functools import lru_cache
from pathlib import Path

from ..data.dataset import Dataset
from ..errors import UserError
from ..paths import SHIPPED
from ..registry import READERS
from .lammps import SIDECAR as LAMMPS_SIDECAR, is_lammps_folder, read_lammps


def _is_harness_folder(path: Path) -> bool:
    return (Path(path) / "dataset.json").is_file()


@READERS.register("harness", detect=_is_harness_folder,
                  description="ground-truth folder: particles/contacts/walls.parquet + dataset.json")
def read_harness(path: str | Path) -> Dataset:
    return Dataset.load(path)


READERS.register("lammps", read_lammps, detect=is_lammps_folder,
                 description="LAMMPS granular dumps (dump custom atoms, dump local pairs, fix wall/gran "
                             "contacts) with a lammps.toml sidecar (harness.io.lammps)")


def resolve_dataset(name_or_path: str | Path) -> Path:
    """A dataset location from a path (in any registered format) or a shipped dataset's name."""
    import difflib

    path = Path(name_or_path)
    if path.exists() and any(_detects(e, path) for e in READERS.entries()):
        return path
    if _is_harness_folder(SHIPPED / str(name_or_path)):
        return SHIPPED / str(name_or_path)
    stages = sorted(path.glob("stage*/dataset.json")) if path.is_dir() else []
    if stages:  # a `harness dem run` folder: its datasets are its stages
        raise UserError(f"{path} is a DEM run folder; its datasets are "
                        + ", ".join(str(s.parent) for s in stages))
    dumps = sorted(p.name for p in path.glob("*.dump")) if path.is_dir() else []
    if dumps:
        raise UserError(f"{path}: holds dumps ({', '.join(dumps[:3])}) but no {LAMMPS_SIDECAR}, the sidecar with the "
                        "materials and walls the dumps do not carry (docs/lammps.md; an example: "
                        "tests/data/lammps_small/lammps.toml)")
    known = sorted(p.name for p in SHIPPED.glob("*") if _is_harness_folder(p))
    close = difflib.get_close_matches(str(name_or_path), known, n=3, cutoff=0.6)
    hint = f"did you mean {', '.join(close)}?" if close else f"e.g. {', '.join(known[:4])}"
    raise UserError(f"{name_or_path}: not a dataset folder nor a shipped dataset name (readable formats: "
                    f"{', '.join(READERS.names())}; `harness dataset list` shows the shipped ones; {hint})")


def _detects(entry, path: Path) -> bool:
    detect = entry.capabilities.get("detect")
    try:
        return bool(detect and detect(path))
    except OSError:
        return False


def reader_for(path: str | Path, fmt: str | None = None):
    """The registry entry that reads ``path``: ``fmt`` by name, else the first that detects it."""
    if fmt:
        return READERS.get(fmt)
    for e in READERS.entries():
        if _detects(e, Path(path)):
            return e
    raise UserError(f"{path}: no dataset reader recognises it (readers: {', '.join(READERS.names())}); "
                    "name one with its format")


def read_dataset(name_or_path: str | Path, fmt: str | None = None) -> Dataset:
    """Read a dataset (shipped name, or a path in any registered format)."""
    path = resolve_dataset(name_or_path) if fmt is None else Path(name_or_path)
    entry = reader_for(path, fmt)
    ds = entry.obj(path)
    if not isinstance(ds, Dataset):
        raise UserError(f"reader {entry.name!r} ({entry.origin}) returned {type(ds).__name__}, not a Dataset")
    return ds


@lru_cache(maxsize=8)
def load_dataset(path: str) -> Dataset:
    """A dataset, read once per process (scenario points share it)."""
    return read_dataset(path)
