"""Run the points of one or more scenarios through the cache and an executor.

Points whose key is cached are served from disk; the others (deduplicated: equal keys
are computed once) run on the executor and are stored the moment each one finishes, so
an interrupted run loses only the points in flight. Failed points are reported, not
cached, and never stop the sweep.

Several runs may share one cache: a worker computes a point only while it holds the
point's lock file (``<key>.lock``, see ``harness.files.KeyLock``). A point locked by
another live process is deferred; its run waits for that entry (or for the lock to
go, the owner having failed or died) instead of computing it twice.
"""

from __future__ import annotations

import json
import logging
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import Any

from ..files import KeyLock
from .cache import PointCache, entry_matches, key_material, point_key
from .point_result import decode_array, encode_array
from .evaluate import canonical_settings, get_evaluator, run_point
from ..workers import DEFAULT_TIME_LIMIT_S, execute
from .spec import Point

log = logging.getLogger(__name__)


@dataclass
class PointRecord:
    """A point, its cache key and its outcome (``ok``, ``status``, ``metrics``, ``arrays`` or ``error``)."""

    point: Point
    key: str
    material: dict[str, Any]
    outcome: dict[str, Any]
    cached: bool

    @property
    def ok(self) -> bool:
        return bool(self.outcome.get("ok"))


@dataclass
class RunSummary:
    records: list[PointRecord]
    n_computed: int = 0
    n_cached: int = 0
    failures: list[PointRecord] = field(default_factory=list)
    wall_s: float = 0.0


def run_points(points: Sequence[Point], cache: PointCache, *, executor: str = "process", jobs: int = 1,
               scheduler: str | None = None, on_plan: Callable[[int, int], None] | None = None,
               on_done: Callable[[PointRecord], None] | None = None,
               time_limit_s: float | None = DEFAULT_TIME_LIMIT_S) -> RunSummary:
    """Evaluate every point (cache first). ``on_plan(n_cached, n_to_compute)`` and ``on_done(record)``
    let a caller show progress; records come back in the order of ``points``. A point still running
    after ``time_limit_s`` fails (harness.workers; None: no limit)."""
    t0 = time.perf_counter()
    materials = [key_material(p, canonical_settings(p)) for p in points]
    keys = [point_key(m) for m in materials]
    need_arrays = {k for p, k in zip(points, keys) if p.contact_arrays}
    outcomes: dict[str, tuple[dict, bool]] = {}
    todo: dict[str, int] = {}  # key -> index of the first point with that key
    metrics_code = _MeasureCode()
    for i, k in enumerate(keys):
        if k in outcomes or k in todo:
            continue
        entry = cache.get(k, need_arrays=k in need_arrays)
        code = metrics_code(points[i].evaluator)
        if entry is not None and code is not None and entry.get("metrics_code") != code:
            entry = _remeasure(points[i], entry, code, cache, k, k in need_arrays)
        if entry is not None:
            outcomes[k] = (entry, True)
        else:
            todo[k] = i
    n_cached = len(outcomes)
    if on_plan:
        on_plan(n_cached, len(todo))
    failures: list[PointRecord] = []
    tasks = {k: replace(points[i], contact_arrays=k in need_arrays) for k, i in todo.items()}

    def finish(k: str, outcome: dict[str, Any], cached: bool) -> None:
        rec = PointRecord(tasks[k], k, materials[todo[k]], outcome, cached=cached)
        if outcome.get("ok") and not cached:
            code = metrics_code(tasks[k].evaluator)
            if code is not None:
                outcome = {**outcome, "metrics_code": code}
            cache.put(k, {**outcome, "material": materials[todo[k]]})
        elif not outcome.get("ok"):
            failures.append(rec)
            log.warning("point failed: %s: %s", tasks[k].describe(), outcome.get("error"))
        outcomes[k] = (outcome, cached)
        if on_done:
            on_done(rec)

    pending = list(todo)
    while pending:
        guarded = [(tasks[k], _str(cache.lock_path(k)), _str(cache.path(k) if cache.folder else None))
                   for k in pending]
        deferred = []
        for j, outcome in execute(_claim_and_run, guarded, executor=executor, jobs=jobs, scheduler=scheduler,
                                  time_limit_s=time_limit_s):
            k = pending[j]
            if outcome.get("deferred"):
                deferred.append(k)
            elif outcome.get("stored_by_other"):
                entry = cache.get(k, need_arrays=k in need_arrays)
                if entry is None:  # unreadable after all: compute it ourselves next round
                    deferred.append(k)
                else:
                    finish(k, entry, True)
            else:
                try:
                    finish(k, outcome, False)
                finally:
                    _release(cache.lock_path(k))
        pending = _wait_for_others(deferred, cache, need_arrays, finish)
    records = [PointRecord(p, k, m, *outcomes[k]) for p, k, m in zip(points, keys, materials)]
    n_shared = sum(1 for k in todo if outcomes[k][1])
    return RunSummary(records, n_computed=len(todo) - n_shared, n_cached=n_cached + n_shared, failures=failures,
                      wall_s=time.perf_counter() - t0)


