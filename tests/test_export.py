"""The ParaView / OVITO export (issue 23), read back with readers of its own: xml.etree and
base64 for the VTK XML files, plain text parsing for the LAMMPS-style dumps."""

from __future__ import annotations

import base64
import json
import xml.etree.ElementTree as ET
from pathlib import Path

import numpy as np
import pytest

from harness.cli.main import main
from harness.data.perturbations import add_stress_noise
from harness.inference.metrics import ZERO_FORCE_FRACTION
from harness.io.readers import read_dataset
from harness.mechanics.operators import stresses_from_forces

DTYPES = {"Float64": "<f8", "Float32": "<f4", "Int64": "<i8", "Int32": "<i4", "UInt8": "<u1", "Int8": "<i1",
          "UInt32": "<u4", "UInt64": "<u8"}
DATASET = "uniaxial_E1GPa_P0.1MPa"


def read_vtu(path: Path) -> dict:
    """points, connectivity, offsets, types, point and cell data of an uncompressed binary VTU."""
    root = ET.parse(path).getroot()
    assert root.get("type") == "UnstructuredGrid" and root.get("compressor") is None
    header = np.dtype(DTYPES[root.get("header_type", "UInt32")])

    def array(da) -> np.ndarray:
        raw = base64.b64decode(da.text.strip())
        n = int(np.frombuffer(raw[:header.itemsize], header)[0])
        values = np.frombuffer(raw[header.itemsize:header.itemsize + n], DTYPES[da.get("type")])
        k = int(da.get("NumberOfComponents", 1))
        return values.reshape(-1, k) if k > 1 else values

    piece = root.find("UnstructuredGrid/Piece")
    out = {"n_points": int(piece.get("NumberOfPoints")), "n_cells": int(piece.get("NumberOfCells")),
           "points": array(piece.find("Points/DataArray"))}
    out.update({da.get("Name"): array(da) for da in piece.find("Cells")})
    for kind in ("PointData", "CellData"):
        node = piece.find(kind)
        out[kind] = {} if node is None else {da.get("Name"): array(da) for da in node}
    return out


def read_dump(path: Path) -> tuple[str, int, dict[str, np.ndarray]]:
    """(kind, count, columns) of a LAMMPS-style text dump with one frame."""
    lines = path.read_text().splitlines()
    assert lines[0] == "ITEM: TIMESTEP" and lines[4] == "ITEM: BOX BOUNDS ff ff ff"
    kind, count = lines[2].removeprefix("ITEM: NUMBER OF "), int(lines[3])
    names = lines[8].split()[2:]
    assert lines[8].startswith(f"ITEM: {kind} ")
    table = np.loadtxt(lines[9:], ndmin=2)
    assert table.shape == (count, len(names))
    return kind, count, dict(zip(names, table.T))


