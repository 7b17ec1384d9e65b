"""Reader of the LIGGGHTS log: thermo tables (for stress-strain curves) and harness markers."""

from __future__ import annotations

from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np

from .liggghts_dump import DumpFormatError

if TYPE_CHECKING:
    import pandas as pd

MARKER = "HARNESS "


def read_thermo(path: str | Path) -> pd.DataFrame:
    """All thermo rows of a log as one table (columns by header name, plus ``run``).

    The repeated first row of each run (the set-up row) is dropped.
    """
    import pandas as pd  # here: reading a dataset imports this module, and pandas takes ~0.3 s

    path = Path(path)
    try:
        lines = path.read_text(errors="replace").splitlines()
    except FileNotFoundError:
        raise DumpFormatError(f"{path}: no such log file") from None
    tables, header, rows, run = [], None, [], 0
    for n, line in enumerate(lines, 1):
        fields = line.split()
        if fields[:1] == ["Step"]:
            header, rows, run = fields, [], run + 1
            continue
        if header is None:
            continue
        if line.startswith("Loop time") or not fields or not fields[0].isdigit():
            if rows:
                tables.append(pd.DataFrame(rows, columns=header).assign(run=run))
            header = None
            continue
        if len(fields) != len(header):
            raise DumpFormatError(f"{path}: line {n}: {len(fields)} thermo columns, header has {len(header)}")
        try:
            rows.append([float(f) for f in fields])
        except ValueError:
            raise DumpFormatError(f"{path}: line {n}: not a number in thermo row {line[:80]!r}") from None
    if header is not None and rows:  # log cut short (killed run): keep what is there
        tables.append(pd.DataFrame(rows, columns=header).assign(run=run))
    if not tables:
        raise DumpFormatError(f"{path}: no thermo table found")
    table = pd.concat(tables, ignore_index=True)
    table["Step"] = table["Step"].astype(np.int64)
    # a run's set-up row repeats the step of the previous run's last row, with the wall
    # forces counted twice: keep the earlier row
    return table.drop_duplicates("Step", keep="first").reset_index(drop=True)


def read_markers(path: str | Path) -> list[list[str]]:
    """The ``HARNESS ...`` lines the deck prints, split into fields (marker word dropped)."""
    out = []
    for line in Path(path).read_text(errors="replace").splitlines():
        if line.startswith(MARKER):
            out.append(line[len(MARKER):].split())
    return out
