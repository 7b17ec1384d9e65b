"""The LAMMPS reader (a second DEM engine) on a real LAMMPS run kept in tests/data/lammps_small.

The run: Debian ``lammps`` (29 Sep 2021, GRANULAR package), deck ``in.granular`` there,
64 Hertz spheres grown in a box of frictionless walls and relaxed; ``summary.txt`` is its log.
"""

from __future__ import annotations

import shutil
from pathlib import Path

import numpy as np
import pytest
from numpy.testing import assert_allclose

from harness.data.dataset import Dataset
from harness.errors import UserError
from harness.dem.runner import GLOBAL_TOL, PARTICLE_TOL
from harness.mechanics.equilibrium import equilibrium_report
from harness.inference import build_problem, infer
from harness.io.lammps import LammpsInputError, read_lammps
from harness.io.liggghts_dump import DumpFormatError, read_last_frame
from harness.io.readers import read_dataset, reader_for
from harness.registry import READERS

from .datafiles import DATA

LAMMPS_RUN = DATA / "lammps_small"


@pytest.fixture(scope="module")
def ds() -> Dataset:
    return read_lammps(LAMMPS_RUN)


def test_dumps_parse_with_lammps_column_names():
    atoms = read_last_frame(LAMMPS_RUN / "atoms.dump")
    pairs = read_last_frame(LAMMPS_RUN / "pairs.dump")
    assert atoms.timestep == pairs.timestep == 2
    assert atoms.data.shape == (64, 53) and pairs.data.shape == (113, 8)
    # rows copied by hand from the files (atom 1 touches wall xlo; pair 1-2 is the first entry)
    row = atoms.data[atoms.column("id") == 1][0]
    assert_allclose(row[[1, 2, 3, 4]], [0.00043186636263273779, 0.00043102345136114399,
                                        0.000432752164319458, 0.0004335777962005786], rtol=1e-15)
    assert_allclose(atoms.columns_of("f_wxlo[1]", "f_wxlo[2]", "f_wxlo[5]", "f_wxlo[6]")[0],
                    [1, 0.038850117770321012, 0.0, 0.00043102345136114399], rtol=1e-15)
    assert_allclose(pairs.data[0], [1, 2, -0.03791548769844378, -0.0024167107126282605,
                                    -0.0063580429169524111, -0.00030744946714519883,
                                    0.0039626051040016, 0.00032724320319596587], rtol=1e-15)


def test_dataset_follows_the_sign_conventions(ds):
    assert (ds.n_particles, ds.n_contacts, int(ds.is_wall_contact.sum())) == (64, 181, 68)
    pair = ~ds.is_wall_contact
    p, q = ds.contact_p[pair], ds.contact_q[pair]
    # n points into p, and every force is repulsive (f . n > 0): the force is the one on p
    assert np.all(np.sum((ds.centre_m[p] - ds.centre_m[q]) * ds.contact_normal[pair], axis=1) > 0)
    assert np.all(np.sum(ds.force_n * ds.contact_normal, axis=1) > 0)
    # the first dumped pair: force on atom 1 by atom 2 is the normal plus the tangential part
    k = np.flatnonzero((ds.particle_id[ds.contact_p] == 1) & (ds.contact_q >= 0)
                       & (ds.particle_id[np.maximum(ds.contact_q, 0)] == 2))
    assert_allclose(ds.force_n[k[0]], [-0.03791548769844378 - 0.00030744946714519883,
                                       -0.0024167107126282605 + 0.0039626051040016,
                                       -0.0063580429169524111 + 0.00032724320319596587], rtol=1e-14)
    wall = ds.is_wall_contact
    assert_allclose(ds.contact_normal[wall], ds.wall_normal[ds.contact_wall[wall]])
    offset = np.sum((ds.contact_point_m[wall] - ds.wall_point_m[ds.contact_wall[wall]])
                    * ds.contact_normal[wall], axis=1)
    assert np.abs(offset).max() < 1e-12
    assert ds.meta["materials"]["friction_pp"] == 0.4 and ds.meta["provenance"]["engine"] == "LAMMPS"
    # the sidecar's pressure is the mean normal wall stress of these forces (walls 4 mm square)
    wall_stress = np.sum(ds.force_n[wall] * ds.contact_normal[wall]) / (6 * 4e-3**2)
    assert wall_stress == pytest.approx(ds.meta["loading"]["pressure_pa"], rel=1e-6)


