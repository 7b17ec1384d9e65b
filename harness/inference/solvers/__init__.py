"""Solver back-ends: one module per solver, all with ``solve(problem, **options) -> Solution``.

A registry maps names to modules, imported on first use, so a missing solver is a
clear error naming the package to install.
"""

from __future__ import annotations

import importlib
from typing import Callable

from ...errors import UserError
from ..problem import Problem
from ..solution import Solution

#: solver name -> (module, pip package)
REGISTRY: dict[str, tuple[str, str]] = {
    "clarabel": ("harness.inference.solvers.clarabel_", "clarabel"),
    "osqp": ("harness.inference.solvers.osqp_", "osqp"),
    "cvxpy": ("harness.inference.solvers.cvxpy_", "cvxpy"),
}


class SolverNotAvailable(UserError, ImportError):
    """The requested solver is unknown or its package is not installed."""


def get_solver(name: str) -> Callable[..., Solution]:
    """The ``solve`` function of back-end ``name``."""
    if name not in REGISTRY:
        raise SolverNotAvailable(f"unknown solver {name!r}; choose from {sorted(REGISTRY)}")
    module, package = REGISTRY[name]
    try:
        importlib.import_module(package)
    except ImportError:
        raise SolverNotAvailable(
            f"solver {name!r} needs the {package!r} package: pip install {package}") from None
    return importlib.import_module(module).solve


def available_solvers() -> list[str]:
    """Registered solvers whose package imports."""
    out = []
    for name in REGISTRY:
        try:
            get_solver(name)
        except SolverNotAvailable:
            continue
        out.append(name)
    return out


def solve(problem: Problem, solver: str = "clarabel", **options) -> Solution:
    """Solve ``problem`` with back-end ``solver`` (options are the back-end's keywords)."""
    return get_solver(solver)(problem, **options)
