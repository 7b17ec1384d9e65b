"""Compact, lossless Parquet files for the dataset tables (readable with ``pandas.read_parquet``).

Float columns are stored with the BYTE_STREAM_SPLIT encoding (the bytes of each double
are grouped by position, so the sign, exponent and leading mantissa bytes compress),
integer columns with DELTA_BINARY_PACKED (ids and steps that mostly grow by a constant
shrink to a few bits each), and zstd; other columns (text, booleans) keep dictionary
encoding. DEM doubles are all distinct, so a dictionary page only doubles them. No pandas
metadata is kept (the tables have a plain range index). Every value is written bit for bit.
"""

from __future__ import annotations

from pathlib import Path
from typing import TYPE_CHECKING

import pyarrow as pa
import pyarrow.parquet as pq

if TYPE_CHECKING:
    import pandas as pd

ZSTD_LEVEL = 19


def write_parquet(frame: pd.DataFrame, path: str | Path) -> None:
    """Write ``frame`` (range index) to ``path`` as zstd Parquet, floats byte-stream-split,
    integers delta-encoded."""
    table = pa.Table.from_pandas(frame, preserve_index=False).replace_schema_metadata(None)
    encoding = {f.name: "BYTE_STREAM_SPLIT" if pa.types.is_floating(f.type) else "DELTA_BINARY_PACKED"
                for f in table.schema if pa.types.is_floating(f.type) or pa.types.is_integer(f.type)}
    pq.write_table(table, path, compression="zstd", compression_level=ZSTD_LEVEL,
                   use_dictionary=[name for name in table.column_names if name not in encoding],
                   column_encoding=encoding or None)