def _torques(ds: Dataset) -> np.ndarray:
    """Sum of (x_a - c) x f over each particle's contacts (N m)."""
    out = np.zeros((ds.n_particles, 3))
    np.add.at(out, ds.contact_p, np.cross(ds.contact_point_m - ds.centre_m[ds.contact_p], ds.force_n))
    pair = ds.contact_q >= 0
    q = ds.contact_q[pair]
    np.add.at(out, q, np.cross(ds.contact_point_m[pair] - ds.centre_m[q], -ds.force_n[pair]))
    return out


def test_contact_points_reproduce_lammps_torques(ds):
    """LAMMPS's own per-atom torques are r x f about the middle of the overlap; the surface
    point R n of p (the obvious other choice) misses them by 6e-3 of <|f|> R."""
    atoms = read_last_frame(LAMMPS_RUN / "atoms.dump")
    order = np.argsort(atoms.column("id"))
    tq = atoms.columns_of("tqx", "tqy", "tqz")[order]
    scale = np.linalg.norm(ds.force_n, axis=1).mean() * ds.radius_m.mean()
    assert np.abs(_torques(ds) - tq).max() / scale < 1e-9  # measured 5e-12
    pair = ~ds.is_wall_contact
    surface = ds.contact_point_m.copy()
    surface[pair] = ds.centre_m[ds.contact_p[pair]] - ds.radius_m[ds.contact_p[pair], None] * ds.contact_normal[pair]
    assert np.abs(_torques(ds.replace(contact_point_m=surface)) - tq).max() / scale > 1e-3


def test_snapshot_is_static(ds):
    report = ds.meta["equilibrium"]
    assert report == pytest.approx(equilibrium_report(ds).to_dict() | {"atom_force_mismatch":
                                                                          report["atom_force_mismatch"]})
    assert report["equilibrium_residual"] <= GLOBAL_TOL  # measured 3.8e-10
    assert report["max_force_residual"] <= PARTICLE_TOL  # measured 5.1e-9
    assert report["max_moment_residual"] <= PARTICLE_TOL  # measured 1.3e-8
    assert report["atom_force_mismatch"] < 1e-9  # contact sums vs LAMMPS fx fy fz: measured 8e-12


def test_read_through_the_reader_interface_and_exact_recovery(ds):
    assert reader_for(LAMMPS_RUN).name == "lammps" and "lammps" in READERS.names()
    via = read_dataset(LAMMPS_RUN)
    assert_allclose(via.force_n, ds.force_n)
    pb = build_problem(via)
    assert pb.n_unknowns <= pb.n_equations  # 407 <= 768: exact stresses pin the forces
    result = infer(via)  # stresses are exact: K_st f_GT / V
    assert result.solution.status == "optimal"
    assert np.linalg.norm(result.forces_n - ds.force_n) / np.linalg.norm(ds.force_n) < 1e-6  # measured 2.7e-10
    assert result.force_errors["all"].f_e < 1e-6


def test_registered_perturbations_run_on_it(ds):
    """The LAMMPS dataset goes through named perturbation steps like a LIGGGHTS one; a change
    of length unit leaves the noisy inference unchanged (the method-3 invariance)."""
    from harness.data.perturbations import apply_chain

    noisy = apply_chain(ds, [("stress_noise", {"scale": 1.0})], seed=3)
    base = infer(noisy, truth=ds)
    moved = infer(apply_chain(noisy, [("unit_change", {"metres_per_unit": 1e-6})], seed=3), truth=noisy)
    assert 0.01 < base.force_errors["all"].f_e < 1.0  # noise at E x 1e-4 on 0.1 MPa stresses: 0.16 measured
    assert np.linalg.norm(moved.forces_n - base.forces_n) / np.linalg.norm(base.forces_n) < 1e-4


def test_save_and_load_round_trip(ds, tmp_path):
    back = Dataset.load(ds.save(tmp_path / "lammps_small"))
    assert_allclose(back.force_n, ds.force_n)
    assert_allclose(back.stress_pa, ds.stress_pa)
    assert back.wall_name == ("xlo", "xhi", "ylo", "yhi", "zlo", "zhi")


