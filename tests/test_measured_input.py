"""Measured-data input: every validation case fed a broken folder, checked by its message."""

import shutil
from pathlib import Path

import numpy as np
import pandas as pd
import pytest

from harness.cli.main import main
from harness.measured import MeasuredDataError, read_measured

EXAMPLE = Path(__file__).resolve().parents[1] / "examples" / "measured_example"


@pytest.fixture
def folder(tmp_path):
    out = tmp_path / "m"
    shutil.copytree(EXAMPLE, out, ignore=shutil.ignore_patterns("*.py", "inferred"))
    return out


def edit(folder: Path, table: str, fn) -> None:
    """Rewrite folder/<table>.csv with fn(frame) (fn may edit the frame in place and return None)."""
    path = folder / f"{table}.csv"
    frame = pd.read_csv(path, dtype=str, keep_default_na=False)
    edited = fn(frame)
    (frame if edited is None else edited).to_csv(path, index=False)


def setcell(folder, table, row, col, value):
    def fn(f):
        f.loc[row, col] = value
    edit(folder, table, fn)


def toml_replace(folder, old, new):
    p = folder / "measured.toml"
    text = p.read_text()
    assert old in text
    p.write_text(text.replace(old, new))


# one broken cell each: (table, row, column, value, the message it must give)
BROKEN_CELLS = {
    "unknown_body": ("contacts", 4, "body2", "9999",
                     r"contacts.csv, line 6 \(contact id '5'\): body2 = '9999' is neither a particle id nor a wall name"),
    "duplicate_particle_id": ("particles", 5, "id", "1",
                              r"particles.csv, line 7 \(particle id 1\): duplicate particle id 1 \(first at line 2\)"),
    "non_integer_particle_id": ("particles", 2, "id", "3.5", r"line 4: particle id 3.5 is not an integer"),
    "duplicate_contact_id": ("contacts", 9, "id", "3",
                             r"contacts.csv, line 11 \(contact id '3'\): duplicate contact id '3'"),
    "blank_outside_stress_columns": ("particles", 3, "x", "",
                                     r"particles.csv, line 5 \(particle id 4\): column 'x': blank or NaN"),
    "nan_in_contacts": ("contacts", 0, "nz", "nan",
                        r"contacts.csv, line 2 \(contact id '1'\): column 'nz': blank or NaN"),
    "infinite_value": ("particles", 1, "s33", "inf", r"line 3 \(particle id 2\): column 's33': infinite value"),
    "non_numeric_cell": ("contacts", 7, "y", "1,5",
                         r"contacts.csv, line 9 \(contact id '8'\): column 'y': '1,5' is not a number"),
}


@pytest.mark.parametrize("table, row, column, value, message", BROKEN_CELLS.values(), ids=BROKEN_CELLS.keys())
def test_broken_cell(folder, table, row, column, value, message):
    setcell(folder, table, row, column, value)
    with pytest.raises(MeasuredDataError, match=message):
        read_measured(folder)


def test_example_reads(folder):
    md = read_measured(folder)
    assert md.dataset.n_particles == 80 and md.dataset.n_contacts == 240
    assert md.n_missing_stresses == 8
    assert md.dataset.force_n is None
    assert md.config.youngs_modulus_pa == pytest.approx(1e9)
    assert any("no contact" in w and "73" in w for w in md.warnings)


def test_misspelled_required_column(folder):
    path = folder / "particles.csv"
    path.write_text(path.read_text().replace("s22", "s_22", 1))
    with pytest.raises(MeasuredDataError, match=r"particles.csv: missing column 's22' \(did you mean 's_22'\?\)"):
        read_measured(folder)


def test_missing_size_column(folder):
    edit(folder, "particles", lambda f: f.drop(columns=["volume"]).rename(columns={"radius": "raduis"}))
    with pytest.raises(MeasuredDataError, match=r"needs a 'radius' or a 'volume' column \(did you mean 'raduis'\?\)"):
        read_measured(folder)


def test_misspelled_optional_column(folder):
    edit(folder, "contacts", lambda f: f.assign(muu=0.3))
    with pytest.raises(MeasuredDataError, match=r"contacts.csv: unknown column 'muu' \(did you mean 'mu'\?\)"):
        read_measured(folder)


def test_unknown_wall_name_suggests(folder):
    wall_row = pd.read_csv(folder / "contacts.csv", dtype=str).query("body2 == 'zhi'").index[0]
    setcell(folder, "contacts", wall_row, "body2", "zhii")
    with pytest.raises(MeasuredDataError, match=r"body2 = 'zhii' is neither .* \(did you mean 'zhi'\?\)"):
        read_measured(folder)


def test_duplicate_contact(folder):
    def dup(f):
        row = f.iloc[[0]].copy()
        row["id"] = "extra"
        row[["body1", "body2"]] = row[["body2", "body1"]].to_numpy()  # same pair, reversed
        return pd.concat([f, row], ignore_index=True)
    edit(folder, "contacts", dup)
    with pytest.raises(MeasuredDataError, match=r"line 242 \(contact id 'extra'\): duplicate contact between "
                                               r"particles \d+ and \d+ \(already contact id '1'\)"):
        read_measured(folder)


