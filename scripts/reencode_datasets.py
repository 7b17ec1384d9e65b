"""One-off migration of a datasets folder to the lean encoding (issue 13), checked bit for bit.

    python3 scripts/reencode_datasets.py [DATASETS_DIR]

Every table is rewritten with harness.parquet_files.write_parquet (zstd, floats
byte-stream-split, no dictionary pages for floats, no pandas metadata), and the
per-stage ``thermo.csv.gz`` copies of a run's thermo table (each stage kept the whole
history up to its dump) become one ``thermo/<run>.parquet`` per run, named in each
sidecar's ``loading.thermo``. Before anything is replaced, the re-encoded dataset is read
back and every array compared with the original as raw bytes, and each stage's old
thermo table with the shared table's rows up to its dump step; any difference stops it.
"""

from __future__ import annotations

import json
import shutil
import sys
from pathlib import Path

import pandas as pd

from harness.dataset import Dataset
from harness.dem.batch import dataset_name, load_spec, run_name
from harness.dem.history import LEGACY_FILE, THERMO_DIR, thermo_of, write_thermo

ARRAYS = ("particle_id", "centre_m", "radius_m", "volume_m3", "stress_pa", "contact_p", "contact_q", "contact_wall",
          "contact_point_m", "contact_normal", "contact_friction", "force_n", "contact_virtual", "wall_normal",
          "wall_point_m")


def same(a: Dataset, b: Dataset) -> list[str]:
    """Names of the fields that differ (arrays compared as raw bytes, with dtype and shape)."""
    bad = [k for k in ARRAYS if not (
        (getattr(a, k) is None and getattr(b, k) is None)
        or (getattr(a, k) is not None and getattr(b, k) is not None and getattr(a, k).dtype == getattr(b, k).dtype
            and getattr(a, k).shape == getattr(b, k).shape and getattr(a, k).tobytes() == getattr(b, k).tobytes()))]
    return bad + [k for k in ("wall_name", "meta") if getattr(a, k) != getattr(b, k)]


def main(root: Path) -> None:
    before = sum(f.stat().st_size for f in root.rglob("*") if f.is_file())
    (root / THERMO_DIR).mkdir(exist_ok=True)
    for variant, cfg in load_spec():
        names = [dataset_name(cfg, p, variant) for p in cfg.pressures_pa]
        names = [n for n in names if (root / n / "dataset.json").is_file()]
        if not names:
            continue
        metas = {n: json.loads((root / n / "dataset.json").read_text()) for n in names}
        attempts = {n: int(Path(m["provenance"]["run_folder"]).name.removeprefix("attempt")) for n, m in metas.items()}
        legacy = {n: pd.read_csv(root / n / LEGACY_FILE) for n in names if (root / n / LEGACY_FILE).is_file()}
        shared = {}
        for k in sorted(set(attempts.values())):
            suffix = "" if len(set(attempts.values())) == 1 else f".attempt{k}"
            longest = max((n for n in legacy if attempts[n] == k), key=lambda n: len(legacy[n]))
            shared[k] = (f"{run_name(cfg, variant)}{suffix}.parquet", legacy[longest])
        for n in names:
            original = Dataset.load(root / n)
            file, table = shared[attempts[n]]
            loading = {**original.meta["loading"], "attempt": attempts[n], "thermo": f"../{THERMO_DIR}/{file}"}
            write_thermo(table, root / THERMO_DIR / file)
            tmp = root / f".{n}.reencoded"  # a sibling, so that loading.thermo resolves the same way
            shutil.rmtree(tmp, ignore_errors=True)
            new = original.replace(meta={**original.meta, "loading": loading}).save(tmp)
            again = Dataset.load(new)
            diff = same(original.replace(meta=again.meta), again)
            old_thermo, new_thermo = legacy[n], thermo_of(new)
            if diff or not (list(old_thermo.columns) == list(new_thermo.columns) and old_thermo.equals(new_thermo)):
                sys.exit(f"{n}: re-encoding changed {diff or 'the thermo table'}; left {tmp} for a look")
            shutil.rmtree(root / n)
            tmp.rename(root / n)
            print(f"{n}: re-encoded, bit-identical; thermo -> {THERMO_DIR}/{file}")
    after = sum(f.stat().st_size for f in root.rglob("*") if f.is_file())
    print(f"{root}: {before / 1e6:.2f} MB -> {after / 1e6:.2f} MB (file sizes)")


if __name__ == "__main__":
    main(Path(sys.argv[1] if len(sys.argv) > 1 else Path(__file__).resolve().parents[1] / "datasets"))
