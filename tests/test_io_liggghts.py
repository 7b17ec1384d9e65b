"""Parsers on real LIGGGHTS output and on broken copies of it."""

import numpy as np
import pytest

from harness.dem.assemble import assemble_stage
from harness.dem.config import DemConfig
from harness.io.liggghts_dump import DumpFormatError, read_dump, read_last_frame
from harness.io.liggghts_log import read_markers, read_thermo

from .datafiles import SMALL_ATOMS, SMALL_CONFIG, SMALL_LOG, SMALL_PAIRS, SMALL_STAGE, SMALL_WALLS, SMALL_WALL_POSITIONS


def test_atom_dump_columns_by_name():
    frames = read_dump(SMALL_ATOMS)
    assert len(frames) == 2  # set-up frame of the settling run and its last step
    last = frames[-1]
    assert last.timestep > frames[0].timestep
    assert last.data.shape == (80, 19)
    np.testing.assert_array_equal(np.sort(last.column("id")), np.arange(1, 81))
    np.testing.assert_allclose(last.column("radius"), 5e-4)
    assert np.all((last.column("z") > 0) & (last.column("z") < 0.006))


def test_local_dumps_have_the_documented_layout():
    pairs = read_last_frame(SMALL_PAIRS)
    assert pairs.columns == tuple(f"c_pgl[{i}]" for i in range(1, 26))
    # force on i points from j to i (repulsive) and the contact point is the midpoint
    ci, cj = pairs.columns_of("c_pgl[1]", "c_pgl[2]", "c_pgl[3]"), pairs.columns_of("c_pgl[4]", "c_pgl[5]", "c_pgl[6]")
    f = pairs.columns_of("c_pgl[10]", "c_pgl[11]", "c_pgl[12]")
    assert np.all(np.einsum("ij,ij->i", f, ci - cj) > 0)
    np.testing.assert_allclose(pairs.columns_of("c_pgl[23]", "c_pgl[24]", "c_pgl[25]"), (ci + cj) / 2, atol=1e-12)
    walls = read_last_frame(SMALL_WALLS)
    assert walls.data.shape[1] == 12
    assert set(walls.column("c_wgl[7]").astype(int)) <= set(range(6))


def test_thermo_table_and_markers():
    table = read_thermo(SMALL_LOG)
    assert {"Step", "KinEng", "ferr", "pos_zhi", "fw_zhi", "coord"} <= set(table.columns)
    assert table["Step"].is_monotonic_increasing
    # the wall moved in from the box edge to its final position
    pos = table["pos_zhi"]
    assert pos.iloc[0] == pytest.approx(0.006, rel=1e-3) and pos.iloc[-1] == pytest.approx(0.00246417804, rel=1e-6)
    kinds = [m[:3] for m in read_markers(SMALL_LOG)]
    assert ["INSERTED", "80"] in [k[:2] for k in kinds] and ["STAGE", "0", "DUMPED"] in kinds


def _broken_copy(tmp_path, source, edit):
    lines = source.read_text().splitlines(keepends=True)
    path = tmp_path / source.name
    path.write_text("".join(edit(lines)))
    return path


def _data_line(lines, k=0):
    """Index of the k-th data row of the first frame."""
    head = next(i for i, line in enumerate(lines) if line.startswith("ITEM: ATOMS") or line.startswith("ITEM: ENTRIES"))
    return head + 1 + k


@pytest.mark.parametrize("source", [SMALL_ATOMS, SMALL_PAIRS])
def test_truncated_file(tmp_path, source):
    path = _broken_copy(tmp_path, source, lambda lines: lines[: len(lines) - 5])
    with pytest.raises(DumpFormatError, match=rf"{path.name}: line \d+: .*announces \d+ rows but has \d+"):
        read_dump(path)


def test_wrong_column_count(tmp_path):
    def edit(lines):
        i = _data_line(lines, 3)
        lines[i] = " ".join(lines[i].split()[:-1]) + "\n"
        return lines

    path = _broken_copy(tmp_path, SMALL_PAIRS, edit)
    line = _data_line(SMALL_PAIRS.read_text().splitlines(), 3) + 1
    with pytest.raises(DumpFormatError, match=rf"pairs.dump: line {line}: 24 columns, the header names 25"):
        read_dump(path)