def test_blank_stress_is_missing(folder):
    setcell(folder, "particles", 0, "s11", "")
    md = read_measured(folder)
    assert np.isnan(md.dataset.stress_pa[0]).all() and md.n_missing_stresses == 9
    assert any("1 of the 6 stress components are blank" in w for w in md.warnings)


def test_contact_point_far_from_surfaces(folder):
    f = pd.read_csv(folder / "contacts.csv", dtype=str)
    setcell(folder, "contacts", 2, "x", str(float(f.loc[2, "x"]) + 0.4))  # 0.4 mm = 0.8 radii
    with pytest.raises(MeasuredDataError, match=r"line 4 \(contact id '3'\): contact point is 0.\d+ radii from the "
                                               r"surface of particle \d+ \(tolerance 0.25"):
        read_measured(folder)


def test_zero_length_normal(folder):
    for c in ("nx", "ny", "nz"):
        setcell(folder, "contacts", 6, c, "0")
    with pytest.raises(MeasuredDataError, match=r"line 8 \(contact id '7'\): zero-length normal"):
        read_measured(folder)


def test_normal_into_the_wrong_body(folder):
    for c in ("nx", "ny", "nz"):
        f = pd.read_csv(folder / "contacts.csv", dtype=str)
        setcell(folder, "contacts", 0, c, str(-float(f.loc[0, c])))
    with pytest.raises(MeasuredDataError, match=r"line 2 \(contact id '1'\): the normal points into body2"):
        read_measured(folder)


def test_unknown_unit(folder):
    toml_replace(folder, 'length = "mm"', 'length = "mms"')
    with pytest.raises(MeasuredDataError, match=r"measured.toml: \[units\] length: length unit 'mms' is not "
                                               r"understood \(did you mean 'mm'\?\)"):
        read_measured(folder)


def test_quantity_with_unknown_unit(folder):
    toml_replace(folder, "youngs_modulus = 1000.0", 'youngs_modulus = "1 Gpa"')
    with pytest.raises(MeasuredDataError, match=r"youngs_modulus: stress unit 'Gpa' is not understood "
                                               r"\(did you mean 'GPa'\?\)"):
        read_measured(folder)


def test_quantity_with_unit(folder):
    toml_replace(folder, "youngs_modulus = 1000.0", 'youngs_modulus = "1 GPa"')
    assert read_measured(folder).config.youngs_modulus_pa == pytest.approx(1e9)


def test_misspelled_config_key(folder):
    toml_replace(folder, "poisson_ratio", "poison_ratio")
    with pytest.raises(MeasuredDataError, match=r"\[material\] unknown key 'poison_ratio' \(did you mean "
                                               r"'poisson_ratio'\?\)"):
        read_measured(folder)


def test_missing_config(folder):
    (folder / "measured.toml").unlink()
    with pytest.raises(MeasuredDataError, match="measured.toml: the file of constants and units is missing"):
        read_measured(folder)


def test_missing_table_suggests(folder):
    (folder / "contacts.csv").rename(folder / "contact.csv")
    with pytest.raises(MeasuredDataError, match=r"contacts.csv or contacts.parquet is missing \(did you mean "
                                               r"'contact.csv'\?\)"):
        read_measured(folder)


def test_both_formats_present(folder):
    pd.read_csv(folder / "walls.csv").to_parquet(folder / "walls.parquet")
    with pytest.raises(MeasuredDataError, match="both walls.csv and walls.parquet exist"):
        read_measured(folder)


def test_parquet_tables(folder):
    for t in ("particles", "contacts", "walls"):
        pd.read_csv(folder / f"{t}.csv", keep_default_na=True).to_parquet(folder / f"{t}.parquet")
        (folder / f"{t}.csv").unlink()
    a, b = read_measured(folder).dataset, read_measured(EXAMPLE).dataset
    np.testing.assert_array_equal(a.contact_p, b.contact_p)
    np.testing.assert_allclose(a.stress_pa, b.stress_pa)


def test_parquet_row_numbers(folder):
    frame = pd.read_csv(folder / "particles.csv")
    frame.loc[2, "y"] = np.inf
    frame.to_parquet(folder / "particles.parquet")
    (folder / "particles.csv").unlink()
    with pytest.raises(MeasuredDataError, match=r"particles.parquet, row 3 \(particle id 3\): column 'y': infinite"):
        read_measured(folder)