class _MeasureCode:
    """evaluator name -> the hash of its metric code (None: it cannot re-measure), computed once per run."""

    def __init__(self) -> None:
        self._known: dict[str, str | None] = {}

    def __call__(self, evaluator: str) -> str | None:
        if evaluator not in self._known:
            hook = get_evaluator(evaluator).capabilities["measure_code"]
            self._known[evaluator] = hook() if hook else None
        return self._known[evaluator]


def _str(path: Path | None) -> str | None:
    return None if path is None else str(path)


def _claim_and_run(task: tuple[Point, str | None, str | None]) -> dict[str, Any]:
    """Run in a worker: compute the point unless another process holds its lock or stored it meanwhile."""
    point, lock, entry = task
    if lock is None:
        return run_point(point)
    if _readable(entry, point.contact_arrays):
        return {"stored_by_other": True}
    try:
        claimed = KeyLock(lock).acquire()
    except OSError:  # a remote worker that does not see the cache's file system: no lock to share
        return run_point(point)
    if not claimed:
        return {"deferred": True}
    if _readable(entry, point.contact_arrays):  # stored between our two looks
        _release(Path(lock))
        return {"stored_by_other": True}
    return run_point(point)


def _readable(entry: str | None, need_arrays: bool) -> bool:
    """Whether the cache entry file exists, parses and (if asked) has the per-contact arrays."""
    if entry is None:
        return False
    try:
        data = json.loads(Path(entry).read_text())
    except (OSError, ValueError):
        return False
    return entry_matches(data, Path(entry).stem) and (bool(data.get("arrays")) or not need_arrays)


def _release(lock: Path | None) -> None:
    if lock is not None:
        lock.unlink(missing_ok=True)


def _wait_for_others(deferred: list[str], cache: PointCache, need_arrays: set[str],
                     finish: Callable[[str, dict[str, Any], bool], None], poll_s: float = 0.2) -> list[str]:
    """Wait until each deferred point is stored by its lock's owner (taken as cached) or its lock
    is gone or stale (returned, to compute here)."""
    waiting, free = list(deferred), []
    if waiting:
        log.info("%d point(s) are being computed by another run; waiting for them", len(waiting))
    while waiting:
        for k in list(waiting):
            entry = cache.get(k, need_arrays=k in need_arrays)
            if entry is not None:
                finish(k, entry, True)
                waiting.remove(k)
            elif KeyLock(cache.lock_path(k)).free():
                free.append(k)
                waiting.remove(k)
        if waiting:
            time.sleep(poll_s)
    return free


def _remeasure(point: Point, entry: dict[str, Any], metrics_code: str, cache: PointCache, key: str,
               need_arrays: bool) -> dict[str, Any] | None:
    """A cached point measured with other metric code: recompute its metrics from the stored
    forces (no solve) and store the entry again; None (recompute) if it kept no forces."""
    if "forces" not in entry:
        return None
    remeasure = get_evaluator(point.evaluator).capabilities["remeasure"]
    metrics, arrays = remeasure(point, decode_array(entry["forces"]), entry)
    entry = {**entry, "metrics": metrics, "metrics_code": metrics_code,
             "arrays": {k: encode_array(v) for k, v in arrays.items()} if need_arrays else entry.get("arrays", {})}
    cache.put(key, entry)
    log.info("re-measured cached point %s (metric code changed)", point.describe())
    return entry
