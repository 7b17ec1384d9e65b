"""Checks shared by the readers of tables (ground-truth datasets and measured data).

A :class:`Table` is one file read into :class:`Columns` (a NumPy array per column: Parquet
read by pyarrow alone, CSV by pandas, which is imported only then: ~0.3 s of start-up that
a command reading the shipped Parquet datasets does not pay); it names a row in a message
the way a user finds it (``line N`` of a CSV file, counting the header, or ``row N`` of a
Parquet file) together with the row's id, and raises the reader's error class with the
first offending row and how many more there are. The checks are vectorised: a rule is a
boolean mask over the rows.
"""

from __future__ import annotations

import difflib
from collections.abc import Callable, Iterable
from pathlib import Path

import numpy as np

from ..errors import UserError

FORMATS = ("csv", "parquet")
#: cells of a text table that mean "no value"
MISSING_WORDS = frozenset({"", "nan", "na", "n/a", "none", "null"})


def did_you_mean(word: str, candidates: Iterable[str]) -> str:
    """' (did you mean 'x'?)' when a close candidate exists, else ''."""
    close = difflib.get_close_matches(word, list(candidates), n=1, cutoff=0.6)
    return f" (did you mean {close[0]!r}?)" if close else ""


def show(value) -> str:
    """A value for a message: numbers plain, text quoted (no numpy reprs)."""
    if isinstance(value, np.generic):
        value = value.item()
    return repr(value) if isinstance(value, str) else str(value)


class Columns:
    """A table as read from its file: ``columns`` (names in file order), ``table[name]`` (a
    NumPy array: numbers as int64 / float64 (NaN for a missing number), booleans as bool,
    text and anything with gaps as objects, None for a missing cell), ``len`` its rows,
    ``stored[name]`` the type the file gives the column ("string" for all of a CSV file's)."""

    def __init__(self, data: dict[str, np.ndarray], rows: int, stored: dict[str, str]):
        self._data, self.rows, self.stored = data, rows, stored

    @property
    def columns(self) -> list[str]:
        return list(self._data)

    def __getitem__(self, name: str) -> np.ndarray:
        return self._data[name]

    def __contains__(self, name: object) -> bool:
        return name in self._data

    def __len__(self) -> int:
        return self.rows


def _is_number(values: np.ndarray) -> bool:
    return values.dtype.kind in "iuf"


class Table:
    """One table file: its columns, the error class to raise, and how to name a row.

    ``ids`` (set once known) labels rows as ``(<kind> id 17)``; ``label`` (a function of
    the row) replaces it where a row has no single id (a contact between p and q).
    """

    def __init__(self, path: Path, frame: Columns, error: type[UserError]):
        self.path, self.frame, self.error = path, frame, error
        self.csv = path.suffix == ".csv"
        self.ids: np.ndarray | None = None
        self.label: Callable[[int], str] | None = None
        #: appended to the message of a blank cell where none is allowed
        self.blank_rule = ""

    @property
    def name(self) -> str:
        return self.path.name

    def place(self, row: int) -> str:
        return f"line {row + 2}" if self.csv else f"row {row + 1}"

    def where(self, row: int) -> str:
        ident = ""
        if self.label is not None:
            ident = f" ({self.label(row)})"
        elif self.ids is not None:
            key = "name" if self.path.stem == "walls" else "id"
            ident = f" ({self.path.stem[:-1]} {key} {show(np.asarray(self.ids)[row])})"
        return f"{self.path}, {self.place(row)}{ident}"

    def fail(self, rows: np.ndarray, message: str | Callable[[int], str]) -> None:
        """Raise for the first row of a mask (or index array), counting the others."""
        rows = np.asarray(rows)
        if rows.dtype == bool:
            if not rows.any():
                return
            rows = np.flatnonzero(rows)
        if len(rows):
            r = int(rows[0])
            more = f" (and {len(rows) - 1} more row{'s' if len(rows) > 2 else ''})" if len(rows) > 1 else ""
            raise self.error(f"{self.where(r)}: {message(r) if callable(message) else message}{more}")

    def text(self, column: str) -> np.ndarray:
        """A column as stripped text, an object array of str ('' for blank); integral floats
        without '.0'."""
        s = self.frame[column]
        if s.dtype.kind in "iu":
            return s.astype(str).astype(object)
        if s.dtype.kind == "f":
            integral = np.isfinite(s) & (s == np.round(s))
            out = s.astype(str).astype(object)
            out[integral] = s[integral].astype(np.int64).astype(str)
            out[np.isnan(s)] = ""
            return out
        cells = s.astype(object)  # a copy
        cells[np.equal(cells, None) | np.not_equal(cells, cells)] = ""  # None, NaN: blank
        return np.strings.strip(cells.astype(str)).astype(object)

    def numbers(self, column: str, allow_blank: bool = False) -> np.ndarray:
        """A numeric column (text cells parsed); non-numbers, infinities and (unless allowed) blanks fail."""
        s = self.frame[column]
        if s.dtype == bool:
            self.fail(np.ones(len(s), bool), f"column {column!r} holds true/false values, not numbers")
        if _is_number(s):
            values = s.astype(float)
            if np.isfinite(values).all():
                return values
        else:
            import pandas as pd  # text cells: CSV files, which pandas read

            txt = self.text(column)
            blank = np.isin(np.strings.lower(txt.astype(str)), list(MISSING_WORDS))
            cells = txt.copy()
            cells[blank] = None
            parsed = np.asarray(pd.to_numeric(cells, errors="coerce"), dtype=float)
            bad = np.isnan(parsed) & ~blank
            self.fail(bad, lambda r: f"column {column!r}: {txt[r]!r} is not a number")
            values = parsed
        self.fail(np.isinf(values), lambda r: f"column {column!r}: infinite value {show(values[r])}")
        if not allow_blank:
            what = ("blank" if self.csv else "missing") + " or NaN"
            self.fail(np.isnan(values), f"column {column!r}: {what} value{self.blank_rule}")
        return values

    def unique(self, values: np.ndarray, what: str) -> None:
        """Fail on the first repeated value, naming where it first appeared."""
        values = np.asarray(values)
        if not len(values):
            return
        _, first, inverse = np.unique(values, return_index=True, return_inverse=True)
        first_of = first[inverse.reshape(-1)]
        dup = first_of != np.arange(len(values))
        if dup.any():
            r = int(np.flatnonzero(dup)[0])
            self.fail(dup, f"duplicate {what} {show(values[r])} (first at {self.place(int(first_of[r]))})")