def _copy(tmp_path: Path) -> Path:
    folder = tmp_path / "run"
    shutil.copytree(LAMMPS_RUN, folder)
    return folder


def _edit(path: Path, old: str, new: str) -> None:
    text = path.read_text()
    assert old in text, old
    path.write_text(text.replace(old, new, 1))


@pytest.mark.parametrize("file, old, new, error, named, message", [
    ("lammps.toml", "friction_pp = 0.4\n", "", LammpsInputError, "lammps.toml", "[materials] has no friction_pp"),
    ("lammps.toml", "youngs_modulus_pa = 1.0e9", "youngs_modulus = 1.0e9", LammpsInputError, "lammps.toml",
     "did you mean 'youngs_modulus_pa'"),
    ("lammps.toml", "normal = [0.0, 1.0, 0.0]", "normal = [0.0, 1.0, 1.0]", LammpsInputError, "lammps.toml",
     "not a unit vector"),
    ("lammps.toml", "point = [4.0e-3, 0.0, 0.0]", "point = [4.1e-3, 0.0, 0.0]", LammpsInputError,
     "atoms.dump: line", "off the plane declared for wall 'xhi'"),
    ("lammps.toml", "normal = [1.0, 0.0, 0.0]", "normal = [-1.0, 0.0, 0.0]", LammpsInputError,
     "atoms.dump: line 10", "of atom 1 has its centre behind wall 'xlo'"),
    ("lammps.toml", 'fix = "wzhi"', 'fix = "wz"', LammpsInputError, "atoms.dump", "no column f_wz[1]"),
    ("pairs.dump", "\n1 2 ", "\n1 99 ", DumpFormatError, "pairs.dump: line 10", "atom id 99 is not an atom"),
    ("pairs.dump", "\n1 2 ", "\n1 1 ", DumpFormatError, "pairs.dump: line 10", "atom 1 in contact with itself"),
    ("pairs.dump", "\n1 5 ", "\n2 1 ", DumpFormatError, "pairs.dump: line 11", "pair 2-1 appears twice"),
    ("pairs.dump", "ITEM: TIMESTEP\n2\n", "ITEM: TIMESTEP\n3\n", DumpFormatError, "pairs.dump",
     "last timestep 3 differs"),
])
def test_broken_inputs_name_file_and_line(tmp_path, file, old, new, error, named, message):
    folder = _copy(tmp_path)
    _edit(folder / file, old, new)
    with pytest.raises(error) as info:
        read_lammps(folder)
    assert named in str(info.value) and message in str(info.value)


def test_missing_sidecar_is_a_clear_error(tmp_path):
    folder = _copy(tmp_path)
    (folder / "lammps.toml").unlink()
    with pytest.raises(LammpsInputError, match="no lammps.toml"):
        read_lammps(folder)


@pytest.mark.slow
@pytest.mark.skipif(shutil.which("lmp") is None, reason="LAMMPS (lmp, Debian package lammps) is not installed")
def test_deck_rerun_gives_a_static_packing(tmp_path):
    """Rerun in.granular (about 40 s) and read what it writes: at rest, forces recovered."""
    import subprocess

    for name in ("in.granular", "lammps.toml"):
        shutil.copy(LAMMPS_RUN / name, tmp_path / name)
    subprocess.run(["lmp", "-in", "in.granular", "-log", "none", "-screen", "none"], cwd=tmp_path,
                   check=True, timeout=600)
    assert (tmp_path / "summary.txt").read_text().splitlines()[-1].startswith("RELAXED")
    fresh = read_lammps(tmp_path)
    assert fresh.meta["equilibrium"]["equilibrium_residual"] <= GLOBAL_TOL
    assert fresh.meta["equilibrium"]["max_force_residual"] <= PARTICLE_TOL
    result = infer(fresh)
    assert np.linalg.norm(result.forces_n - fresh.force_n) / np.linalg.norm(fresh.force_n) < 1e-6


def test_missing_sidecar_is_named(tmp_path):
    folder = tmp_path / "run"
    shutil.copytree(LAMMPS_RUN, folder, ignore=shutil.ignore_patterns("lammps.toml"))
    with pytest.raises(UserError, match=r"run: holds dumps \(atoms.dump, pairs.dump\) but no lammps.toml, the "
                                        r"sidecar .*docs/lammps.md"):
        read_dataset(folder)