def test_wall_as_body1_is_swapped(folder):
    f = pd.read_csv(folder / "contacts.csv", dtype=str)
    row = f.index[f["body2"] == "zhi"][0]
    before = read_measured(folder).dataset

    def swap(g):
        g.loc[row, ["body1", "body2"]] = [g.loc[row, "body2"], g.loc[row, "body1"]]
        for c in ("nx", "ny", "nz"):  # the normal now points into body1 = the wall
            g.loc[row, c] = str(-float(g.loc[row, c]))
        return g
    edit(folder, "contacts", swap)
    after = read_measured(folder).dataset
    np.testing.assert_array_equal(after.contact_p, before.contact_p)
    np.testing.assert_allclose(after.contact_normal, before.contact_normal)


# ---- tiny inline folders: topology warnings, optional normals -------------------------

TOML = """[units]
length = "mm"
stress = "kPa"
[material]
youngs_modulus = "1 GPa"
friction_particle_particle = 0.5
"""


def tiny(tmp_path, particles: str, contacts: str) -> Path:
    d = tmp_path / "tiny"
    d.mkdir()
    (d / "measured.toml").write_text(TOML)
    (d / "particles.csv").write_text("id,x,y,z,radius,s11,s22,s33,s23,s13,s12\n" + particles)
    (d / "contacts.csv").write_text("id,body1,body2,x,y,z\n" + contacts)
    return d


def test_disconnected_clusters_and_lonely_particles_warn(tmp_path):
    stress = ",-1,-1,-1,0,0,0\n"
    parts = "".join(f"{i},{x},0,0,0.5{stress}" for i, x in ((1, 0), (2, 1), (3, 5), (4, 6), (5, 10), (6, 11), (7, 20)))
    contacts = "a,1,2,0.5,0,0\nb,3,4,5.5,0,0\nc,5,6,10.5,0,0\n"
    md = read_measured(tiny(tmp_path, parts, contacts))
    assert any("3 separate clusters" in w for w in md.warnings)
    assert any("1 particle(s) have no contact (ids 7)" in w for w in md.warnings)
    # default normals: along the line of centres, into body1
    np.testing.assert_allclose(md.dataset.contact_normal[0], [-1, 0, 0])
    assert md.config.stress_unit_pa == 1e3 and md.dataset.stress_pa[0, 0] == -1e3


def test_wall_contact_needs_walls_table(tmp_path):
    d = tiny(tmp_path, "1,0,0,0,0.5,-1,-1,-1,0,0,0\n", "a,1,floor,0,0,-0.5\n")
    with pytest.raises(MeasuredDataError, match=r"body2 = 'floor' is neither a particle id nor a wall name "
                                               r"\(no walls table"):
        read_measured(d)


def test_cli_shows_message_without_traceback(folder, capsys):
    setcell(folder, "contacts", 4, "body2", "9999")
    assert main(["infer-measured", str(folder), "--replicates", "0"]) == 2
    err = capsys.readouterr().err
    assert "harness infer-measured: error:" in err and "body2 = '9999'" in err and "Traceback" not in err


def test_empty_contacts_table(folder):
    (folder / "contacts.csv").write_text("id,body1,body2,x,y,z\n")
    with pytest.raises(MeasuredDataError, match="contacts.csv: no contacts"):
        read_measured(folder)


def test_all_stresses_blank(folder):
    edit(folder, "particles", lambda f: f.assign(s11=""))
    with pytest.raises(MeasuredDataError, match="every particle's stress is blank"):
        read_measured(folder)


def _radius_times(folder: Path, factor: float, drop_volume: bool = False) -> None:
    def fn(f):
        f["radius"] = (f["radius"].astype(float) * factor).astype(str)
        return f.drop(columns="volume") if drop_volume else f
    edit(folder, "particles", fn)


def test_radius_in_micrometres_against_volume_names_the_units(folder):
    _radius_times(folder, 1000.0)  # 0.5 mm written as 500 (um) in a folder whose length unit is mm
    with pytest.raises(MeasuredDataError, match=r"particles.csv: radius and volume disagree for 80 of 80 particles.*"
                                               r"radii look 1000 times too large for the volumes: likely radii in um "
                                               r"with volumes in mm\^3"):
        read_measured(folder)


def test_radius_in_micrometres_without_volume_names_the_units(folder):
    _radius_times(folder, 1000.0, drop_volume=True)
    with pytest.raises(MeasuredDataError, match=r"contacts.csv: 240 of 240 contact points are off the particles' "
                                               r"surfaces.*radii look 1000 times too large for the positions: likely "
                                               r"radii in um with positions in mm"):
        read_measured(folder)


def test_radius_in_metres_with_positions_in_millimetres(folder):
    _radius_times(folder, 1e-3, drop_volume=True)  # radii 1000 times too small
    with pytest.raises(MeasuredDataError, match=r"radii look 1000 times too small for the positions: likely radii "
                                               r"in m with positions in mm"):
        read_measured(folder)


def test_one_grain_with_its_own_volume_is_a_warning(folder):
    setcell(folder, "particles", 4, "volume", "2.0")  # a 0.5 mm sphere has 0.524 mm^3
    md = read_measured(folder)
    assert any("line 6 (particle id 5): volume is 3.82 times the sphere volume of its radius (1 such particle(s))"
               in w for w in md.warnings)
