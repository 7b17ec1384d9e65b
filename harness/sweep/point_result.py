"""What one scenario point produces, whatever evaluated it."""

from __future__ import annotations

import base64
import zlib
from dataclasses import dataclass, field
from typing import Any

import numpy as np


@dataclass
class PointResult:
    """Named scalar metrics, the solver status, per-contact arrays (true contacts only),
    JSON-able ``info`` (solver, attempt, ...) and, for the default evaluator, the inferred
    forces (N_c, 3) N, kept in the cache so that metrics can be recomputed without a solve."""

    metrics: dict[str, float]
    status: str = "ok"
    arrays: dict[str, np.ndarray] = field(default_factory=dict)
    info: dict[str, Any] = field(default_factory=dict)
    forces_n: np.ndarray | None = None


def encode_array(a: np.ndarray, exact: bool = False) -> dict[str, Any]:
    """A compact JSON form: float32 (float64 when ``exact``), zlib, base64."""
    dtype = "float64" if exact else "float32"
    arr = np.ascontiguousarray(a, dtype=dtype)
    return {"dtype": dtype, "shape": list(arr.shape),
            "data": base64.b64encode(zlib.compress(arr.tobytes(), 6)).decode("ascii")}


def decode_array(d: dict[str, Any]) -> np.ndarray:
    raw = zlib.decompress(base64.b64decode(d["data"]))
    return np.frombuffer(raw, dtype=d["dtype"]).reshape(d["shape"])
