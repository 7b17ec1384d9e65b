"""Solver back-ends: one module per solver, all with ``solve(problem, **options) -> Solution``.

Each built-in back-end registers in ``harness.registry.SOLVERS`` when its package imports
(the qpsolvers pattern); one whose package is missing is listed as not importing, with the
package to install. Outside back-ends register the same way (entry-point group
``harness.solvers``, or "file.py:function").
"""

from __future__ import annotations

import importlib
import importlib.metadata
import importlib.util
from typing import Callable

from ...errors import UserError
from ...registry import SOLVERS, NotRegistered, RegistrationError
from ..problem import Problem
from ..solution import Solution

#: built-in back-ends: solver name -> (module, pip package)
REGISTRY: dict[str, tuple[str, str]] = {
    "auto": ("harness.inference.solvers.auto", "clarabel"),
    "ipm": ("harness.inference.solvers.ipm_", "mkl"),
    "clarabel": ("harness.inference.solvers.clarabel_", "clarabel"),
    "osqp": ("harness.inference.solvers.osqp_", "osqp"),
    "cvxpy": ("harness.inference.solvers.cvxpy_", "cvxpy"),
}
#: the back-end used when none is named
DEFAULT_SOLVER = "auto"
#: the problem forms a built-in back-end solves, declared at registration (capability
#: ``forms``): Problem field -> the values it takes, with why the others are refused; a
#: back-end absent here takes every form
FORMS: dict[str, dict[str, tuple[tuple, str]]] = {
    "ipm": {"method": ((2, 3), "method 1 (equilibrium as a hard constraint)"),
            "objective": (("norm",), "the squared objective"),
            "cone": (("soc",), "the pyramid friction constraint")},
}


class SolverNotAvailable(UserError, ImportError):
    """The requested solver is unknown or its package is not installed."""


class _Backend:
    """A built-in back-end's ``solve``, imported on first use (cvxpy takes seconds to import)."""

    def __init__(self, module: str):
        self.module = module
        self.__module__, self.__doc__ = module, f"solve(problem, **options) of {module}"

    def __call__(self, problem: Problem, **options) -> Solution:
        return self.load_target()(problem, **options)

    def load_target(self) -> Callable[..., Solution]:
        return importlib.import_module(self.module).solve


def _installed(package: str) -> bool:
    """A package importable, or a distribution without a module (the mkl wheel's libraries)."""
    if importlib.util.find_spec(package) is not None:
        return True
    try:
        importlib.metadata.version(package)
    except importlib.metadata.PackageNotFoundError:
        return False
    return True


def _register_builtins() -> None:
    for name, (module, package) in REGISTRY.items():
        if not _installed(package):
            SOLVERS.mark_broken(name, "built-in", f"needs the {package!r} package: pip install {package}")
            continue
        SOLVERS.register(name, _Backend(module), version=importlib.metadata.version(package), package=package,
                         origin="built-in", description=f"{name} back-end ({module})", forms=FORMS.get(name))


def get_solver(name: str) -> Callable[..., Solution]:
    """The ``solve`` function of back-end ``name``."""
    try:
        return SOLVERS.get(name).obj
    except (NotRegistered, RegistrationError) as err:
        raise SolverNotAvailable(str(err)) from None


def unsupported(name: str, problem: Problem) -> str:
    """Why back-end ``name`` does not solve ``problem``'s form, from the ``forms`` it declared
    at registration ("" when it does, or when it declared none)."""
    forms = SOLVERS.get(name).capabilities.get("forms") or {}
    for field, (allowed, why) in forms.items():
        if getattr(problem, field) not in allowed:
            return why
    return ""


def available_solvers() -> list[str]:
    """Registered solvers whose package imports."""
    return SOLVERS.names()


def solve(problem: Problem, solver: str = DEFAULT_SOLVER, **options) -> Solution:
    """Solve ``problem`` with back-end ``solver`` (options are the back-end's keywords)."""
    return get_solver(solver)(problem, **options)


_register_builtins()
