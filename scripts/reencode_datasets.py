"""Re-encode a datasets folder with today's writer, checked bit for bit (issue 13).

    python3 scripts/reencode_datasets.py [DATASETS_DIR]

Every dataset is read (``Dataset.load``) and saved again lean (``Dataset.save(lean=True)``:
harness.data.parquet_files' encoding, the derivable columns left out) into a sibling folder,
which is read back; every array must equal the original's as raw bytes (dtype, shape,
NaN payloads), and wall names and meta must be equal, before the sibling replaces the
dataset. Every thermo table (``thermo/*.parquet``) is rewritten the same way and must
read back with the same columns, dtypes and bytes. Any difference stops the script and
leaves the sibling for a look. Run it after a change of the on-disk encoding; it prints
the bytes per file kind before and after.

(Its first version migrated the per-stage ``thermo.csv.gz`` copies to one table per run;
that migration is done, see git history.)
"""

from __future__ import annotations

import shutil
import sys
from collections import Counter
from pathlib import Path

import pandas as pd

from harness.data.dataset import Dataset, bit_differences
from harness.dem.history import THERMO_DIR, write_thermo


def sizes(root: Path) -> Counter:
    """Bytes per file kind (particles.parquet, ..., thermo) under ``root``."""
    out: Counter = Counter()
    for f in root.rglob("*"):
        if f.is_file():
            out[THERMO_DIR if f.parent.name == THERMO_DIR else f.name] += f.stat().st_size
    return out


def same_table(a: pd.DataFrame, b: pd.DataFrame) -> bool:
    return (list(a.columns) == list(b.columns) and list(a.dtypes) == list(b.dtypes) and len(a) == len(b)
            and all(a[c].to_numpy().tobytes() == b[c].to_numpy().tobytes() for c in a.columns))


def main(root: Path) -> None:
    before = sizes(root)
    for sidecar in sorted(root.glob("[!.]*/dataset.json")):  # not a sibling left by a stopped run
        folder = sidecar.parent
        original = Dataset.load(folder)
        tmp = root / f".{folder.name}.reencoded"  # a sibling: loading.thermo resolves the same way
        shutil.rmtree(tmp, ignore_errors=True)
        diff = bit_differences(original, Dataset.load(original.save(tmp, lean=True)))
        if diff:
            sys.exit(f"{folder.name}: re-encoding changed {', '.join(diff)}; left {tmp} for a look")
        shutil.rmtree(folder)
        tmp.rename(folder)
        print(f"{folder.name}: re-encoded, bit-identical")
    for path in sorted((root / THERMO_DIR).glob("[!.]*.parquet")):
        table = pd.read_parquet(path)
        tmp = path.with_name(f".{path.name}.reencoded")
        write_thermo(table, tmp)
        if not same_table(table, pd.read_parquet(tmp)):
            sys.exit(f"{path}: re-encoding changed the table; left {tmp} for a look")
        tmp.replace(path)
        print(f"{THERMO_DIR}/{path.name}: re-encoded, bit-identical")
    after = sizes(root)
    for kind in sorted(before, key=lambda k: -before[k]):
        print(f"{kind:<20} {before[kind] / 1e6:7.3f} MB -> {after[kind] / 1e6:7.3f} MB")
    print(f"{'total':<20} {sum(before.values()) / 1e6:7.3f} MB -> {sum(after.values()) / 1e6:7.3f} MB (file sizes)")


if __name__ == "__main__":
    main(Path(sys.argv[1] if len(sys.argv) > 1 else Path(__file__).resolve().parents[1] / "datasets"))