def test_nan_value(tmp_path):
    def edit(lines):
        i = _data_line(lines, 7)
        fields = lines[i].split()
        fields[4] = "nan"
        lines[i] = " ".join(fields) + "\n"
        return lines

    path = _broken_copy(tmp_path, SMALL_ATOMS, edit)
    line = _data_line(SMALL_ATOMS.read_text().splitlines(), 7) + 1
    with pytest.raises(DumpFormatError, match=rf"atoms.dump: line {line}: NaN or infinite"):
        read_dump(path)


def test_not_a_number(tmp_path):
    def edit(lines):
        i = _data_line(lines, 2)
        lines[i] = lines[i].replace("e-0", "x-0", 1)
        return lines

    path = _broken_copy(tmp_path, SMALL_WALLS, edit)
    with pytest.raises(DumpFormatError, match=r"walls.dump: line \d+: not a number"):
        read_dump(path)


def test_missing_timestep(tmp_path):
    path = _broken_copy(tmp_path, SMALL_ATOMS, lambda lines: [lines[0], "\n", *lines[2:]])
    with pytest.raises(DumpFormatError, match=r"atoms.dump: line 2: the timestep must be an integer"):
        read_dump(path)
    path = _broken_copy(tmp_path, SMALL_ATOMS, lambda lines: lines[2:])
    with pytest.raises(DumpFormatError, match=r"atoms.dump: line 1: expected 'ITEM: TIMESTEP'"):
        read_dump(path)


def test_unknown_atom_id(tmp_path):
    stage = tmp_path / "stage0"
    stage.mkdir()
    for f in (SMALL_ATOMS, SMALL_WALLS):
        (stage / f.name).write_text(f.read_text())
    lines = SMALL_PAIRS.read_text().splitlines(keepends=True)
    last_frame = max(i for i, line in enumerate(lines) if line.startswith("ITEM: ENTRIES"))
    fields = lines[last_frame + 5].split()
    fields[6] = "999"
    lines[last_frame + 5] = " ".join(fields) + "\n"
    (stage / "pairs.dump").write_text("".join(lines))
    with pytest.raises(DumpFormatError, match=rf"pairs.dump: line {last_frame + 6}: atom id 999 is not an atom"):
        assemble_stage(stage, DemConfig(**SMALL_CONFIG), SMALL_WALL_POSITIONS, {})


def test_missing_file_names_the_path(tmp_path):
    with pytest.raises(DumpFormatError, match="no such dump file"):
        read_dump(tmp_path / "atoms.dump")
    with pytest.raises(DumpFormatError, match="no such dump file"):
        assemble_stage(tmp_path, DemConfig(**SMALL_CONFIG), {}, {})


def test_small_stage_assembles_into_a_static_packing():
    from harness.dem.assemble import atom_force_mismatch
    from harness.mechanics.equilibrium import equilibrium_report

    ds = assemble_stage(SMALL_STAGE, DemConfig(**SMALL_CONFIG), SMALL_WALL_POSITIONS, {})
    assert ds.n_particles == 80
    rep = equilibrium_report(ds)
    assert rep.equilibrium_residual < 1e-10
    # the summed dumped contact forces equal LIGGGHTS's own per-atom forces
    assert atom_force_mismatch(SMALL_STAGE, ds) < 1e-9
    # normals point into p and forces are repulsive
    assert np.all(np.einsum("ij,ij->i", ds.force_n, ds.contact_normal) > 0)
    # for equal radii the middle of the overlap is the midpoint LIGGGHTS dumps
    pairs = read_last_frame(SMALL_PAIRS)
    pair = ds.contact_q >= 0
    np.testing.assert_allclose(ds.contact_point_m[pair], pairs.columns_of("c_pgl[23]", "c_pgl[24]", "c_pgl[25]"),
                               rtol=0, atol=1e-15)