def test_infer_export_reads_back(tmp_path, capsys):
    out = tmp_path / "x"
    assert main(["infer", DATASET, "--stress-noise", "1", "--seed", "0", "--export", str(out), "--json"]) == 0
    summary = json.loads(capsys.readouterr().out)
    assert sorted(p.name for p in out.iterdir()) == ["contacts.dump", "contacts.vtu", "particles.dump",
                                                      "particles.vtu"]
    truth = read_dataset(DATASET)
    noisy = add_stress_noise(truth, 1.0, np.random.default_rng(0))
    n_p, n_c, wall = truth.n_particles, truth.n_contacts, truth.is_wall_contact

    parts = read_vtu(out / "particles.vtu")
    assert parts["n_points"] == parts["n_cells"] == n_p
    np.testing.assert_array_equal(parts["points"], truth.centre_m)
    np.testing.assert_array_equal(parts["connectivity"], np.arange(n_p))
    np.testing.assert_array_equal(parts["types"], np.full(n_p, 1))  # VTK_VERTEX
    pd_ = parts["PointData"]
    assert {k: v.shape for k, v in pd_.items()} == {
        "id": (n_p,), "radius": (n_p,), "withheld": (n_p,), "stress_measured_pa": (n_p, 6),
        "stress_inferred_pa": (n_p, 6), "stress_true_pa": (n_p, 6), "stress_error_pa": (n_p, 6)}
    np.testing.assert_array_equal(pd_["id"], truth.particle_id)
    np.testing.assert_array_equal(pd_["radius"], truth.radius_m)
    np.testing.assert_array_equal(pd_["withheld"], 0)
    np.testing.assert_array_equal(pd_["stress_measured_pa"], noisy.stress_pa)
    true_stress = stresses_from_forces(truth, truth.force_n)
    np.testing.assert_allclose(pd_["stress_true_pa"], true_stress, rtol=1e-12, atol=1e-9)
    np.testing.assert_array_equal(pd_["stress_error_pa"], pd_["stress_inferred_pa"] - pd_["stress_true_pa"])

    con = read_vtu(out / "contacts.vtu")
    assert con["n_cells"] == n_c and con["n_points"] == n_p + wall.sum()
    np.testing.assert_array_equal(con["points"][:n_p], truth.centre_m)
    np.testing.assert_array_equal(con["points"][n_p:], truth.contact_point_m[wall])
    np.testing.assert_array_equal(con["types"], np.full(n_c, 3))  # VTK_LINE
    np.testing.assert_array_equal(con["offsets"], 2 * np.arange(1, n_c + 1))
    ends = con["connectivity"].reshape(-1, 2)
    np.testing.assert_array_equal(ends[:, 0], truth.contact_p)
    np.testing.assert_array_equal(ends[~wall, 1], truth.contact_q[~wall])
    np.testing.assert_array_equal(ends[wall, 1], n_p + np.arange(wall.sum()))
    cd = con["CellData"]
    assert {k: v.shape for k, v in cd.items()} == {
        "contact": (n_c,), "id_p": (n_c,), "id_q": (n_c,), "wall": (n_c,), "virtual": (n_c,), "normal": (n_c, 3),
        "force_inferred_n": (n_c, 3), "force_true_n": (n_c, 3), "magnitude_error_n": (n_c,),
        "magnitude_error_rel": (n_c,), "angle_error_deg": (n_c,), "zeroed": (n_c,)}
    f, g = cd["force_inferred_n"], cd["force_true_n"]
    np.testing.assert_array_equal(g, truth.force_n)
    np.testing.assert_array_equal(cd["id_p"], truth.particle_id[truth.contact_p])
    np.testing.assert_array_equal(cd["id_q"][~wall], truth.particle_id[truth.contact_q[~wall]])
    np.testing.assert_array_equal(cd["id_q"][wall], -1)
    np.testing.assert_array_equal(cd["wall"], wall)
    np.testing.assert_array_equal(cd["virtual"], 0)
    np.testing.assert_array_equal(cd["normal"], truth.contact_normal)
    # the inferred stresses are K_st f / V of the written inferred forces
    np.testing.assert_allclose(pd_["stress_inferred_pa"], stresses_from_forces(noisy, f), rtol=1e-10, atol=1e-6)
    err = np.linalg.norm(f, axis=1) - np.linalg.norm(g, axis=1)
    np.testing.assert_allclose(cd["magnitude_error_n"], err, rtol=1e-12, atol=1e-15)
    mean = np.linalg.norm(g, axis=1).mean()
    np.testing.assert_allclose(cd["magnitude_error_rel"], err / mean, rtol=1e-12, atol=1e-15)
    # the per-contact errors average to the reported f_e and theta_e
    assert np.abs(cd["magnitude_error_rel"]).mean() == pytest.approx(summary["f_e"], rel=1e-12)
    assert np.nanmean(cd["angle_error_deg"]) == pytest.approx(summary["theta_e_deg"], rel=1e-12)
    cos = np.einsum("ij,ij->i", f, g) / (np.linalg.norm(f, axis=1) * np.linalg.norm(g, axis=1))
    defined = np.isfinite(cd["angle_error_deg"])
    np.testing.assert_allclose(cd["angle_error_deg"][defined], np.degrees(np.arccos(np.clip(cos[defined], -1, 1))),
                               atol=1e-9)
    zeroed = cd["zeroed"].astype(bool)
    has_direction = np.linalg.norm(g, axis=1) > ZERO_FORCE_FRACTION * mean
    assert zeroed.sum() / has_direction.sum() == pytest.approx(summary["zeroed_fraction"], abs=1e-12)
    assert not defined[zeroed].any()

    kind, count, atoms = read_dump(out / "particles.dump")
    assert (kind, count) == ("ATOMS", n_p + wall.sum())
    real = atoms["type"] == 1
    np.testing.assert_array_equal(real, np.arange(count) < n_p)
    np.testing.assert_array_equal(atoms["id"][real], truth.particle_id)
    xyz = np.column_stack([atoms["x"], atoms["y"], atoms["z"]])
    np.testing.assert_allclose(xyz, con["points"], rtol=1e-8)
    np.testing.assert_allclose(atoms["radius"][real], truth.radius_m, rtol=1e-8)
    np.testing.assert_array_equal(atoms["radius"][~real], 0)
    for name, vtk_name in (("stress_measured", "stress_measured_pa"), ("stress_inferred", "stress_inferred_pa"),
                           ("stress_true", "stress_true_pa"), ("stress_error", "stress_error_pa")):
        cols = np.column_stack([atoms[f"{name}_{c}"] for c in ("11", "22", "33", "23", "13", "12")])
        np.testing.assert_allclose(cols[real], pd_[vtk_name], rtol=1e-8, atol=1e-8 * np.abs(pd_[vtk_name]).max())
        assert np.isnan(cols[~real]).all()
    kind, count, bonds = read_dump(out / "contacts.dump")
    assert (kind, count) == ("BONDS", n_c)
    np.testing.assert_array_equal(bonds["ParticleIdentifiers.A"], truth.particle_id[truth.contact_p])
    np.testing.assert_array_equal(bonds["ParticleIdentifiers.B"], atoms["id"][ends[:, 1]])
    for name in ("contact", "id_p", "id_q", "wall", "virtual", "zeroed"):
        np.testing.assert_array_equal(bonds[name], cd[name])
    for name, vtk_name in (("force_inferred", "force_inferred_n"), ("force_true", "force_true_n"),
                           ("normal", "normal")):
        cols = np.column_stack([bonds[f"{name}_{c}"] for c in "xyz"])
        np.testing.assert_allclose(cols, cd[vtk_name], rtol=1e-8, atol=1e-8 * np.abs(cd[vtk_name]).max())
    for name in ("magnitude_error_n", "magnitude_error_rel", "angle_error_deg"):
        np.testing.assert_allclose(bonds[name], cd[name], rtol=1e-8, atol=1e-8 * np.nanmax(np.abs(cd[name])))


