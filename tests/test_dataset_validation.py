"""The validating dataset reader: broken copies of a shipped dataset, each with the message it must give.

The first fourteen cases are the ones of issue 12 (a new user's mistakes, tried on
``datasets/uniaxial_E1GPa_P0.1MPa``); the rest cover every other rule of the schema.
Each message names the file, the row (and the contact or particle), the column and the rule.
"""

from __future__ import annotations

import json
import re
import shutil
import subprocess
import sys
from pathlib import Path

import numpy as np
import pandas as pd
import pytest

from harness.data.dataset import Dataset, DatasetError
from harness.data.schema import SCHEMA, STRESS_COLUMNS, schema_markdown
from harness.errors import UserError
from harness.measured.errors import MeasuredDataError
from harness.measured.reader import read_measured

REPO = Path(__file__).resolve().parents[1]
SOURCE = REPO / "datasets" / "uniaxial_E1GPa_P0.1MPa"
EXAMPLE = REPO / "examples" / "measured_example"


@pytest.fixture(scope="module")
def original() -> Dataset:
    return Dataset.load(SOURCE)


@pytest.fixture
def copy(tmp_path, original) -> Path:
    """The shipped dataset with every column written out (the shipped files leave out the
    derivable ones; tests/test_dataset_encoding.py covers those)."""
    return original.save(tmp_path / SOURCE.name)


def edit(folder: Path, table: str, change) -> None:
    """Rewrite folder/<table>.parquet after ``change(frame)`` (which edits in place or returns a frame)."""
    path = folder / f"{table}.parquet"
    frame = pd.read_parquet(path)
    out = change(frame)
    (frame if out is None else out).to_parquet(path, index=False)


def pair_row(folder: Path, k: int = 0) -> tuple[int, pd.Series]:
    """The k-th particle-pair contact row: (0-based row, row)."""
    c = pd.read_parquet(folder / "contacts.parquet")
    r = int(np.flatnonzero(c["q"].to_numpy() >= 0)[k])
    return r, c.iloc[r]


