"""Compact, lossless Parquet files for the dataset tables (readable with ``pandas.read_parquet``).

Float columns are stored with the BYTE_STREAM_SPLIT encoding (the bytes of each double
are grouped by position, so the sign, exponent and leading mantissa bytes compress)
and zstd; other columns keep dictionary encoding. DEM doubles are all distinct, so a
dictionary page only doubles them. No pandas metadata is kept (the tables have a plain
range index). Every value is written bit for bit.
"""

from __future__ import annotations

from pathlib import Path

import pandas as pd
import pyarrow as pa
import pyarrow.parquet as pq

ZSTD_LEVEL = 19


def write_parquet(frame: pd.DataFrame, path: str | Path) -> None:
    """Write ``frame`` (range index) to ``path`` as zstd Parquet, floats byte-stream-split."""
    table = pa.Table.from_pandas(frame, preserve_index=False).replace_schema_metadata(None)
    floats = [f.name for f in table.schema if pa.types.is_floating(f.type)]
    pq.write_table(table, path, compression="zstd", compression_level=ZSTD_LEVEL,
                   use_dictionary=[name for name in table.column_names if name not in floats],
                   use_byte_stream_split=floats or False)