def test_infer_measured_export_reads_back(tmp_path):
    from harness.measured.reader import read_measured

    folder = Path(__file__).resolve().parents[1] / "examples" / "measured_example"
    out = tmp_path / "vtk"
    assert main(["infer-measured", str(folder), "--replicates", "2", "--out", str(tmp_path / "inferred"),
                 "--export", str(out), "--no-progress"]) == 0
    data = read_measured(folder)
    ds, unit = data.dataset, data.config.length_unit_m
    parts = read_vtu(out / "particles.vtu")
    np.testing.assert_allclose(parts["points"], ds.centre_m / unit, rtol=1e-12)
    pd_ = parts["PointData"]
    assert set(pd_) == {"id", "radius", "withheld", "stress_measured_pa", "stress_inferred_pa"}
    np.testing.assert_allclose(pd_["radius"], ds.radius_m / unit, rtol=1e-12)
    withheld = np.isnan(ds.stress_pa).any(axis=1)
    assert withheld.any()
    np.testing.assert_array_equal(pd_["withheld"], withheld)
    assert np.isnan(pd_["stress_measured_pa"][withheld]).all()
    cd = read_vtu(out / "contacts.vtu")["CellData"]
    assert set(cd) == {"contact", "id_p", "id_q", "wall", "virtual", "normal", "force_inferred_n",
                       "magnitude_sd_n", "direction_sd_deg"}
    assert all(len(v) == ds.n_contacts for v in cd.values())
    forces = np.loadtxt(tmp_path / "inferred" / "forces.csv", delimiter=",", skiprows=1, usecols=(3, 4, 5, 6, 10))
    np.testing.assert_allclose(cd["force_inferred_n"], forces[:, :3], rtol=1e-12)
    np.testing.assert_allclose(cd["magnitude_sd_n"], forces[:, 4], rtol=1e-12)
    kind, count, atoms = read_dump(out / "particles.dump")
    assert count == ds.n_particles + ds.is_wall_contact.sum()
    np.testing.assert_array_equal(atoms["withheld"][: ds.n_particles], withheld)


