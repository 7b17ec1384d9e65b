"""Table IV and Fig. 3 from the shipped datasets."""

from harness.analysis.dem_statistics import fig03_curves, table04
from harness.analysis.dem_protocols import PUBLISHED, paper_table_iv
from harness.files import read_toml


def test_table04_stands_beside_the_papers_numbers():
    table = table04()
    published = read_toml(PUBLISHED, "published values")["table_IV"]
    assert len(table) == 6
    row = table[(table["geometry"] == "triaxial") & (table["pressure_mpa"] == 1.0)].iloc[0]
    assert [row["paper_std_normalised_force"], row["paper_std_normalised_von_mises"],
            row["paper_mean_coordination"]] == published["triaxial_1p0MPa"]
    assert paper_table_iv()[("uniaxial", 5e5)] == published["uniaxial_0p5MPa"]
    assert (table["std_normalised_force"] > 0).all()


def test_fig03_curves_reach_the_target_stress():
    curves = fig03_curves()
    for geometry, g in curves.groupby("geometry"):
        assert g["strain"].iloc[-1] > 0.1  # compressed from the loose insertion
        assert abs(g["stress_pa"].iloc[-1] - 1e6) < 1e4, geometry  # the 1 MPa run ends at its target
