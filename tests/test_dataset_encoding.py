"""The lean on-disk encoding is lossless, and a run's thermo table is shared by its stages."""

import json

import numpy as np
import pandas as pd
import pyarrow.parquet as pq
import pytest

from harness.dataset import Dataset
from harness.dataset_cli import SHIPPED, shipped_datasets
from harness.dem.history import thermo_of
from harness.parquet_files import write_parquet

ARRAYS = ("particle_id", "centre_m", "radius_m", "volume_m3", "stress_pa", "contact_p", "contact_q", "contact_wall",
          "contact_point_m", "contact_normal", "contact_friction", "force_n", "wall_normal", "wall_point_m")


def test_parquet_keeps_every_bit(tmp_path):
    rng = np.random.default_rng(3)
    special = np.array([0.0, -0.0, np.nan, np.inf, -np.inf, 5e-324, np.finfo(float).max, 1e-300, -1.0000000000000002])
    values = np.concatenate([special, rng.normal(size=200) * 10.0 ** rng.integers(-20, 20, 200)])
    frame = pd.DataFrame({"id": np.arange(len(values)), "v": values, "w": values[::-1].copy(),
                          "name": ["zhi", "xlo"] * (len(values) // 2) + ["zhi"] * (len(values) % 2)})
    write_parquet(frame, tmp_path / "t.parquet")
    back = pd.read_parquet(tmp_path / "t.parquet")  # pandas alone
    for col in ("v", "w"):
        assert back[col].to_numpy().tobytes() == frame[col].to_numpy().tobytes()
    assert back["id"].tolist() == frame["id"].tolist() and back["name"].tolist() == frame["name"].tolist()
    meta = pq.ParquetFile(tmp_path / "t.parquet").metadata
    encodings = {meta.row_group(0).column(i).path_in_schema: meta.row_group(0).column(i).encodings
                 for i in range(meta.num_columns)}
    assert "BYTE_STREAM_SPLIT" in encodings["v"] and meta.row_group(0).column(0).compression == "ZSTD"


@pytest.mark.parametrize("name", ["uniaxial_E1GPa_P0.1MPa", "triaxial_E500GPa_P50MPa"])
def test_shipped_dataset_survives_a_save_bit_for_bit(tmp_path, name):
    ds = Dataset.load(SHIPPED / name)
    again = Dataset.load(ds.save(tmp_path / name))
    for k in ARRAYS:
        a, b = getattr(ds, k), getattr(again, k)
        assert a.dtype == b.dtype and a.shape == b.shape and a.tobytes() == b.tobytes(), k
    assert again.wall_name == ds.wall_name


def test_stages_of_a_run_share_one_thermo_table():
    rows = shipped_datasets()
    assert rows
    tables = {}
    for r in rows:
        folder = SHIPPED / r["name"]
        loading = json.loads((folder / "dataset.json").read_text())["loading"]
        assert not (folder / "thermo.csv.gz").exists()
        history = thermo_of(folder)
        assert history["Step"].iloc[-1] <= loading["dump_timestep"] and len(history) > 1
        tables.setdefault(loading["thermo"], []).append(len(history))
    # one table per run, not one per stage: the grid's five stages point at one file
    assert len(tables) < len(rows)
    assert len(list((SHIPPED / "thermo").glob("*.parquet"))) == len(tables)
