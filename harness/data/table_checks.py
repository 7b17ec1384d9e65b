"""Checks shared by the readers of tables (ground-truth datasets and measured data).

A :class:`Table` is one file read into a frame; it names a row in a message the way a
user finds it (``line N`` of a CSV file, counting the header, or ``row N`` of a Parquet
file) together with the row's id, and raises the reader's error class with the first
offending row and how many more there are. The checks are vectorised: a rule is a
boolean mask over the rows.
"""

from __future__ import annotations

import difflib
from collections.abc import Callable, Iterable
from pathlib import Path

import numpy as np
import pandas as pd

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


class Table:
    """One table file: its frame, the error class to raise, and how to name a row.

    ``ids`` (set once known) labels rows as ``(<kind> id 17)``; ``label`` (a function of
    the row) replaces it where a row has no single id (a contact between p and q).
    """

    def __init__(self, path: Path, frame: pd.DataFrame, error: type[UserError]):
        self.path, self.frame, self.error = path, frame, error
        self.csv = path.suffix == ".csv"
        self.ids: pd.Series | None = None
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
            ident = f" ({self.path.stem[:-1]} {key} {show(self.ids.iloc[row])})"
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

    def text(self, column: str) -> pd.Series:
        """A column as stripped text ('' for blank); integral floats without '.0'."""
        s = self.frame[column]
        if pd.api.types.is_integer_dtype(s):
            return s.astype(str)
        if pd.api.types.is_float_dtype(s):
            v = s.to_numpy(float)
            integral = np.isfinite(v) & (v == np.round(v))
            out = s.astype(str)
            out[integral] = v[integral].astype(np.int64).astype(str)
            out[np.isnan(v)] = ""
            return out
        if pd.api.types.is_string_dtype(s) and not pd.api.types.is_object_dtype(s):
            return s.fillna("").astype(str).str.strip()
        return s.map(lambda c: "" if c is None or (isinstance(c, float) and np.isnan(c)) else str(c).strip())

    def numbers(self, column: str, allow_blank: bool = False) -> np.ndarray:
        """A numeric column (text cells parsed); non-numbers, infinities and (unless allowed) blanks fail."""
        s = self.frame[column]
        if pd.api.types.is_bool_dtype(s):
            self.fail(np.ones(len(s), bool), f"column {column!r} holds true/false values, not numbers")
        if pd.api.types.is_numeric_dtype(s):
            values = s.to_numpy(float)
            if np.isfinite(values).all():
                return values
        else:
            txt = self.text(column)
            blank = txt.str.lower().isin(MISSING_WORDS).to_numpy()
            parsed = pd.to_numeric(txt.where(~blank, None), errors="coerce").to_numpy(float)
            bad = np.isnan(parsed) & ~blank
            self.fail(bad, lambda r: f"column {column!r}: {txt.iloc[r]!r} is not a number")
            values = parsed
        self.fail(np.isinf(values), lambda r: f"column {column!r}: infinite value {show(values[r])}")
        if not allow_blank:
            what = ("blank" if self.csv else "missing") + " or NaN"
            self.fail(np.isnan(values), f"column {column!r}: {what} value{self.blank_rule}")
        return values

    def unique(self, values: pd.Series, what: str) -> None:
        """Fail on the first repeated value, naming where it first appeared."""
        dup = values.duplicated(keep="first").to_numpy()
        if dup.any():
            r = int(np.flatnonzero(dup)[0])
            first = int(np.flatnonzero((values == values.iloc[r]).to_numpy())[0])
            self.fail(dup, f"duplicate {what} {show(values.iloc[r])} (first at {self.place(first)})")


def read_frame(path: Path, error: type[UserError]) -> pd.DataFrame:
    """A CSV file (every cell as text) or a Parquet file as a frame; unreadable files fail."""
    kind = "CSV" if path.suffix == ".csv" else "Parquet"
    try:
        if path.suffix == ".csv":
            frame = pd.read_csv(path, dtype=str, keep_default_na=False, skipinitialspace=True)
        else:
            import pyarrow.parquet as pq

            names = [str(c).strip() for c in pq.read_schema(path).names]
            _no_repeats(path, names, error)  # pyarrow cannot read a file with a repeated column name
            frame = pd.read_parquet(path)
    except pd.errors.EmptyDataError:
        raise error(f"{path}: the file is empty (a header line is needed)") from None
    except UserError:
        raise
    except Exception as err:  # pyarrow and the CSV parser raise many types; all mean "unreadable"
        detail = " ".join(str(err).split())  # one line, however the library formats it
        detail = detail if len(detail) <= 200 else detail[:200] + " ..."
        raise error(f"{path}: cannot be read as {kind} (truncated or not a {kind} file?): {detail}") from None
    frame.columns = [str(c).strip() for c in frame.columns]
    _no_repeats(path, list(frame.columns), error)
    return frame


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
