"""Reader of LIGGGHTS/LAMMPS text dumps: ``dump custom`` (atoms) and ``dump local``.

Layered as in ase.io: split the file into frames, then convert each frame's rows to a
float array whose columns are found by their header names. Every malformed input is
a :class:`DumpFormatError` naming the file and line.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np

from ..errors import UserError


class DumpFormatError(UserError):
    """A dump file is truncated, inconsistent or holds a bad number."""


@dataclass(frozen=True)
class DumpFrame:
    """One snapshot: timestep, column names, data (n_rows, n_cols), where its rows start."""

    path: Path
    timestep: int
    columns: tuple[str, ...]
    data: np.ndarray
    first_row_line: int  # 1-based line number of data row 0

    def column(self, name: str) -> np.ndarray:
        try:
            return self.data[:, self.columns.index(name)]
        except ValueError:
            raise DumpFormatError(
                f"{self.path}: no column {name!r} in the header (line {self.first_row_line - 1}); "
                f"columns are {' '.join(self.columns)}"
            ) from None

    def columns_of(self, *names: str) -> np.ndarray:
        return np.column_stack([self.column(n) for n in names])

    def line_of_row(self, row: int) -> int:
        return self.first_row_line + int(row)


_COUNT_ITEMS = ("NUMBER OF ATOMS", "NUMBER OF ENTRIES")
_ROW_ITEMS = ("ATOMS", "ENTRIES")


def read_dump(path: str | Path) -> list[DumpFrame]:
    """All frames of a dump custom / dump local text file."""
    path = Path(path)
    try:
        lines = path.read_text().splitlines()
    except FileNotFoundError:
        raise DumpFormatError(f"{path}: no such dump file") from None
    if not lines:
        raise DumpFormatError(f"{path}: empty dump file")
    frames = []
    i = 0
    while i < len(lines):
        frame, i = _read_frame(path, lines, i)
        frames.append(frame)
    return frames


def read_last_frame(path: str | Path) -> DumpFrame:
    """The last frame of a dump (the one written after the last full step)."""
    return read_dump(path)[-1]


def _expect_item(path: Path, lines: list[str], i: int, item: str) -> int:
    """Check that line i is 'ITEM: <item>...'; return the index of the line after it."""
    if i >= len(lines):
        raise DumpFormatError(f"{path}: line {i + 1}: file ends where 'ITEM: {item}' was expected (truncated?)")
    if not lines[i].startswith(f"ITEM: {item}"):
        raise DumpFormatError(f"{path}: line {i + 1}: expected 'ITEM: {item}', found {lines[i][:60]!r}")
    return i + 1


def _int_line(path: Path, lines: list[str], i: int, what: str) -> int:
    if i >= len(lines):
        raise DumpFormatError(f"{path}: line {i + 1}: file ends where the {what} was expected (truncated?)")
    try:
        return int(lines[i].split()[0])
    except (ValueError, IndexError):
        raise DumpFormatError(f"{path}: line {i + 1}: the {what} must be an integer, found {lines[i][:60]!r}") from None


def _read_frame(path: Path, lines: list[str], i: int) -> tuple[DumpFrame, int]:
    i = _expect_item(path, lines, i, "TIMESTEP")
    timestep = _int_line(path, lines, i, "timestep")
    i += 1
    if i >= len(lines) or not any(lines[i].startswith(f"ITEM: {c}") for c in _COUNT_ITEMS):
        raise DumpFormatError(f"{path}: line {i + 1}: expected 'ITEM: NUMBER OF ATOMS/ENTRIES' (truncated?)")
    n_rows = _int_line(path, lines, i + 1, "row count")
    i = _expect_item(path, lines, i + 2, "BOX BOUNDS") + 3
    if i >= len(lines) or not any(lines[i].startswith(f"ITEM: {c} ") or lines[i] == f"ITEM: {c}" for c in _ROW_ITEMS):
        raise DumpFormatError(f"{path}: line {i + 1}: expected 'ITEM: ATOMS ...' or 'ITEM: ENTRIES ...' (truncated?)")
    columns = tuple(lines[i].split()[2:])
    first = i + 1
    block = lines[first:first + n_rows]
    if len(block) < n_rows or (block and block[-1].startswith("ITEM:")):
        got = next((k for k, line in enumerate(block) if line.startswith("ITEM:")), len(block))
        raise DumpFormatError(
            f"{path}: line {first + got}: frame at timestep {timestep} announces {n_rows} rows "
            f"but has {got} (truncated file?)"
        )
    data = _parse_rows(path, block, first, len(columns))
    return DumpFrame(path, timestep, columns, data, first + 1), first + n_rows


def _parse_rows(path: Path, block: list[str], first: int, n_cols: int) -> np.ndarray:
    if not block:
        return np.zeros((0, n_cols))
    try:
        flat = np.array(" ".join(block).split(), dtype=float)
    except ValueError:
        flat = None
    if flat is None or flat.size != len(block) * n_cols:
        for k, line in enumerate(block):  # find the offending line (error path only)
            fields = line.split()
            if len(fields) != n_cols:
                raise DumpFormatError(
                    f"{path}: line {first + k + 1}: {len(fields)} columns, the header names {n_cols}"
                )
            try:
                [float(f) for f in fields]
            except ValueError:
                raise DumpFormatError(f"{path}: line {first + k + 1}: not a number in {line[:80]!r}") from None
    data = flat.reshape(len(block), n_cols)
    bad = ~np.isfinite(data)
    if bad.any():
        k = int(np.argwhere(bad)[0, 0])
        raise DumpFormatError(f"{path}: line {first + k + 1}: NaN or infinite value in {block[k][:80]!r}")
    return data
