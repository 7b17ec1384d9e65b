"""The default back-end "auto": the structured interior point ("ipm", harness.inference.
solvers.ipm_) for the forms it solves (methods 2 and 3, literal sums of norms, exact cones) when
MKL is installed, Clarabel for every other form, and Clarabel whenever a back-end option
is given that the ipm does not take (e.g. ``linear_solver``): an option of one back-end
names that back-end. Which forms the ipm solves is what it declares at registration
(harness.inference.solvers.FORMS). A ``cache`` (ipm_.ReuseCache) goes to the ipm only. Both reach the same optimum (tests/test_inference_backends.py); the
ipm is the faster from 591 spheres up (results/inference_scaling/).
"""

from __future__ import annotations

import functools
import inspect
from typing import Any

from ..problem import Problem
from ..solution import Solution
from . import unsupported
from .clarabel_ import solve as clarabel_solve
from .ipm_ import ReuseCache
from .ipm_ import solve as ipm_solve
from .mkl import mkl_available

#: keywords every back-end takes
COMMON_OPTIONS = ("tol", "max_iter", "time_limit", "verbose")


@functools.lru_cache(maxsize=1)
def _ipm_options() -> frozenset[str]:
    return frozenset(inspect.signature(ipm_solve).parameters) - {"problem", "cache"}


def choose(problem: Problem, options: dict[str, Any] | None = None) -> str:
    """The back-end "auto" uses for ``problem`` with these options: "ipm" or "clarabel"."""
    if unsupported("ipm", problem) or not mkl_available():
        return "clarabel"
    return "ipm" if set(options or ()) <= _ipm_options() else "clarabel"


def solve(problem: Problem, *, cache: ReuseCache | None = None, **options) -> Solution:
    """Solve with the back-end ``choose`` names."""
    if choose(problem, options) == "ipm":
        return ipm_solve(problem, cache=cache, **options)
    return clarabel_solve(problem, **options)