def read_frame(path: Path, error: type[UserError]) -> Columns:
    """A CSV file (every cell as text) or a Parquet file as Columns; unreadable files fail."""
    kind = "CSV" if path.suffix == ".csv" else "Parquet"
    try:
        if path.suffix == ".csv":
            frame = _read_csv(path, error)
        else:
            import pyarrow.parquet as pq

            with pq.ParquetFile(path) as file:  # not pq.read_table: its pyarrow.dataset imports pandas
                names = [str(c).strip() for c in file.schema_arrow.names]
                _no_repeats(path, names, error)
                table = file.read()
            frame = Columns({name: _numpy(table.column(i)) for i, name in enumerate(names)}, table.num_rows,
                            {name: str(table.schema.field(i).type) for i, name in enumerate(names)})
    except UserError:
        raise
    except Exception as err:  # pyarrow and the CSV parser raise many types; all mean "unreadable"
        detail = " ".join(str(err).split())  # one line, however the library formats it
        detail = detail if len(detail) <= 200 else detail[:200] + " ..."
        raise error(f"{path}: cannot be read as {kind} (truncated or not a {kind} file?): {detail}") from None
    return frame


def _read_csv(path: Path, error: type[UserError]) -> Columns:
    """Every cell as text (an object array of str per column), names stripped."""
    import pandas as pd

    try:
        frame = pd.read_csv(path, dtype=str, keep_default_na=False, skipinitialspace=True)
    except pd.errors.EmptyDataError:
        raise error(f"{path}: the file is empty (a header line is needed)") from None
    names = [str(c).strip() for c in frame.columns]
    _no_repeats(path, names, error)
    return Columns({name: frame.iloc[:, i].to_numpy(object) for i, name in enumerate(names)}, len(frame),
                   dict.fromkeys(names, "string"))


