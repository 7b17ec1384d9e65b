"""The loading history of a DEM dataset: its run's LIGGGHTS thermo table, stored once per run.

The stages of one run share one table (step, kinetic energies, coordination, servo wall
positions and forces, servo error, LIGGGHTS run number), written as Parquet next to
the datasets (``<datasets>/thermo/<run>.parquet``, or ``thermo.parquet`` in a run's cache
folder). A dataset's sidecar names it in ``loading.thermo`` (a path relative to the
dataset folder); the dataset's own history is the rows up to ``loading.dump_timestep``.
"""

from __future__ import annotations

import json
from pathlib import Path

import pandas as pd

from ..errors import UserError
from ..data.parquet_files import write_parquet

THERMO_DIR = "thermo"
#: the per-stage gzipped CSV of datasets written before the table was shared by a run
LEGACY_FILE = "thermo.csv.gz"


def write_thermo(table: pd.DataFrame, path: Path) -> Path:
    """Write a run's thermo table (as read by harness.io.liggghts_log.read_thermo)."""
    path.parent.mkdir(parents=True, exist_ok=True)
    write_parquet(table.reset_index(drop=True), path)
    return path


def thermo_of(folder: Path) -> pd.DataFrame:
    """The thermo rows of the dataset in ``folder``, up to its dump step."""
    meta = json.loads((folder / "dataset.json").read_text())
    loading = meta.get("loading", {})
    if "thermo" in loading:
        path = (folder / loading["thermo"]).resolve()
        if not path.is_file():
            raise UserError(f"{folder / 'dataset.json'}: loading.thermo names {path}, which does not exist")
        table = pd.read_parquet(path)
    elif (folder / LEGACY_FILE).is_file():
        table = pd.read_csv(folder / LEGACY_FILE)
    else:
        raise UserError(f"{folder}: no loading history (dataset.json has no loading.thermo)")
    return table[table["Step"] <= loading["dump_timestep"]].reset_index(drop=True)
