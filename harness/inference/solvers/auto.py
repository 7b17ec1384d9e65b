"""The default back-end "auto": the structured interior point ("ipm", harness.inference.
solvers.ipm_) for the forms it solves (methods 2 and 3 with 2-norms and exact cones) when
MKL is installed, Clarabel for every other form, and Clarabel whenever a back-end option
is given that the ipm does not take (e.g. ``linear_solver``): an option of one back-end
names that back-end. Both reach the same optimum (tests/test_inference_backends.py); the
ipm is the faster from 591 spheres up (results/inference_scaling/).
"""

from __future__ import annotations

import functools
import inspect
from typing import Any

from ..problem import Problem
from ..solution import Solution
from .clarabel_ import solve as clarabel_solve
from .ipm_ import solve as ipm_solve
from .ipm_ import supports as ipm_supports
from .mkl import mkl_available

#: keywords every back-end takes
COMMON_OPTIONS = ("tol", "max_iter", "time_limit", "verbose")


@functools.lru_cache(maxsize=1)
def _ipm_options() -> frozenset[str]:
    return frozenset(inspect.signature(ipm_solve).parameters) - {"problem"}


def choose(problem: Problem, options: dict[str, Any] | None = None) -> str:
    """The back-end "auto" uses for ``problem`` with these options: "ipm" or "clarabel"."""
    if ipm_supports(problem) or not mkl_available():
        return "clarabel"
    return "ipm" if set(options or ()) <= _ipm_options() else "clarabel"


def solve(problem: Problem, **options) -> Solution:
    """Solve with the back-end ``choose`` names."""
    return (ipm_solve if choose(problem, options) == "ipm" else clarabel_solve)(problem, **options)
