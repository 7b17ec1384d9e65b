"""On-disk point cache: one JSON file per point, named by a hash of everything the point depends on.

The key covers the dataset's content, the perturbation chain (and its seed/replicate when
the chain draws random numbers), the canonical inference settings, the solver's name and
version, the evaluator, and a hash of the harness source files that compute a point.
Nothing else (plot options, labels, titles) enters it. Entries are written to a temporary
file and moved into place with ``os.replace``, so a killed run never leaves a torn entry.
"""

from __future__ import annotations

import base64
import datetime
import hashlib
import importlib
import importlib.metadata
import json
import logging
import os
import tempfile
import time
import zlib
from functools import lru_cache
from pathlib import Path
from typing import Any

import numpy as np

from ..perturbations import REGISTRY

log = logging.getLogger(__name__)

CACHE_FORMAT = 1
REPO = Path(__file__).resolve().parents[2]
DEFAULT_CACHE = REPO / ".cache" / "points"
#: harness source that computes a point with the default evaluator (files or folders)
SOURCE_FILES = ("conventions.py", "dataset.py", "operators.py", "perturbations.py", "metrics.py",
                "inference/__init__.py", "inference/api.py", "inference/problem.py", "inference/solution.py",
                "inference/solvers", "scenarios/evaluate.py", "scenarios/inference_eval.py")
_STALE_TMP_S = 3600.0


def cache_dir(explicit: str | Path | None = None) -> Path:
    """The point cache: explicit argument, else $HARNESS_CACHE_DIR, else <repo>/.cache/points."""
    return Path(explicit or os.environ.get("HARNESS_CACHE_DIR") or DEFAULT_CACHE)


@lru_cache(maxsize=256)
def _dataset_hash(folder: str, stamp: tuple) -> str:
    h = hashlib.sha256()
    for name in ("particles.parquet", "contacts.parquet", "walls.parquet", "dataset.json"):
        h.update(name.encode())
        h.update((Path(folder) / name).read_bytes())
    return h.hexdigest()


def dataset_hash(folder: str | Path) -> str:
    """sha256 of a dataset folder's four files (memoised on their sizes and mtimes)."""
    folder = Path(folder)
    stamp = tuple((p.stat().st_size, p.stat().st_mtime_ns) for p in sorted(folder.glob("*")) if p.is_file())
    return _dataset_hash(str(folder), stamp)


def _hash_paths(paths: list[Path], root: Path) -> str:
    h = hashlib.sha256()
    for p in sorted(paths):
        h.update(str(p.relative_to(root)).encode())
        h.update(p.read_bytes())
    return h.hexdigest()


@lru_cache(maxsize=32)
def source_hash(evaluator: str = "inference") -> str:
    """Hash of the harness files that compute a point (plus a custom evaluator's module file)."""
    root = REPO / "harness"
    paths: list[Path] = []
    for rel in SOURCE_FILES:
        p = root / rel
        if p.is_dir():
            paths += [f for f in p.rglob("*.py") if f.name != "cli.py"]  # a CLI never changes a number
        elif p.is_file():
            paths.append(p)
    if evaluator != "inference":
        module = importlib.import_module(evaluator.split(":")[0])
        if getattr(module, "__file__", None):
            paths.append(Path(module.__file__).resolve())
    return _hash_paths([p.resolve() for p in paths], Path("/"))


def solver_version(name: str | None) -> str:
    """Installed version of a solver package ('absent' if not installed)."""
    if not name:
        return "none"
    try:
        return importlib.metadata.version(name)
    except importlib.metadata.PackageNotFoundError:
        return "absent"


def chain_draws(chain) -> bool:
    """Whether any step of the chain draws random numbers (else seed and replicate do not matter)."""
    return any(REGISTRY.get(name, (None, True))[1] for name, _ in chain)


def key_material(point, canonical_inference: dict[str, Any]) -> dict[str, Any]:
    """Everything a point's result depends on, as a JSON-able dict."""
    random = chain_draws(point.chain)
    solver = canonical_inference.get("solver")
    return {
        "cache_format": CACHE_FORMAT,
        "evaluator": point.evaluator,
        "dataset_sha256": dataset_hash(point.dataset),
        "chain": [[name, params] for name, params in point.chain],
        "seed": point.seed if random else None,
        "replicate": point.replicate if random else None,
        "inference": canonical_inference,
        "solver": {"name": solver, "version": solver_version(solver)},
        "source_sha256": source_hash(point.evaluator),
    }


def point_key(material: dict[str, Any]) -> str:
    return hashlib.sha256(json.dumps(material, sort_keys=True, default=str).encode()).hexdigest()[:32]


def encode_array(a: np.ndarray) -> dict[str, Any]:
    """A compact JSON form: float32, zlib, base64."""
    a32 = np.ascontiguousarray(a, dtype=np.float32)
    return {"dtype": "float32", "shape": list(a32.shape),
            "data": base64.b64encode(zlib.compress(a32.tobytes(), 6)).decode("ascii")}


def decode_array(d: dict[str, Any]) -> np.ndarray:
    raw = zlib.decompress(base64.b64decode(d["data"]))
    return np.frombuffer(raw, dtype=d["dtype"]).reshape(d["shape"])


class PointCache:
    """A folder of ``<key>.json`` entries (``None`` folder: a cache that never hits, never stores)."""

    def __init__(self, folder: Path | None):
        self.folder = folder
        if folder is not None:
            folder.mkdir(parents=True, exist_ok=True)
            self._sweep_stale_tmp()

    def path(self, key: str) -> Path:
        assert self.folder is not None
        return self.folder / key[:2] / f"{key}.json"

    def get(self, key: str, need_arrays: bool = False) -> dict[str, Any] | None:
        """The stored entry, or None (missing, unreadable, or lacking the per-contact arrays asked for)."""
        if self.folder is None:
            return None
        path = self.path(key)
        try:
            entry = json.loads(path.read_text())
        except FileNotFoundError:
            return None
        except (OSError, ValueError) as err:
            log.warning("ignoring unreadable cache entry %s (%s)", path, err)
            return None
        if need_arrays and not entry.get("arrays"):
            return None
        return entry

    def put(self, key: str, entry: dict[str, Any]) -> None:
        """Store an entry atomically (temp file in the same folder, fsync, os.replace)."""
        if self.folder is None:
            return
        path = self.path(key)
        path.parent.mkdir(parents=True, exist_ok=True)
        entry = {**entry, "key": key,
                 "stored_utc": datetime.datetime.now(datetime.timezone.utc).isoformat(timespec="seconds")}
        fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=f".{key}.", suffix=".tmp")
        try:
            with os.fdopen(fd, "w") as fh:
                json.dump(entry, fh, default=_json_default)
                fh.flush()
                os.fsync(fh.fileno())
            os.replace(tmp, path)
        except BaseException:
            Path(tmp).unlink(missing_ok=True)
            raise

    def _sweep_stale_tmp(self) -> None:
        """Remove temp files left by killed runs (old enough not to belong to a live one)."""
        now = time.time()
        for tmp in self.folder.glob("*/.*.tmp"):
            try:
                if now - tmp.stat().st_mtime > _STALE_TMP_S:
                    tmp.unlink()
            except FileNotFoundError:
                pass


def _json_default(o: Any) -> Any:
    if isinstance(o, np.generic):
        return o.item()
    if isinstance(o, np.ndarray):
        return o.tolist()
    raise TypeError(f"not JSON-serialisable: {type(o).__name__}")
