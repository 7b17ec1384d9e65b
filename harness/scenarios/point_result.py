"""What one scenario point produces, whatever evaluated it."""

from __future__ import annotations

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
