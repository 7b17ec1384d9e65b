"""The default point evaluator: perturb a ground-truth dataset, run a registered method on
what an experiment would see, measure the errors with every registered metric.

Registered as the evaluator "inference" (harness.registry.EVALUATORS), reading the
scenario's ``[inference]`` table. It is split in two so that the cache can tell them apart: ``solve_point`` (dataset, chain,
method: what the cache key covers) and ``measure_point`` (the metrics, recomputed from the
cached forces whenever a metric changes, without a solve). Errors follow spec section 7
(harness.inference.metrics): the inferred stresses K_st f / V use the perturbed geometry, as an
experimenter would, converted back to pascals when the chain changed the length unit; the
reference stresses are the exact ground-truth ones, so deleted contacts count as an error.
"""

from __future__ import annotations

import dataclasses
import hashlib
import logging
from typing import TYPE_CHECKING, Any

import numpy as np

from ..data.dataset import Dataset
from ..errors import UserError
from ..inference.methods import BUILTIN_EQ12, MethodResult, method_name, run_method
from ..inference.metrics import Evaluation, measure
from ..mechanics.operators import stresses_from_forces
from ..data.perturbations import apply_chain
from ..io.readers import load_dataset, reader_for
from ..registry import EVALUATORS, METHODS, METRICS, SOLVERS, code_hash
from ..sweep.point_result import PointResult

if TYPE_CHECKING:
    from ..sweep.model import Point

log = logging.getLogger(__name__)


def canonical_inference_settings(settings: dict[str, Any]) -> dict[str, Any]:
    """The settings in canonical form, for the cache key: ``method_name`` plus, for the
    built-in Eq. 12 methods, every InferenceSettings field with its default filled in
    (lam: 1 for methods 2/3); an outside method's own settings as given, sorted."""
    from ..inference import InferenceSettings
    from ..inference.problem import DEFAULT_LAMBDA

    name, own = method_name(settings)
    if name not in BUILTIN_EQ12:
        METHODS.get(name)  # unknown names fail here, before any point runs
        return {"method_name": name, **dict(sorted(own.items()))}
    fixed = BUILTIN_EQ12[name][0]
    known = [f.name for f in dataclasses.fields(InferenceSettings)]
    unknown = sorted(set(own) - set(known))
    if unknown:
        raise UserError(f"unknown setting(s) {', '.join(unknown)} for method {name!r}; known: {', '.join(known)}")
    merged = {**own, **fixed}
    try:
        full = InferenceSettings(**{k: (tuple(sorted(v.items())) if k == "solver_options" else v)
                                    for k, v in merged.items()})
    except TypeError as err:
        known = [f.name for f in dataclasses.fields(InferenceSettings)]
        raise UserError(f"inference settings {settings}: {err}; known: {', '.join(known)}") from None
    if full.lam is None and full.method in (2, 3):
        full = dataclasses.replace(full, lam=DEFAULT_LAMBDA[full.method])
    if full.lam is not None:
        full = dataclasses.replace(full, lam=float(full.lam))
    return {"method_name": name, **dict(sorted(full.to_dict().items()))}


def method_settings(canonical: dict[str, Any]) -> tuple[str, dict[str, Any]]:
    """(method name, the settings it is called with) from the canonical form."""
    settings = {k: v for k, v in canonical.items() if k != "method_name"}
    name = canonical["method_name"]
    if name in BUILTIN_EQ12:
        for k in BUILTIN_EQ12[name][0]:
            settings.pop(k, None)
    return name, settings


def perturbed(point: Point) -> tuple[Dataset, Dataset]:
    """(exact ground truth, perturbed dataset) of a point."""
    exact = load_dataset(point.dataset)
    return exact, apply_chain(exact, point.chain, point.seed, point.replicate)


def solve_point(point: Point) -> tuple[Dataset, Dataset, MethodResult]:
    """Perturb and run the point's method (status kept even when not optimal)."""
    exact, measured = perturbed(point)
    name, settings = method_settings(canonical_inference_settings(point.settings))
    return exact, measured, run_method(METHODS.get(name), measured, settings)


def measure_point(exact: Dataset, measured: Dataset, forces_n: np.ndarray) -> tuple[dict[str, float], dict[str, np.ndarray]]:
    """Every registered metric and the per-contact arrays of one point's inferred forces."""
    unit = float(measured.meta.get("length_unit_m", 1.0))
    stress = stresses_from_forces(measured, np.nan_to_num(forces_n)) / unit**2
    ev = Evaluation(exact, measured, forces_n, stress)
    return measure(ev), ev.contact_arrays()


def evaluate_inference(point: Point) -> PointResult:
    """Perturb, infer, measure one point."""
    exact, measured, res = solve_point(point)
    metrics, arrays = measure_point(exact, measured, res.forces_n)
    metrics["solve_time_s"] = res.solve_seconds
    info = {**res.info, "iterations": res.iterations}
    return PointResult(metrics=metrics, status=res.status, arrays=arrays, info=info, forces_n=res.forces_n)


def remeasure(point: Point, forces_n: np.ndarray, stored: dict[str, float]) -> tuple[dict[str, float], dict[str, np.ndarray]]:
    """Metrics of a cached point from its stored forces (no solve); the solve time is the stored one."""
    exact, measured = perturbed(point)
    metrics, arrays = measure_point(exact, measured, forces_n)
    metrics["solve_time_s"] = stored.get("solve_time_s", float("nan"))
    return metrics, arrays


def key_parts(point: Point, canonical: dict[str, Any]) -> dict[str, Any]:
    """Cache-key parts of a point beyond ``solve_point``'s code: the method's and the
    back-end's names, versions and code, and the dataset reader's code (all picked by name
    at run time)."""
    name, solver = canonical["method_name"], canonical.get("solver")
    method = METHODS.get(name)
    code = {"method": method.code_hash, "reader": reader_for(point.dataset).code_hash}
    if solver:
        code["solver"] = SOLVERS.get(solver).code_hash
    return {"method": {"name": name, "version": method.version},
            "solver": {"name": solver, "version": solver_version(solver)}, "code": code}


def solver_version(name: str | None) -> str:
    """Version of a registered solver back-end ('absent' if not registered, 'none' if no name)."""
    if not name:
        return "none"
    return SOLVERS.get(name).version if name in SOLVERS else "absent"


def measure_code() -> str:
    """Hash of every registered metric's code and of the code that measures a point: an
    entry measured with another hash is re-measured from its stored forces."""
    h = hashlib.sha256(code_hash(measure_point).encode())
    for e in METRICS.entries():
        h.update(f"{e.name}:{e.code_hash}".encode())
    return h.hexdigest()


def metrics_reported() -> list[str]:
    """Every registered metric and the solve time."""
    from ..inference.metrics import metric_names

    return [*metric_names(), "solve_time_s"]


def _fields() -> dict[str, Any]:
    from ..inference import InferenceSettings

    return {f.name: f.default for f in dataclasses.fields(InferenceSettings)}


EVALUATORS.register("inference", evaluate_inference, table="inference", settings=canonical_inference_settings,
                    key=key_parts, code=solve_point, measure_code=measure_code, remeasure=remeasure,
                    fields=_fields(), metrics=metrics_reported)
