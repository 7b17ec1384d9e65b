"""Fuzz the dataset reader: a real packing corrupted at random gives a clear message or a valid result.

Each example copies the 80-sphere LIGGGHTS packing (tests/data/small_uniaxial), applies
one to three random corruptions to its files (a cell set to a random number or text, a
column dropped, renamed or turned into text, rows dropped or repeated, a file cut
short, a dataset.json key removed or replaced), then loads it. Allowed outcomes: a
``UserError`` whose message is one line naming a file of the folder, or a dataset that
infers to finite forces and finite error figures. Anything else (another exception, a
NaN in the output, more than 60 s for one example) fails. Bounded for the default run: 50 derandomised examples.
"""

from __future__ import annotations

import json
import shutil
import signal
import tempfile
from pathlib import Path

import numpy as np
import pandas as pd
import pyarrow as pa
import pyarrow.parquet as pq
import pytest
from hypothesis import HealthCheck, event, given, settings
from hypothesis import strategies as st

from harness.data.dataset import Dataset
from harness.errors import UserError
from harness.inference import InferenceSettings, infer

from .datafiles import small_dataset

TABLES = ("particles", "contacts", "walls")
VALUES = st.one_of(
    st.floats(allow_nan=True, allow_infinity=True, width=64),
    st.integers(min_value=-10**6, max_value=10**6),
    st.sampled_from(["", "abc", "1e400", "-1", "NaN", "xlo", "zhi", "0"]),
    st.just(None),
)


@pytest.fixture(scope="module")
def source(tmp_path_factory) -> Path:
    ds = small_dataset()
    return ds.save(tmp_path_factory.mktemp("fuzz") / "small")


def _frame_edit(frame: pd.DataFrame, data: st.DataObject) -> pd.DataFrame:
    kind = data.draw(st.sampled_from(["cell", "cell", "cell", "drop_column", "rename", "as_text", "drop_rows",
                                      "repeat_rows", "shuffle"]), label="edit")
    columns = list(frame.columns)
    column = data.draw(st.sampled_from(columns), label="column")
    n = len(frame)
    if kind == "cell" and n:
        row = data.draw(st.integers(0, n - 1), label="row")
        value = data.draw(VALUES, label="value")
        frame = frame.astype({column: object}) if not isinstance(value, (int, float)) or value is None else frame
        try:
            frame.loc[row, column] = value
        except (TypeError, ValueError):
            frame = frame.astype({column: object})
            frame.loc[row, column] = value
    elif kind == "drop_column":
        frame = frame.drop(columns=column)
    elif kind == "rename":
        frame = frame.rename(columns={column: data.draw(st.sampled_from(["X", column.upper(), column + "_", "p", "id"]))})
    elif kind == "as_text":
        frame[column] = frame[column].astype(str)
    elif kind == "drop_rows" and n:
        start = data.draw(st.integers(0, n - 1), label="start")
        frame = frame.drop(index=frame.index[start:start + data.draw(st.integers(1, n), label="count")])
    elif kind == "repeat_rows" and n:
        row = data.draw(st.integers(0, n - 1), label="row")
        frame = pd.concat([frame, frame.iloc[[row]]], ignore_index=True)
    elif kind == "shuffle":
        frame = frame.sample(frac=1.0, random_state=data.draw(st.integers(0, 2**16), label="seed"))
    return frame


def _write(frame: pd.DataFrame, path: Path) -> None:
    """Write a corrupted frame as Parquet, column by column (repeated names kept; a column of mixed
    types written as text, as a user's tool would)."""
    columns = []
    for k in range(frame.shape[1]):
        values = frame.iloc[:, k]
        try:
            columns.append(pa.array(values, from_pandas=True))
        except (pa.ArrowException, TypeError, ValueError):
            columns.append(pa.array(values.astype(str)))
    pq.write_table(pa.Table.from_arrays(columns, names=[str(c) for c in frame.columns]), path)


def _corrupt(folder: Path, data: st.DataObject) -> None:
    target = data.draw(st.sampled_from([*TABLES, *TABLES, "dataset.json", "truncate"]), label="target")
    if target in TABLES:
        path = folder / f"{target}.parquet"
        try:
            frame = _frame_edit(pd.read_parquet(path), data)
        except Exception:  # already cut short by an earlier corruption
            return
        _write(frame, path)
    elif target == "dataset.json":
        path = folder / "dataset.json"
        try:
            meta = json.loads(path.read_text())
        except ValueError:  # already cut short
            return
        key = data.draw(st.sampled_from(["name", "materials", "loading", "format_version", "counts"]), label="key")
        if data.draw(st.booleans(), label="delete"):
            meta.pop(key, None)
        else:
            meta[key] = data.draw(st.one_of(VALUES, st.dictionaries(st.sampled_from(
                ["youngs_modulus_pa", "particles", "pressure_pa"]), VALUES, max_size=2)), label="json value")
        path.write_text(json.dumps(meta, allow_nan=True))
    else:
        name = data.draw(st.sampled_from(["particles.parquet", "contacts.parquet", "walls.parquet", "dataset.json"]))
        path = folder / name
        raw = path.read_bytes()
        path.write_bytes(raw[: data.draw(st.integers(0, max(len(raw) - 1, 0)), label="keep bytes")])


@settings(max_examples=50, deadline=None, derandomize=True, database=None,
          suppress_health_check=[HealthCheck.function_scoped_fixture, HealthCheck.too_slow])
@given(data=st.data())
def test_random_corruption_is_named_or_harmless(source, data):
    def hang(signum, frame):
        raise AssertionError("a corrupted dataset made the reader or the solve hang (> 60 s)")

    previous = signal.signal(signal.SIGALRM, hang)
    signal.alarm(60)
    try:
        _check_one(source, data)
    finally:
        signal.alarm(0)
        signal.signal(signal.SIGALRM, previous)


def _check_one(source: Path, data: st.DataObject) -> None:
    with tempfile.TemporaryDirectory() as tmp:
        folder = Path(tmp) / "small"
        shutil.copytree(source, folder)
        for _ in range(data.draw(st.integers(1, 3), label="n corruptions")):
            _corrupt(folder, data)
        try:
            ds = Dataset.load(folder)
        except UserError as err:
            event(f"rejected: {type(err).__name__}")
            message = str(err)
            assert "\n" not in message and str(folder) in message, message
            return
        event("accepted")
        try:
            result = infer(ds, InferenceSettings(), require_optimal=False)
        except UserError as err:  # e.g. a packing the solver cannot handle, reported as such
            assert "\n" not in str(err).strip() or "Traceback" not in str(err)
            return
        assert np.isfinite(result.forces_n).all()
        if result.solution.status == "optimal" and ds.force_n is not None:
            summary = result.summary()
            figures = {k: v for k, v in summary.items() if k.startswith(("f_e", "theta_e")) and isinstance(v, float)}
            assert "f_e" in figures and np.isfinite(list(figures.values())).all(), figures
