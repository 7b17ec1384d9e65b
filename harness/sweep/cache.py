"""On-disk point cache: one JSON file per point, named by a hash of everything the point depends on.

The key covers the dataset's content, the perturbation chain (and its seed/replicate when
the chain draws random numbers), the evaluator's settings in its canonical form, and the
code the point runs, read from what is registered: each step's code, the evaluator's and
the parts the evaluator declares (``key``: e.g. the method's, the back-end's and the
reader's; ``harness.registry.code_hash``: a function's source and the functions it calls),
with outside plugins' versions. Adding a perturbation or editing an unrelated one changes
no other point's key. An evaluator that declares ``remeasure`` keeps its metrics out of the
key: an entry keeps the forces and the hash of the metric code it was measured with, and a
change of a metric re-measures the stored forces without a solve (``harness.sweep.runner``).
Nothing else (plot options, labels, titles) enters it. Entries are written to a temporary
file and moved into place with ``os.replace``, so a killed run never leaves a torn entry.
Each entry carries its key and key material, checked on read: an entry filed under another
key (a copied or renamed file) is a miss, with a warning. A cache that cannot be written
(read-only, full) is used for reading only: a warning, and the run goes on without storing.
"""

from __future__ import annotations

import datetime
import hashlib
import json
import logging
import os
import time
from functools import lru_cache
from pathlib import Path
from typing import Any

from ..files import STALE_TMP_S, atomic_write_text, json_default
from ..data.perturbations import chain_draws
from ..paths import DEFAULT_POINT_CACHE
from ..registry import EVALUATORS, PERTURBATIONS, code_hash

log = logging.getLogger(__name__)

CACHE_FORMAT = 2
DEFAULT_CACHE = DEFAULT_POINT_CACHE


def cache_dir(explicit: str | Path | None = None) -> Path:
    """The point cache: explicit argument, else $HARNESS_CACHE_DIR, else <repo>/.cache/points."""
    return Path(explicit or os.environ.get("HARNESS_CACHE_DIR") or DEFAULT_CACHE)


@lru_cache(maxsize=256)
def _dataset_hash(folder: str, stamp: tuple) -> str:
    h = hashlib.sha256()
    for path in sorted(p for p in Path(folder).iterdir() if p.is_file()):
        h.update(path.name.encode())
        h.update(path.read_bytes())
    return h.hexdigest()


def dataset_hash(folder: str | Path) -> str:
    """sha256 of every file of a dataset folder, whatever its format (Parquet or CSV tables,
    another engine's dumps), memoised on their sizes and mtimes."""
    folder = Path(folder)
    stamp = tuple((p.stat().st_size, p.stat().st_mtime_ns) for p in sorted(folder.glob("*")) if p.is_file())
    return _dataset_hash(str(folder), stamp)


def code_material(point, canonical: dict[str, Any]) -> dict[str, str]:
    """Hashes of the code a point runs: the evaluator's, each step's, and those its evaluator
    declares (``key``'s ``"code"``)."""
    return _code(point, _declared(point, canonical))


def _code(point, declared: dict[str, Any]) -> dict[str, str]:
    code = {"evaluator": _evaluator_hash(point.evaluator)}
    for k, (name, _) in enumerate(point.chain):
        code[f"step{k}:{name}"] = PERTURBATIONS.get(name).code_hash
    code.update(declared.get("code", {}))
    return code


def _declared(point, canonical: dict[str, Any]) -> dict[str, Any]:
    key = EVALUATORS.get(point.evaluator).capabilities["key"]
    return key(point, canonical) if key else {}


@lru_cache(maxsize=32)
def _evaluator_hash(evaluator: str) -> str:
    return code_hash(EVALUATORS.get(evaluator).capabilities["code"])


def key_material(point, canonical: dict[str, Any]) -> dict[str, Any]:
    """Everything a point's result depends on, as a JSON-able dict (the settings under the
    name of the evaluator's table)."""
    random = chain_draws(point.chain)
    declared = _declared(point, canonical)
    code = _code(point, declared)
    return {
        **{k: v for k, v in declared.items() if k != "code"},
        "cache_format": CACHE_FORMAT,
        "evaluator": point.evaluator,
        "dataset_sha256": dataset_hash(point.dataset),
        "chain": [[name, params] for name, params in point.chain],
        "seed": point.seed if random else None,
        "replicate": point.replicate if random else None,
        EVALUATORS.get(point.evaluator).capabilities["table"]: canonical,
        "code": code,
        "source_sha256": hashlib.sha256(json.dumps(code, sort_keys=True).encode()).hexdigest(),
    }


def point_key(material: dict[str, Any]) -> str:
    return hashlib.sha256(json.dumps(material, sort_keys=True, default=str).encode()).hexdigest()[:32]


class PointCache:
    """A folder of ``<key>.json`` entries (``None`` folder: a cache that never hits, never stores)."""

    def __init__(self, folder: Path | None):
        self.folder = folder
        #: why entries are not stored ("" while they are)
        self.unwritable = ""
        if folder is not None:
            try:
                folder.mkdir(parents=True, exist_ok=True)
                self._sweep_stale_tmp()
            except OSError as err:
                self._cannot_write(err)

    def path(self, key: str) -> Path:
        assert self.folder is not None
        return self.folder / key[:2] / f"{key}.json"

    def lock_path(self, key: str) -> Path | None:
        """The lock file a process holds while it computes ``key`` (None: no cache, no lock)."""
        return None if self.folder is None else self.folder / key[:2] / f"{key}.lock"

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
        if not entry_matches(entry, key):
            log.warning("ignoring cache entry %s: it was stored under another key (%s); recomputing", path,
                        entry.get("key") if isinstance(entry, dict) else "none")
            return None
        if need_arrays and not entry.get("arrays"):
            return None
        return entry

    def put(self, key: str, entry: dict[str, Any]) -> None:
        """Store an entry atomically (harness.files: a temporary sibling, fsync, os.replace)."""
        if self.folder is None or self.unwritable:
            return
        entry = {**entry, "key": key,
                 "stored_utc": datetime.datetime.now(datetime.timezone.utc).isoformat(timespec="seconds")}
        try:
            atomic_write_text(self.path(key), json.dumps(entry, default=json_default))
        except OSError as err:
            self._cannot_write(err)

    def _cannot_write(self, err: OSError) -> None:
        self.unwritable = f"{self.folder}: cannot be written ({err.strerror or err}); going on without storing points"
        log.warning("point cache %s", self.unwritable)

    def _sweep_stale_tmp(self) -> None:
        """Remove temporaries left by killed runs (old enough not to belong to a live one)."""
        now = time.time()
        for tmp in self.folder.glob("*/.*.tmp-*"):
            try:
                if now - tmp.stat().st_mtime > STALE_TMP_S:
                    tmp.unlink()
            except FileNotFoundError:
                pass


def entry_matches(entry: Any, key: str) -> bool:
    """Whether a decoded entry is the one of ``key``: it says so, and its key material hashes to it
    (entries without material, written by a run that stored none, are judged on their key)."""
    if not isinstance(entry, dict) or entry.get("key") != key:
        return False
    return "material" not in entry or point_key(entry["material"]) == key
