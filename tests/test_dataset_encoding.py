"""The lean on-disk encoding is lossless, and a run's thermo table is shared by its stages.

Lean files (``Dataset.save(lean=True)``, the shipped ground truth) leave out the contact
normals, contact points and stresses; the reader derives them (harness.data.derived_columns)
and must give back every bit, and a file that has the columns keeps its own values.
"""

import json

import numpy as np
import pandas as pd
import pyarrow.parquet as pq
import pytest

from harness.data.dataset import Dataset, bit_differences
from harness.cli.dataset import SHIPPED, shipped_datasets
from harness.data.schema import STRESS_COLUMNS
from harness.dem.history import thermo_of
from harness.data.derived_columns import contact_stresses, derivable
from harness.mechanics.operators import stresses_from_forces
from harness.data.parquet_files import write_parquet

from .datafiles import small_dataset

DERIVED = {"particles": list(STRESS_COLUMNS), "contacts": ["x", "y", "z", "nx", "ny", "nz"]}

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
    assert "DELTA_BINARY_PACKED" in encodings["id"] and back["id"].dtype == np.int64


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


@pytest.fixture(scope="module")
def small() -> Dataset:
    return small_dataset({"youngs_modulus_pa": 1e9})


def _columns(folder, table):
    return pq.read_schema(folder / f"{table}.parquet").names


@pytest.mark.parametrize("name", ["uniaxial_E1GPa_P0.1MPa", "triaxial_E500GPa_P50MPa",
                                  "uniaxial_bidisperse1.4_E1GPa_P0.1MPa", "uniaxial_N2500_E1GPa_P0.1MPa"])
def test_lean_files_read_back_bit_for_bit(tmp_path, name):
    ds = Dataset.load(SHIPPED / name)
    full, lean = ds.save(tmp_path / "full"), ds.save(tmp_path / "lean", lean=True)
    for table, columns in DERIVED.items():
        assert set(columns) <= set(_columns(full, table))
        assert not set(columns) & set(_columns(lean, table)), table
    a, b = Dataset.load(full), Dataset.load(lean)
    assert bit_differences(a, b) == [] and bit_differences(ds, b) == []
    assert sum(f.stat().st_size for f in lean.iterdir()) < 0.6 * sum(f.stat().st_size for f in full.iterdir())


def test_an_assembled_dem_stage_saves_lean_bit_for_bit(tmp_path, small):
    assert derivable(small) == {"normal", "point", "stress"}
    back = Dataset.load(small.save(tmp_path / "lean", lean=True))
    assert bit_differences(small, back) == []
    # the stress rule adds in the order of K_st f / V: the same bits as the operator
    derived = contact_stresses(small.centre_m, small.volume_m3, small.contact_p, small.contact_q,
                               small.contact_point_m, small.force_n)
    assert derived.tobytes() == stresses_from_forces(small, small.force_n).tobytes()


def test_every_shipped_dataset_is_lean():
    """The shipped files leave the derivable columns out (the reader derives them; their
    bits are those of the full files: test_lean_files_read_back_bit_for_bit)."""
    for r in shipped_datasets():
        folder = SHIPPED / r["name"]
        for table, columns in DERIVED.items():
            assert not set(columns) & set(_columns(folder, table)), (r["name"], table)


def test_given_columns_keep_their_values(tmp_path, small):
    """A file with normals, points and stresses (measured data, or values that the rules do
    not reproduce) is read as written, never recomputed; a lean save keeps such columns."""
    rng = np.random.default_rng(7)
    tilt = small.contact_normal + 1e-9 * rng.standard_normal(small.contact_normal.shape)
    changed = small.replace(
        contact_normal=tilt / np.linalg.norm(tilt, axis=1, keepdims=True),
        contact_point_m=small.contact_point_m + 1e-9 * rng.standard_normal(small.contact_point_m.shape),
        stress_pa=small.stress_pa * (1 + 1e-6 * rng.standard_normal(small.stress_pa.shape)))
    assert derivable(changed) == frozenset()
    for lean in (False, True):
        folder = changed.save(tmp_path / f"lean{lean}", lean=lean)
        for table, columns in DERIVED.items():
            assert set(columns) <= set(_columns(folder, table))
        assert bit_differences(changed, Dataset.load(folder)) == []
    # one group given, the others derived: the given one is kept, the others follow the rules
    only_points = changed.replace(contact_normal=small.contact_normal, stress_pa=small.stress_pa)
    folder = only_points.save(tmp_path / "points", lean=True)
    assert {"x", "y", "z"} <= set(_columns(folder, "contacts")) and "nx" not in _columns(folder, "contacts")
    back = Dataset.load(folder)
    assert back.contact_point_m.tobytes() == changed.contact_point_m.tobytes()
    assert back.contact_normal.tobytes() == small.contact_normal.tobytes()
    assert "s11" in _columns(folder, "particles")  # the stresses of the old points are not those of the new ones


def test_lean_file_without_forces_keeps_its_stresses(tmp_path, small):
    measured = small.replace(force_n=None)
    assert derivable(measured) == {"normal", "point"}
    folder = measured.save(tmp_path / "m", lean=True)
    assert "s11" in _columns(folder, "particles")
    assert bit_differences(measured, Dataset.load(folder)) == []


def test_contact_geometry_follows_resized_particles():
    """contact_geometry gives the dataset's own normals and points, and after a resize the
    pair points sit in the middle of the new overlap and the wall points on the walls."""
    from harness.data.derived_columns import contact_geometry
    from harness.io.readers import read_dataset

    ds = read_dataset("triaxial_E1GPa_P0.1MPa")
    normal, point = contact_geometry(ds)
    np.testing.assert_array_equal(normal, ds.contact_normal)
    np.testing.assert_array_equal(point, ds.contact_point_m)
    resized = ds.replace(radius_m=ds.radius_m * np.linspace(0.9, 1.1, ds.n_particles))
    normal, point = contact_geometry(resized)
    pair, p, q = ~ds.is_wall_contact, ds.contact_p, ds.contact_q
    r_p, r_q = resized.radius_m[p[pair]], resized.radius_m[q[pair]]
    gap = np.linalg.norm(ds.centre_m[p[pair]] - ds.centre_m[q[pair]], axis=1)
    np.testing.assert_allclose(np.linalg.norm(point[pair] - ds.centre_m[p[pair]], axis=1),
                               r_p - (r_p + r_q - gap) / 2, rtol=1e-12)
    np.testing.assert_array_equal(normal, ds.contact_normal)  # normals depend on the centres only
    wall = ds.is_wall_contact
    offset = np.einsum("ij,ij->i", point[wall] - ds.wall_point_m[ds.contact_wall[wall]],
                       ds.wall_normal[ds.contact_wall[wall]])
    np.testing.assert_allclose(offset, 0, atol=1e-15)
