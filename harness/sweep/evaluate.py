"""Point evaluators: a Point in, a PointResult (scalar metrics, optional per-contact arrays) out.

Evaluators are registered (``harness.registry.EVALUATORS``, with the settings table they
read and their cache-key parts); a scenario names one by its registered name (default
``harness.registry.DEFAULT_EVALUATOR``) or as ``"module:function"`` / ``"path/to/file.py:function"``
with the same signature; tests use that to plug in cheap ones. ``run_point`` is the
picklable wrapper every executor runs: it never raises.
"""

from __future__ import annotations

import time
import traceback
from typing import Any

from ..registry import EVALUATORS, Entry
from .point_result import PointResult, encode_array  # noqa: F401 -- PointResult: re-exported for evaluators
from .model import Point


def get_evaluator(name: str) -> Entry:
    """The evaluator registered under ``name`` or importable as ``module:function`` (its
    ``obj`` evaluates a point, its ``capabilities`` declare the rest: harness.registry)."""
    return EVALUATORS.get(name)


def canonical_settings(point: Point) -> dict[str, Any]:
    """The point's settings in the evaluator's canonical form (defaults filled in), for the cache key."""
    canonical = get_evaluator(point.evaluator).capabilities["settings"]
    return canonical(point.settings) if canonical else dict(sorted(point.settings.items()))


def run_point(point: Point) -> dict[str, Any]:
    """Evaluate one point; exceptions become a failed outcome carrying the message and traceback."""
    t0 = time.perf_counter()
    try:
        if point.plugins:
            from .spec import import_plugins
            import_plugins(point.plugins)
        res = get_evaluator(point.evaluator).obj(point)
        arrays = {k: encode_array(v) for k, v in res.arrays.items()} if point.contact_arrays else {}
        out = {"ok": True, "status": res.status, "metrics": {k: float(v) for k, v in res.metrics.items()},
               "arrays": arrays, "info": res.info, "elapsed_s": time.perf_counter() - t0}
        if res.forces_n is not None:
            out["forces"] = encode_array(res.forces_n, exact=True)
        return out
    except Exception as err:  # noqa: BLE001 -- a failing point is a result, not a crash
        return {"ok": False, "error": f"{type(err).__name__}: {err}", "traceback": traceback.format_exc(),
                "elapsed_s": time.perf_counter() - t0}
