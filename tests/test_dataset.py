"""The ground-truth dataset: on-disk round trip and the ground-truth stresses."""

import json

import numpy as np
import pandas as pd
import pytest

from harness.data.dataset import Dataset, DatasetError
from harness.cli.dataset import dataset_info
from harness.mechanics.operators import build_operators

from .datafiles import small_dataset


@pytest.fixture(scope="module")
def small():
    return small_dataset({"youngs_modulus_pa": 1e9})


def test_round_trip(tmp_path, small):
    back = Dataset.load(small.save(tmp_path / "ds"))
    for field in ("particle_id", "centre_m", "radius_m", "volume_m3", "stress_pa", "contact_p", "contact_q",
                  "contact_wall", "contact_point_m", "contact_normal", "contact_friction", "force_n",
                  "wall_normal", "wall_point_m"):
        np.testing.assert_array_equal(getattr(back, field), getattr(small, field), err_msg=field)
    assert back.wall_name == small.wall_name and back.meta == small.meta


def test_readable_without_the_harness(tmp_path, small):
    folder = small.save(tmp_path / "ds")
    contacts = pd.read_parquet(folder / "contacts.parquet")
    assert list(contacts.columns[:3]) == ["p", "q", "wall"]
    assert (contacts["q"] == -1).sum() == small.is_wall_contact.sum()
    assert set(contacts.loc[contacts["q"] == -1, "wall"]) <= set(small.wall_name)
    assert json.loads((folder / "dataset.json").read_text())["name"] == "small"


def test_ground_truth_stress_is_K_st_f_exactly(small):
    ops = build_operators(small)
    np.testing.assert_allclose(ops.K_st @ small.force_n.ravel(), ops.b_st, rtol=1e-12, atol=0)
    # compressive packing: negative mean normal stress (tension-positive convention)
    assert np.all(small.stress_pa[:, :3].mean(axis=0) < 0)


def test_info_figures(small):
    info = dataset_info(small)
    assert info["n_particles"] == 80
    assert info["n_contacts"] == small.n_contacts
    assert info["n_equations"] == 12 * 80 and info["n_unknowns"] == 3 * small.n_contacts
    assert info["equilibrium_residual"] < 1e-10
    assert 0 < info["n_wall_contacts"] < info["n_contacts"]


def test_unknown_body_is_named(tmp_path, small):
    folder = small.save(tmp_path / "ds")
    contacts = pd.read_parquet(folder / "contacts.parquet")
    contacts.loc[3, "p"] = 12345
    contacts.to_parquet(folder / "contacts.parquet", index=False)
    with pytest.raises(DatasetError, match=r"contacts.parquet, row 4 \(contact p=12345, q=\d+\): column 'p': 12345 is not a particle id"):
        Dataset.load(folder)


def test_missing_table_is_named(tmp_path, small):
    folder = small.save(tmp_path / "ds")
    (folder / "walls.parquet").unlink()
    with pytest.raises(DatasetError, match="walls.parquet is missing"):
        Dataset.load(folder)
