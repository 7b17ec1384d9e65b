"""Point evaluators: a Point in, a PointResult (scalar metrics, optional per-contact arrays) out.

``inference`` (the default) loads the dataset, applies the perturbation chain, infers the
forces and measures the errors against the ground truth. Any other evaluator is named
``"module:function"`` and has the same signature; tests use that to plug in cheap ones.
``run_point`` is the picklable wrapper every executor runs: it never raises.
"""

from __future__ import annotations

import importlib
import time
import traceback
from collections.abc import Callable
from dataclasses import dataclass, field
from functools import lru_cache
from typing import Any

import numpy as np

from ..dataset import Dataset
from ..errors import UserError
from .cache import encode_array
from .spec import Point


@dataclass
class PointResult:
    """What one point produces: named scalars, a solver status, per-contact arrays (true contacts only)."""

    metrics: dict[str, float]
    status: str = "ok"
    arrays: dict[str, np.ndarray] = field(default_factory=dict)


Evaluator = Callable[[Point], PointResult]


@lru_cache(maxsize=8)
def load_dataset(path: str) -> Dataset:
    """A dataset, loaded once per process."""
    return Dataset.load(path)


def get_evaluator(name: str) -> Evaluator:
    """The evaluator registered under ``name`` or importable as ``module:function``."""
    if name == "inference":
        from .inference_eval import evaluate_inference
        return evaluate_inference
    module, _, func = name.partition(":")
    if not func:
        raise UserError(f"unknown evaluator {name!r}: use 'inference' or 'module:function'")
    try:
        return getattr(importlib.import_module(module), func)
    except (ImportError, AttributeError) as err:
        raise UserError(f"evaluator {name!r} cannot be imported ({err})") from None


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
        res = get_evaluator(point.evaluator)(point)
        arrays = {k: encode_array(v) for k, v in res.arrays.items()} if point.contact_arrays else {}
        return {"ok": True, "status": res.status, "metrics": {k: float(v) for k, v in res.metrics.items()},
                "arrays": arrays, "elapsed_s": time.perf_counter() - t0}
    except Exception as err:  # noqa: BLE001 -- a failing point is a result, not a crash
        return {"ok": False, "error": f"{type(err).__name__}: {err}", "traceback": traceback.format_exc(),
                "elapsed_s": time.perf_counter() - t0}
