"""Inference methods: the interface every method meets, built-in or plugged in.

A method is a callable ``method(measured, settings) -> MethodResult``:

- ``measured``: the perturbed Dataset of one point *without* its true forces and without
  the flag saying which contacts are virtual (exactly what an experiment gives);
- ``settings``: a dict of the method's own options (from the scenario's ``[inference]``
  table or a suite file), without the key ``method``; a built-in Eq. 12 method (registered
  with ``eq12=``, the settings it fixes) also takes them parsed, as an InferenceSettings
  (what the default evaluator passes);
- it returns a MethodResult: forces per contact (N_c, 3) in N (on p by q, spec section 2)
  and a status from ``harness.inference.STATUSES``, plus timings and iterations if known.

Register a method with ``@METHODS.register("name")`` (harness.registry), an entry point in
the group ``harness.methods``, or name it as "path/to/file.py:function" / "module:function".
The built-ins below are the paper's three methods and two variants of method 3, all
solving Eq. 12 through a solver back-end (``harness.registry.SOLVERS``).
"""

from __future__ import annotations

import dataclasses
import math
import time
from dataclasses import dataclass, field
from typing import TYPE_CHECKING, Any

import numpy as np

from ..data.dataset import Dataset
from ..errors import UserError
from ..registry import METHODS, Entry
from .solution import STATUSES

if TYPE_CHECKING:
    from .api import InferenceSettings



@dataclass(frozen=True)
class MethodResult:
    """What a method returns. ``forces_n`` (N_c, 3) N; ``status`` one of STATUSES (only
    "optimal" results enter means and fits); ``solve_seconds`` wall time of the solve;
    ``info``: anything JSON-able worth keeping (solver, formulation, attempt, objective)."""

    forces_n: np.ndarray
    status: str = "optimal"
    solve_seconds: float = math.nan
    iterations: int | None = None
    info: dict[str, Any] = field(default_factory=dict)
    #: the Eq. 12 problem solved, for a method that solves one (not cached): lets the
    #: evaluator certify the forces against the truth and test whether the optimum pins them
    problem: Any = field(default=None, compare=False, repr=False)


class MethodError(UserError, RuntimeError):
    """A method broke its contract (wrong shape, NaN forces when optimal, an exception)."""


def measured_inputs(ds: Dataset) -> Dataset:
    """What a method may see: the dataset without true forces and without the virtual flags."""
    return ds.replace(force_n=None, contact_virtual=None)


def run_method(entry: Entry, measured: Dataset, settings: dict[str, Any] | InferenceSettings) -> MethodResult:
    """Call a registered method on the measured inputs and check what it returns."""
    who = f"method {entry.name!r} ({entry.origin})"
    t0 = time.perf_counter()
    try:
        res = entry.obj(measured_inputs(measured), dict(settings) if isinstance(settings, dict) else settings)
    except UserError as err:
        raise MethodError(f"{who}: {err}") from None
    except Exception as err:  # noqa: BLE001 -- the plugin's failure, named
        raise MethodError(f"{who} raised {type(err).__name__}: {err}") from err
    elapsed = time.perf_counter() - t0
    if not isinstance(res, MethodResult):
        raise MethodError(f"{who} returned {type(res).__name__}, not a harness.inference.methods.MethodResult")
    f = np.asarray(res.forces_n, float)
    if f.shape != (measured.n_contacts, 3):
        raise MethodError(f"{who} returned forces of shape {f.shape}; expected ({measured.n_contacts}, 3), "
                          "one row per contact of the measured dataset")
    if res.status not in STATUSES:
        raise MethodError(f"{who} returned status {res.status!r}; use one of {', '.join(STATUSES)}")
    if res.status == "optimal" and not np.isfinite(f).all():
        bad = np.flatnonzero(~np.isfinite(f).all(axis=1))
        raise MethodError(f"{who} returned non-finite forces at {len(bad)} contact(s) (first: row {bad[0]}) "
                          "with status optimal")
    seconds = res.solve_seconds if math.isfinite(res.solve_seconds) else elapsed
    return dataclasses.replace(res, forces_n=f, solve_seconds=seconds)


def method_name(inference: dict[str, Any]) -> tuple[str, dict[str, Any]]:
    """(registered method name, its settings) from a scenario's inference table: an integer
    ``method`` (1, 2, 3, the default 3) names a built-in Eq. 12 method."""
    settings = dict(inference)
    m = settings.pop("method", 3)
    if isinstance(m, bool) or not isinstance(m, (int, str)):
        raise UserError(f"inference method must be 1, 2, 3 or a method name, not {m!r}")
    if isinstance(m, int):
        if m not in (1, 2, 3):
            raise UserError(f"inference method must be 1, 2 or 3 (or a method name), not {m}")
        return f"method{m}", settings
    return m, settings


# ---- the built-ins: Eq. 12 through a solver back-end ----------------------------------

def _eq12(measured: Dataset, settings: dict[str, Any] | InferenceSettings, **fixed: Any) -> MethodResult:
    from .api import InferenceSettings, infer
    from .solvers.ipm_ import process_cache

    given = settings.to_dict() if isinstance(settings, InferenceSettings) else settings
    clash = {k for k in fixed if k in given and given[k] != fixed[k]}
    if clash:
        raise UserError(f"settings {sorted(clash)} are fixed by this method ({fixed})")
    s = settings if isinstance(settings, InferenceSettings) else InferenceSettings.from_dict({**settings, **fixed})
    res = infer(measured, s, require_optimal=False, examine=False, solver_cache=process_cache())
    sol = res.solution
    info = {"solver": sol.solver, "solver_version": sol.solver_version, "formulation": sol.formulation,
            "objective": sol.objective, "native_status": sol.native_status}
    info.update(attempt=sol.attempt, attempts=list(sol.attempts), degenerate=bool(sol.degenerate))
    return MethodResult(sol.forces_n, sol.status, sol.solve_seconds, sol.iterations, info, problem=res.problem)


#: built-in name -> (what Eq. 12 settings it fixes, description)
BUILTIN_EQ12: dict[str, tuple[dict[str, Any], str]] = {
    "method1": ({"method": 1}, "method 1: min |K_st f - b| s.t. K_eq f = 0; lever arms from the origin, kappa = 1"),
    "method2": ({"method": 2}, "method 2: min lambda |K_eq f| + |K_st f - b|; lever arms from the origin, kappa = 1"),
    "method3": ({"method": 3}, "method 3 (the paper's Eq. 12): min lambda |K_eq f|_j + |K_st f - b|_j, exact cones"),
    "squared": ({"method": 3, "objective": "squared"},
                "method 3 with squared norms (the Gaussian maximum-likelihood QP)"),
    "pyramid": ({"method": 3, "cone": "pyramid"},
                "method 3 with the friction cone replaced by an inscribed pyramid (8 facets)"),
}


def _builtin(fixed: dict[str, Any]):
    def method(measured: Dataset, settings: dict[str, Any]) -> MethodResult:
        return _eq12(measured, settings, **fixed)
    return method


for _name, (_fixed, _text) in BUILTIN_EQ12.items():
    METHODS.register(_name, _builtin(_fixed), description=_text, eq12=_fixed)