def _truncate(folder):
    path = folder / "contacts.parquet"
    path.write_bytes(path.read_bytes()[: path.stat().st_size // 2])


def _set(table, column, row, value):
    def change(f):
        f.loc[row, column] = value
    return change


def _self_contact(folder):
    r, c = pair_row(folder)
    edit(folder, "contacts", _set("contacts", "q", r, int(c["p"])))
    return r, c.replace(c["q"], c["p"])


def _duplicate_id(folder):
    def change(f):
        f.loc[5, "id"] = f.loc[2, "id"]
    edit(folder, "particles", change)


def _strings(folder):
    edit(folder, "particles", lambda f: f.assign(radius=f["radius"].astype(str)))


def _flip_normal(folder):
    r, c = pair_row(folder, 3)

    def change(f):
        f.loc[r, ["nx", "ny", "nz"]] = -f.loc[r, ["nx", "ny", "nz"]].to_numpy(float)
    edit(folder, "contacts", change)
    return r, c


def _write_json(text):
    def apply(folder):
        (folder / "dataset.json").write_text(text)
    return apply


def _drop_meta(key):
    def apply(folder):
        meta = json.loads((folder / "dataset.json").read_text())
        del meta["materials"][key]
        (folder / "dataset.json").write_text(json.dumps(meta))
    return apply


def _meta(**changes):
    def apply(folder):
        meta = json.loads((folder / "dataset.json").read_text())
        meta.update(changes)
        (folder / "dataset.json").write_text(json.dumps(meta))
    return apply


def _negate(table, columns):
    def apply(folder):
        edit(folder, table, lambda f: f.assign(**{c: -f[c] for c in columns}))
    return apply


def _to_csv(folder, table, change=None):
    path = folder / f"{table}.parquet"
    frame = pd.read_parquet(path)
    path.unlink()
    text = frame.to_csv(index=False)
    (folder / f"{table}.csv").write_text(change(text) if change else text)


def _uncounted(corrupt):
    """The corruption applied to a copy whose dataset.json has no counts (so the row-level rule is reached)."""
    def apply(folder):
        meta = json.loads((folder / "dataset.json").read_text())
        meta.pop("counts", None)
        (folder / "dataset.json").write_text(json.dumps(meta))
        return corrupt(folder)
    return apply


def _repeat_column(folder):
    import pyarrow as pa
    import pyarrow.parquet as pq

    path = folder / "particles.parquet"
    table = pq.read_table(path)
    pq.write_table(pa.Table.from_arrays([*table.columns, table.column("id")], names=[*table.column_names, "id"]), path)


def _cut_line_101(text: str) -> str:
    """The first 100 rows whole, then row 101 cut after its x (a file cut short mid-line)."""
    lines = text.splitlines(keepends=True)
    return "".join(lines[:101]) + ",".join(lines[101].split(",")[:2])


def _far_point(folder):
    r, c = pair_row(folder, 1)
    edit(folder, "contacts", _set("contacts", "x", r, float(c["x"]) + 5e-3))  # 5 mm: ~7 radii away
    return r, c


def _unit(folder):
    r, c = pair_row(folder, 2)

    def change(f):
        f.loc[r, ["nx", "ny", "nz"]] = 0.5 * f.loc[r, ["nx", "ny", "nz"]].to_numpy(float)
    edit(folder, "contacts", change)
    return r, c


def _unknown_wall(folder):
    c = pd.read_parquet(folder / "contacts.parquet")
    r = int(np.flatnonzero(c["q"].to_numpy() < 0)[0])
    edit(folder, "contacts", _set("contacts", "wall", r, "zhigh"))
    return r, c.iloc[r]


def _coincident_centres(folder):
    """Particle q of a pair contact moved onto p's centre, in a file without normals."""
    r, c = pair_row(folder, 5)
    edit(folder, "contacts", lambda f: f.drop(columns=["nx", "ny", "nz"]))

    def change(f):
        at_p, at_q = f.index[f["id"] == c["p"]][0], f.index[f["id"] == c["q"]][0]
        f.loc[at_q, ["x", "y", "z"]] = f.loc[at_p, ["x", "y", "z"]].to_numpy(float)
    edit(folder, "particles", change)
    return r, c


def _duplicate_contact(folder):
    def change(f):
        return pd.concat([f, f.iloc[[7]]], ignore_index=True)
    edit(folder, "contacts", change)
    meta = json.loads((folder / "dataset.json").read_text())
    meta.get("counts", {}).pop("contacts", None)  # counted as written: the row itself is the mistake
    (folder / "dataset.json").write_text(json.dumps(meta))


P = r"particles\.parquet, row 3 \(particle id \d+\)"
C = r"contacts\.parquet, row {row} \(contact p={p}, q={q}\)"

# (id, corruption, expected message as a regex; "{row} {p} {q}" filled in from the corrupted row)
CASES = [
    # -- the fourteen copies of issue 12
    ("missing folder", lambda f: shutil.rmtree(f), r"not a dataset folder \(no such folder\)"),
    ("truncated parquet", _truncate, r"contacts\.parquet: cannot be read as Parquet \(truncated or not a Parquet file\?\)"),
    ("invalid json", _write_json('{"name": "x", "materials": {"youngs_modulus_pa": 1e9,'),
     r"dataset\.json, line 1 column \d+: not valid JSON"),
    ("missing column", lambda f: edit(f, "contacts", lambda c: c.drop(columns="nz")),
     r"contacts\.parquet: missing column 'nz'; give all of nx, ny, nz or none of them \(then they are derived"),
    ("nan centre", lambda f: edit(f, "particles", _set("particles", "y", 2, np.nan)),
     P + r": column 'y': missing or NaN value"),
    ("negative radius", lambda f: edit(f, "particles", _set("particles", "radius", 2, -3e-4)),
     P + r": column 'radius': -0\.0003 m; a radius must be > 0"),
    ("zero normal", lambda f: edit(f, "contacts", _set("contacts", "nx", 4, 0.0)) or edit(
        f, "contacts", _set("contacts", "ny", 4, 0.0)) or edit(f, "contacts", _set("contacts", "nz", 4, 0.0)),
     r"contacts\.parquet, row 5 \(contact p=\d+, q=-?\d+\): zero-length normal \(nx, ny, nz\)"),
    ("negative friction", lambda f: edit(f, "contacts", _set("contacts", "mu", 9, -0.4)),
     r"contacts\.parquet, row 10 \(contact p=\d+, q=-?\d+\): column 'mu': -0\.4; a friction coefficient must be in \[0, inf\)"),
    ("self contact", _self_contact, C + r": columns 'p', 'q': a contact of particle {p} with itself"),
    ("infinite stress", lambda f: edit(f, "particles", _set("particles", "s22", 2, np.inf)),
     P + r": column 's22': infinite value inf"),
    ("numbers as strings", _strings, r"particles\.parquet: column 'radius' is stored as \w+, not as numbers "
                                     r"\(float64, m\)"),
    ("normal into q", _flip_normal, C + r": normal \(nx, ny, nz\) does not point into p \(from q towards p\)"),
    ("duplicate particle id", _duplicate_id, r"particles\.parquet, row 6 \(particle id \d+\): duplicate particle id "
                                             r"\d+ \(first at row 3\)"),
    ("unknown body", lambda f: edit(f, "contacts", _set("contacts", "p", 3, 12345)),
     r"contacts\.parquet, row 4 \(contact p=12345, q=-?\d+\): column 'p': 12345 is not a particle id of particles\.parquet"),
    # -- every other rule
    ("missing required column", lambda f: edit(f, "contacts", lambda c: c.drop(columns="mu")),
     r"contacts\.parquet: missing column 'mu'; the contacts table needs p, q, wall, mu$"),
    ("one stress missing", lambda f: edit(f, "particles", lambda c: c.drop(columns="s13")),
     r"particles\.parquet: missing column 's13'; give all of s11, s22, s33, s23, s13, s12 or none of them"),
    ("no stresses, no forces", lambda f: edit(f, "particles", lambda c: c.drop(columns=list(STRESS_COLUMNS))) or edit(
        f, "contacts", lambda c: c.drop(columns=["fx", "fy", "fz"])),
     r"particles\.parquet: no stresses \(s11, s22, s33, s23, s13, s12\), and no forces \(fx, fy, fz\) in "
     r"contacts\.parquet to derive them from"),
    ("coincident centres, no normals", _coincident_centres,
     r"contacts\.parquet, row {row} \(contact p={p}, q={q}\): no normal \(nx, ny, nz\) in the file, and the "
     r"centres of p and q give none \(they coincide\)"),
    ("incomplete json", _drop_meta("youngs_modulus_pa"),
     r"dataset\.json: key 'materials\.youngs_modulus_pa' is missing \(number, Pa; finite, > 0\)"),
    ("json not an object", _write_json("[1, 2]\n"), r"dataset\.json: must hold a JSON object"),
    ("newer format", _meta(format_version=7), r"dataset\.json: key 'format_version' = 7 breaks the rule: integer, <= 1"),
    ("zero volume", lambda f: edit(f, "particles", _set("particles", "volume", 2, 0.0)),
     P + r": column 'volume': 0\.0 m³; a volume must be > 0"),
    ("non-unit normal", _unit, C + r": normal \(nx, ny, nz\) has length 0\.5; it must be a unit vector"),
    ("far contact point", _far_point, C + r": contact point \(x, y, z\) is [\d.]+ radii from the surface of particle "
                                          r"p = {p} \(tolerance 0\.75 radii\)"),
    ("unknown wall", _unknown_wall, C + r": column 'wall': 'zhigh' is not a wall \(did you mean 'zhi'\?\) "
                                        r"\(walls: xlo, xhi, ylo, yhi, zlo, zhi\)"),
    ("wall for a pair", lambda f: edit(f, "contacts", lambda c: c.assign(wall=np.where(c["q"] >= 0, "xlo", c["wall"]))),
     r"contacts\.parquet, row \d+ \(contact p=\d+, q=\d+\): column 'wall': 'xlo' given for a particle pair"),
    ("q below -1", lambda f: edit(f, "contacts", _set("contacts", "q", 0, -7)),
     r"contacts\.parquet, row 1 \(contact p=\d+, q=-7\): column 'q': -7 is neither a particle id nor -1"),
    ("duplicate contact", _duplicate_contact,
     r"contacts\.parquet, row \d+ \(contact p=\d+, q=-?\d+\): a second contact between the same bodies \(first at row 8\)"),
    ("empty contacts", _uncounted(lambda f: edit(f, "contacts", lambda c: c.iloc[:0])),
     r"contacts\.parquet: no contacts \(the table has no rows\); nothing to infer"),
    ("empty particles", _uncounted(lambda f: edit(f, "particles", lambda c: c.iloc[:0])),
     r"particles\.parquet: no particles"),
    ("counts", _meta(counts={"contacts": 2000}),
     r"contacts\.parquet: 1581 rows, but dataset\.json says counts\.contacts = 2000"),
    ("non-integer id", lambda f: edit(f, "particles", lambda p: p.assign(id=p["id"] + 0.5)),
     r"particles\.parquet, row 1: column 'id': 1\.5 is not an integer"),
    ("half a force", lambda f: edit(f, "contacts", lambda c: c.drop(columns=["fy", "fz"])),
     r"contacts\.parquet: give all of fx, fy, fz or none of them \(found fx\)"),
    ("misspelt column", lambda f: edit(f, "contacts", lambda c: c.rename(columns={"virtual": "virtal"}) if "virtual"
                                       in c else c.assign(virtal=False)),
     r"contacts\.parquet: unknown column 'virtal' \(did you mean 'virtual'\?\)"),
    ("repeated column", _repeat_column, r"particles\.parquet: column 'id' appears twice"),
    ("walls missing", lambda f: (f / "walls.parquet").unlink(),
     r"walls\.parquet is missing \(or empty\), but contacts\.parquet has \d+ wall contacts"),
    ("truncated csv", _uncounted(lambda f: _to_csv(f, "particles", _cut_line_101)),
     r"particles\.csv, line 102 \(particle id \d+\): column 'y': blank or NaN value"),
    ("truncated, counted", lambda f: _to_csv(f, "particles", lambda t: "".join(t.splitlines(keepends=True)[:300])),
     r"particles\.csv: 299 rows, but dataset\.json says counts\.particles = 591 \(a truncated"),
    ("csv text cell", lambda f: _to_csv(f, "contacts", lambda t: t.replace("0.4", "0.4x", 1)),
     r"contacts\.csv, line \d+ \(contact p=\d+, q=\d+\): column 'mu': '0\.4x' is not a number"),
    # -- magnitudes, ground truth, virtual flags (issue 24)
    ("force of 1e300", lambda f: edit(f, "contacts", _set("contacts", "fx", 4, 1e300)),
     r"contacts\.parquet, row 5 \(contact p=\d+, q=-?\d+\): columns 'fx', 'fy', 'fz': \|f_i\| = 1e\+300 N, more than "
     r"1e\+12 Pa on the cross-section of p"),
    ("stress of 1e300", lambda f: edit(f, "particles", _set("particles", "s12", 2, -1e300)),
     P + r": stress 1e\+300 Pa: more than 1e\+12 Pa in magnitude"),
    ("all forces zero", lambda f: edit(f, "contacts", lambda c: c.assign(fx=0.0, fy=0.0, fz=0.0)),
     r"contacts\.parquet: every contact force \(fx, fy, fz\) is 0: a ground-truth dataset needs the forces"),
    ("virtual but loaded", lambda f: edit(f, "contacts", lambda c: c.assign(virtual=np.arange(len(c)) == 3)),
     r"contacts\.parquet, row 4 \(contact p=\d+, q=-?\d+\): column 'virtual' is true, but the contact carries a "
     r"force \(\|f_i\| = [\d.e+-]+ N\)"),
    ("misspelt extra column", lambda f: edit(f, "contacts", lambda c: c.assign(fxx=c["fx"])),
     r"contacts\.parquet: unknown column 'fxx' \(did you mean 'fx'\?\)"),
    # -- sign convention (issue 14, item 2)
    ("compression positive", _negate("particles", ["s11", "s22", "s33", "s23", "s13", "s12"]),
     r"particles\.parquet: the stresses are mostly tensile \(s11 \+ s22 \+ s33 > 0 for (\d+) of \1 particles.*"
     r"tension positive"),
    ("force on q by p", _negate("contacts", ["fx", "fy", "fz"]),
     r"contacts\.parquet: most contact forces are attractive \(f \. n < 0 for 1581 of 1581 contacts\).*"
     r"the force on p by q"),
]


@pytest.mark.parametrize("corrupt, expected", [c[1:] for c in CASES], ids=[c[0] for c in CASES])
def test_each_broken_copy_is_named(copy, corrupt, expected):
    found = corrupt(copy)
    if found is not None:  # the corrupted row: fill in where the message must point
        r, row = found
        expected = expected.format(row=r + 1, p=int(row["p"]), q=int(row["q"]))
    with pytest.raises(DatasetError) as err:  # a UserError: exit code 2, no traceback
        Dataset.load(copy)
    assert isinstance(err.value, UserError)
    message = str(err.value)
    assert re.search(expected, message), message
    assert str(copy) in message and "\n" not in message


def test_every_shipped_dataset_is_valid():
    for folder in sorted((REPO / "datasets").iterdir()):
        if (folder / "dataset.json").is_file():
            ds = Dataset.load(folder)
            assert ds.n_contacts > 0 and np.isfinite(ds.stress_pa).all()


def test_csv_tables_are_read_like_parquet(copy, original):
    for table in ("particles", "contacts", "walls"):
        _to_csv(copy, table)
    back = Dataset.load(copy)
    np.testing.assert_allclose(back.centre_m, original.centre_m, rtol=1e-15)
    np.testing.assert_array_equal(back.contact_q, original.contact_q)
    np.testing.assert_array_equal(back.contact_wall, original.contact_wall)
    np.testing.assert_allclose(back.force_n, original.force_n, rtol=1e-15)


def test_save_then_load_round_trips_the_counts(tmp_path, original):
    folder = original.save(tmp_path / "again")
    meta = json.loads((folder / "dataset.json").read_text())
    assert meta["counts"] == {"particles": 591, "contacts": 1581, "walls": 6}
    assert Dataset.load(folder).meta == original.meta


def test_readme_table_is_the_schema():
    readme = (REPO / "README.md").read_text()
    assert schema_markdown() in readme
    for columns in SCHEMA.values():
        assert all(c.dtype in ("int64", "float64", "string", "bool") for c in columns)


def test_cli_stops_with_exit_2_and_solves_nothing(copy):
    edit(copy, "contacts", _set("contacts", "mu", 0, -1.0))
    out = subprocess.run([sys.executable, "-m", "harness.cli.main", "infer", str(copy), "--json"], cwd=REPO,
                         capture_output=True, text=True)
    assert out.returncode == 2, out.stderr
    assert "Traceback" not in out.stderr and out.stdout == ""
    assert "contacts.parquet, row 1" in out.stderr and "column 'mu'" in out.stderr


# ---- measured data in the other sign convention (issue 14, item 2) -------------------------

def test_measured_data_with_compression_positive_stresses_stop(tmp_path):
    folder = tmp_path / "negated"
    shutil.copytree(EXAMPLE, folder)
    frame = pd.read_csv(folder / "particles.csv", dtype=str, keep_default_na=False)
    for c in ("s11", "s22", "s33", "s23", "s13", "s12"):
        frame[c] = [("-" + v).replace("--", "") if v else v for v in frame[c]]
    frame.to_csv(folder / "particles.csv", index=False)
    with pytest.raises(MeasuredDataError, match=r"particles\.csv: the stresses are mostly tensile .*tension positive"
                                                r".*negate s11 \.\.\. s12"):
        read_measured(folder)
    out = subprocess.run([sys.executable, "-m", "harness.cli.main", "infer-measured", str(folder)], cwd=REPO,
                         capture_output=True, text=True)
    assert out.returncode == 2 and "tension positive" in out.stderr and "Traceback" not in out.stderr


def test_the_shipped_example_passes_the_sign_check():
    data = read_measured(EXAMPLE)
    assert not any("tensile" in w for w in data.warnings)


def test_a_solve_that_explains_no_stress_names_the_convention():
    """Past the reader (here: stresses negated after reading), the solve finds forces ~0: stop, naming the convention."""
    import dataclasses

    from harness.measured.workflow import run_measured
    from harness.data.sign_convention import SignConventionError, vanishing_forces_problem

    data = read_measured(EXAMPLE)
    flipped = dataclasses.replace(data, dataset=data.dataset.replace(stress_pa=-data.dataset.stress_pa))
    with pytest.raises(SignConventionError, match=r"the inferred forces are ~0 while the stresses are not .*"
                                                  r"tension positive"):
        run_measured(flipped, replicates=0, regression=None)
    given = data.dataset.stress_pa
    assert vanishing_forces_problem(given, given) is None
    assert vanishing_forces_problem(given, 1e-3 * given) is not None


def test_a_partly_tensile_packing_loads_with_a_loud_warning(copy, caplog):
    def flip_some(f):
        some = np.arange(len(f)) % 5 < 2  # 40 % of the particles in the other convention: ambiguous
        for c in ("s11", "s22", "s33", "s23", "s13", "s12"):
            f.loc[some, c] = -f.loc[some, c]
    edit(copy, "particles", flip_some)
    with caplog.at_level("WARNING", logger="harness.data.schema"):
        Dataset.load(copy)
    assert re.search(r"particles\.parquet: many stresses are tensile \(s11 \+ s22 \+ s33 > 0 for \d+ of \d+ "
                     r"particles.*Check the sign convention", caplog.text), caplog.text


def test_a_tensile_mean_within_the_noise_is_only_warned_about():
    """Very noisy stresses of a compressed packing (A ~ 50) can show a tensile mean trace by
    chance: with the noise level known, that is a warning; without it, or far beyond the
    noise, the wrong sign stops the run."""
    from harness.data.sign_convention import stress_sign_problem

    rng = np.random.default_rng(5)
    n, sd = 591, 1.0e5                       # E = 1 GPa noise: sd E x 1e-4 per diagonal component
    stress = np.zeros((n, 6))
    stress[:, :3] = -0.01 * sd + sd * rng.standard_normal((n, 3))   # compressed, buried in noise
    stress[:, :3] += 0.02 * sd               # a mean trace pushed just tensile, well inside the noise
    frac = ((stress[:, :3].sum(axis=1)) > 0).mean()
    assert frac > 0.5
    error, warning = stress_sign_problem(stress, noise_sd_pa=sd)
    assert error is None and "within the stress noise" in warning
    assert stress_sign_problem(stress)[0] is not None           # noise unknown: refused
    assert stress_sign_problem(np.abs(stress), noise_sd_pa=sd / 100)[0] is not None  # far beyond the noise
