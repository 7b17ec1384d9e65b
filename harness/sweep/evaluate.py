"""Point evaluators: a Point in, a PointResult (scalar metrics, optional per-contact arrays) out.

``inference`` (the default) perturbs the dataset, runs the point's method and measures the
errors (harness.sweep.inference_eval). Any other evaluator is named ``"module:function"``
(or "path/to/file.py:function") with the same signature; tests use that to plug in cheap
ones. ``run_point`` is the picklable wrapper every executor runs: it never raises.
"""

from __future__ import annotations

import importlib
import time
import traceback
from collections.abc import Callable
from typing import Any

from ..errors import UserError
from .point_result import PointResult, encode_array
from .spec import Point

Evaluator = Callable[[Point], PointResult]


def get_evaluator(name: str) -> Evaluator:
    """The evaluator registered under ``name`` or importable as ``module:function``."""
    if name == "inference":
        from .inference_eval import evaluate_inference
        return evaluate_inference
    module, _, func = name.rpartition(":")
    if not module or not func:
        raise UserError(f"unknown evaluator {name!r}: use 'inference' or 'module:function'")
    try:
        if module.endswith(".py"):
            from ..registry import _import_file
            from pathlib import Path
            return getattr(_import_file(Path(module).resolve()), func)
        return getattr(importlib.import_module(module), func)
    except (ImportError, AttributeError) as err:
        raise UserError(f"evaluator {name!r} cannot be imported ({type(err).__name__}: {err})") from None


def canonical_settings(point: Point) -> dict[str, Any]:
    """The inference settings in canonical form (all defaults filled in), for the cache key."""
    if point.evaluator == "inference":
        from .inference_eval import canonical_inference_settings
        return canonical_inference_settings(point.inference)
    return dict(sorted(point.inference.items()))


def run_point(point: Point) -> dict[str, Any]:
    """Evaluate one point; exceptions become a failed outcome carrying the message and traceback."""
    t0 = time.perf_counter()
    try:
        if point.plugins:
            from .spec import import_plugins
            import_plugins(point.plugins)
        res = get_evaluator(point.evaluator)(point)
        arrays = {k: encode_array(v) for k, v in res.arrays.items()} if point.contact_arrays else {}
        out = {"ok": True, "status": res.status, "metrics": {k: float(v) for k, v in res.metrics.items()},
               "arrays": arrays, "info": res.info, "elapsed_s": time.perf_counter() - t0}
        if res.forces_n is not None:
            out["forces"] = encode_array(res.forces_n, exact=True)
        return out
    except Exception as err:  # noqa: BLE001 -- a failing point is a result, not a crash
        return {"ok": False, "error": f"{type(err).__name__}: {err}", "traceback": traceback.format_exc(),
                "elapsed_s": time.perf_counter() - t0}