def test_force_network_pictures(tmp_path):
    import matplotlib.image as mpimg

    from harness.inference.api import infer
    from harness.report.force_networks import write_force_networks
    from harness.report.readme import force_networks_section

    out = tmp_path / "force_networks"
    record = write_force_networks(out, datasets=[DATASET], seed=3)
    image = mpimg.imread(out / f"{DATASET}.png")
    assert image.ndim == 3 and image.shape[0] > 400 and image[..., :3].std() > 0.05  # drawn, not blank
    again = infer(add_stress_noise(read_dataset(DATASET), 1.0, np.random.default_rng(3)))
    assert record["solves"][DATASET]["f_e"] == pytest.approx(again.metrics["f_e"], rel=1e-6)  # same solve
    ev = again.evaluation
    assert record["config"]["colour_max"] == pytest.approx(np.percentile(ev.contact_arrays()["f_e_norm"], 99), rel=1e-6)
    written = json.loads((out / "provenance.json").read_text())
    assert written["config"]["seed"] == 3 and written["config"]["settings"]["method"] == 3
    assert written["git_commit"] and written["versions"]["numpy"] == np.__version__
    section = "\n".join(force_networks_section(tmp_path))
    assert f"(force_networks/{DATASET}.png)" in section and "seed 3" in section


def test_scenario_point_export(tmp_path, capsys):
    from harness.evaluators.inference import perturbed
    from harness.paths import DEFAULT_SCENARIOS
    from harness.sweep.spec import expand, load_scenario

    from harness.cli.scenarios import select_point

    case = "method=method 1, unit (um), error=V, replicate=1"  # virtual contacts, lengths in um
    argv = ["run", "table07", "--export-point", case, "--export", str(tmp_path / "x"),
            "--cache-dir", str(tmp_path / "cache")]
    assert main(argv) == 0
    assert "(computed, optimal)" in capsys.readouterr().out
    assert main(argv) == 0
    assert "(from the cache, optimal)" in capsys.readouterr().out
    point = select_point(expand(load_scenario(DEFAULT_SCENARIOS / "table07.toml")), case, "table07")
    assert point.replicate == 1 and point.labels["error"] == "V: n_r = 1"
    exact, measured = perturbed(point)
    con = read_vtu(tmp_path / "x" / "contacts.vtu")
    cd = con["CellData"]
    assert con["n_cells"] == measured.n_contacts > exact.n_contacts
    np.testing.assert_array_equal(cd["virtual"], measured.virtual_mask)
    np.testing.assert_array_equal(cd["force_true_n"][measured.virtual_mask], 0)
    np.testing.assert_allclose(con["points"][:exact.n_particles], exact.centre_m, rtol=1e-12)  # back in metres
    parts = read_vtu(tmp_path / "x" / "particles.vtu")["PointData"]
    np.testing.assert_allclose(parts["radius"], exact.radius_m, rtol=1e-12)
    np.testing.assert_allclose(parts["stress_true_pa"], exact.stress_pa, rtol=1e-9, atol=1e-6)
    np.testing.assert_allclose(parts["stress_measured_pa"], exact.stress_pa, rtol=1e-9, atol=1e-6)  # no noise in V
    assert np.isnan(cd["angle_error_deg"][measured.virtual_mask]).all()


def test_export_point_names_the_axes(capsys):
    assert main(["run", "table07", "--export-point", "error=N"]) == 2
    err = capsys.readouterr().err
    assert "14 points match (give method)" in err and "error = no error | N: stress noise" in err
    assert main(["run", "table07", "--export-point", "metod=method 1"]) == 2
    assert "give axis=value pairs" in capsys.readouterr().err
