"""Run the points of one or more scenarios through the cache and an executor.

Points whose key is cached are served from disk; the others (deduplicated: equal keys
are computed once) run on the executor and are stored the moment each one finishes, so
an interrupted run loses only the points in flight. Failed points are reported, not
cached, and never stop the sweep.
"""

from __future__ import annotations

import logging
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field, replace
from typing import Any

from .cache import PointCache, decode_array, encode_array, key_material, metrics_code_hash, point_key
from .evaluate import canonical_settings, run_point
from .executors import execute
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
               on_done: Callable[[PointRecord], None] | None = None) -> RunSummary:
    """Evaluate every point (cache first). ``on_plan(n_cached, n_to_compute)`` and ``on_done(record)``
    let a caller show progress; records come back in the order of ``points``."""
    t0 = time.perf_counter()
    materials = [key_material(p, canonical_settings(p)) for p in points]
    keys = [point_key(m) for m in materials]
    need_arrays = {k for p, k in zip(points, keys) if p.contact_arrays}
    outcomes: dict[str, tuple[dict, bool]] = {}
    todo: dict[str, int] = {}  # key -> index of the first point with that key
    metrics_code = metrics_code_hash()
    for i, k in enumerate(keys):
        if k in outcomes or k in todo:
            continue
        entry = cache.get(k, need_arrays=k in need_arrays)
        if entry is not None and points[i].evaluator == "inference" and entry.get("metrics_code") != metrics_code:
            entry = _remeasure(points[i], entry, metrics_code, cache, k, k in need_arrays)
        if entry is not None:
            outcomes[k] = (entry, True)
        else:
            todo[k] = i
    n_cached = len(outcomes)
    if on_plan:
        on_plan(n_cached, len(todo))
    failures: list[PointRecord] = []
    tasks = [replace(points[i], contact_arrays=k in need_arrays) for k, i in todo.items()]
    task_keys = list(todo)
    for j, outcome in execute(run_point, tasks, executor=executor, jobs=jobs, scheduler=scheduler):
        k = task_keys[j]
        idx = todo[k]
        rec = PointRecord(tasks[j], k, materials[idx], outcome, cached=False)
        if outcome.get("ok"):
            if tasks[j].evaluator == "inference":
                outcome = {**outcome, "metrics_code": metrics_code}
            cache.put(k, {**outcome, "material": materials[idx]})
        else:
            failures.append(rec)
            log.warning("point failed: %s: %s", tasks[j].describe(), outcome.get("error"))
        outcomes[k] = (outcome, False)
        if on_done:
            on_done(rec)
    records = [PointRecord(p, k, m, *outcomes[k]) for p, k, m in zip(points, keys, materials)]
    return RunSummary(records, n_computed=len(todo), n_cached=n_cached, failures=failures,
                      wall_s=time.perf_counter() - t0)


def _remeasure(point: Point, entry: dict[str, Any], metrics_code: str, cache: PointCache, key: str,
               need_arrays: bool) -> dict[str, Any] | None:
    """A cached point measured with other metric code: recompute its metrics from the stored
    forces (no solve) and store the entry again; None (recompute) if it kept no forces."""
    from .inference_eval import remeasure

    if "forces" not in entry:
        return None
    metrics, arrays = remeasure(point, decode_array(entry["forces"]))
    metrics["solve_time_s"] = entry.get("metrics", {}).get("solve_time_s", float("nan"))
    entry = {**entry, "metrics": metrics, "metrics_code": metrics_code,
             "arrays": {k: encode_array(v) for k, v in arrays.items()} if need_arrays else entry.get("arrays", {})}
    cache.put(key, entry)
    log.info("re-measured cached point %s (metric code changed)", point.describe())
    return entry