def _numpy(column) -> np.ndarray:
    """A pyarrow column as NumPy, as pandas.read_parquet converts it: integers and floats
    as themselves (integers with gaps as floats, NaN for a gap), booleans as bool (with gaps:
    objects, None for a gap), anything else as Python objects. From the buffers: pyarrow's
    own to_numpy imports pandas (~0.3 s)."""
    import pyarrow as pa

    arr = column.combine_chunks() if column.num_chunks != 1 else column.chunk(0)
    kind, n = arr.type, len(arr)
    if not (pa.types.is_integer(kind) or pa.types.is_floating(kind) or pa.types.is_boolean(kind)):
        return np.array(arr.to_pylist(), dtype=object)
    validity, data = arr.buffers()[:2]
    gaps = None
    if arr.null_count:
        gaps = ~np.unpackbits(np.frombuffer(validity, np.uint8), bitorder="little")[arr.offset:arr.offset + n].astype(bool)
    if pa.types.is_boolean(kind):
        values = np.unpackbits(np.frombuffer(data, np.uint8), bitorder="little")[arr.offset:arr.offset + n].astype(bool)
        if gaps is None:
            return values
        values = values.astype(object)
        values[gaps] = None
        return values
    dtype = np.dtype(f"{'f' if pa.types.is_floating(kind) else 'u' if pa.types.is_unsigned_integer(kind) else 'i'}"
                     f"{kind.bit_width // 8}")
    values = np.frombuffer(data, dtype, count=n, offset=arr.offset * dtype.itemsize).copy()
    if gaps is not None:
        values = values.astype(np.float64)
        values[gaps] = np.nan
    return values


def _no_repeats(path: Path, names: list[str], error: type[UserError]) -> None:
    dup = [c for c in dict.fromkeys(names) if names.count(c) > 1]
    if dup:
        raise error(f"{path}: column {dup[0]!r} appears twice")


def find_table(folder: Path, name: str, error: type[UserError], required: bool = True,
               formats: tuple[str, ...] = FORMATS) -> Path | None:
    """folder/<name>.csv or folder/<name>.parquet (exactly one of them; ``formats`` orders the message)."""
    found = [folder / f"{name}.{ext}" for ext in formats if (folder / f"{name}.{ext}").is_file()]
    if len(found) > 1:
        raise error(f"{folder}: both {found[0].name} and {found[1].name} exist; keep one")
    if not found:
        if required:
            present = sorted(p.name for p in folder.iterdir()) if folder.is_dir() else []
            hint = did_you_mean(f"{name}.{formats[0]}", present) or did_you_mean(f"{name}.{formats[1]}", present)
            raise error(f"{folder}: {name}.{formats[0]} or {name}.{formats[1]} is missing{hint}")
        return None
    return found[0]


def surface_gaps(point: np.ndarray, centre: np.ndarray, radius: np.ndarray, p: np.ndarray, q: np.ndarray,
                 is_wall: np.ndarray, wall: np.ndarray, wall_point: np.ndarray,
                 wall_normal: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Distances of contact points from the surface of body p and of body q (radii of p, of q).

    For a wall contact (``is_wall``; ``wall`` indexes ``wall_point``/``wall_normal``) the
    second distance is from the wall's plane, in radii of p.
    """
    gap_p = np.abs(np.linalg.norm(point - centre[p], axis=1) - radius[p]) / radius[p]
    qq = np.where(is_wall, 0, q)
    gap_q = np.abs(np.linalg.norm(point - centre[qq], axis=1) - radius[qq]) / radius[qq]
    if is_wall.any():
        ww = np.where(is_wall, wall, 0)
        plane = np.abs(np.einsum("ij,ij->i", point - wall_point[ww], wall_normal[ww])) / radius[p]
        gap_q = np.where(is_wall, plane, gap_q)
    return gap_p, gap_q


def pair_keys(p: np.ndarray, q: np.ndarray, is_wall: np.ndarray, wall: np.ndarray) -> np.ndarray:
    """(N,) int64 key of each contact's pair of bodies, equal for the same pair in either order
    (particle indices p, q >= 0; a wall w is body -1 - w)."""
    other = np.where(is_wall, -1 - wall, q)
    shift = int(max(-other.min(initial=0), 0))
    lo, hi = np.minimum(p, other) + shift, np.maximum(p, other) + shift
    return lo.astype(np.int64) * (int(hi.max(initial=0)) + 1) + hi


def first_duplicates(keys: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(mask of rows whose key appeared in an earlier row, index of that earlier row per row)."""
    order = np.argsort(keys, kind="stable")
    ranked = keys[order]
    starts = np.r_[True, ranked[1:] != ranked[:-1]]
    first_in_run = order[np.maximum.accumulate(np.where(starts, np.arange(len(keys)), 0))]
    earlier = np.empty_like(order)
    earlier[order] = first_in_run
    return earlier != np.arange(len(keys)), earlier


def positions_in(keys: np.ndarray, values: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(positions of ``values`` in ``keys``, mask of the values not in keys), vectorised."""
    order = np.argsort(keys, kind="stable")
    pos = np.clip(np.searchsorted(keys, values, sorter=order), 0, max(len(keys) - 1, 0))
    found = order[pos] if len(keys) else pos
    bad = (keys[found] != values) if len(keys) else np.ones(len(values), bool)
    return found, bad
