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
from ..inference.api import InferenceSettings, centred_problem
from ..inference.methods import MethodResult, measured_inputs, method_name, run_method
from ..inference.metrics import Evaluation, measure
from ..inference.optimal_set import OptimalSet, examine
from ..mechanics.operators import stresses_from_forces
from ..data.perturbations import apply_chain
from ..io.readers import load_dataset, reader_for
from ..registry import EVALUATORS, METHODS, METRICS, SOLVERS, code_hash
from ..sweep.point_result import PointResult, decode_array, encode_array

if TYPE_CHECKING:
    from ..sweep.model import Point

log = logging.getLogger(__name__)


def parse_settings(table: dict[str, Any]) -> tuple[str, InferenceSettings | dict[str, Any]]:
    """(method name, its settings) from a point's [inference] table, parsed once: for a
    built-in Eq. 12 method (registered with ``eq12``) an InferenceSettings with what the
    method fixes merged in and every default filled in; an outside method's own settings
    as given, sorted (unknown method names fail here, before any point runs)."""
    name, own = method_name(table)
    fixed = METHODS.get(name).capabilities.get("eq12")
    if fixed is None:
        return name, dict(sorted(own.items()))
    return name, InferenceSettings.from_dict({**own, **fixed})


def canonical_inference_settings(table: dict[str, Any]) -> dict[str, Any]:
    """The settings in canonical form, for the cache key: ``method_name`` plus, for the
    built-in Eq. 12 methods, every InferenceSettings field with its default filled in."""
    name, settings = parse_settings(table)
    full = settings.to_dict() if isinstance(settings, InferenceSettings) else settings
    return {"method_name": name, **dict(sorted(full.items()))}


def perturbed(point: Point) -> tuple[Dataset, Dataset]:
    """(exact ground truth, perturbed dataset) of a point."""
    exact = load_dataset(point.dataset)
    return exact, apply_chain(exact, point.chain, point.seed, point.replicate)


def solve_point(point: Point) -> tuple[Dataset, Dataset, MethodResult]:
    """Perturb and run the point's method (status kept even when not optimal)."""
    exact, measured = perturbed(point)
    name, settings = parse_settings(point.settings)
    return exact, measured, run_method(METHODS.get(name), measured, settings)


def solve_and_examine(point: Point) -> tuple[Dataset, Dataset, MethodResult, OptimalSet | None]:
    """Solve the point, then, for a method that solved an Eq. 12 problem, certify its
    forces against the true ones and test whether the optimum pins them (spec 7a); the
    result carries the reported forces (the settings' selection where the optimum does not
    pin them) and the status corrected when the true forces beat the solver's point."""
    exact, measured, res = solve_point(point)
    if res.problem is None:
        return exact, measured, res, None
    settings = canonical_inference_settings(point.settings)
    verdict = examine(res.problem, res.forces_n, float(res.info.get("objective", np.nan)), res.status == "optimal",
                      tol=float(settings["tol"]), true_forces_n=measured.force_n,
                      centred=lambda: centred_problem(measured_inputs(measured), res.problem))
    reported, other = verdict.reported(res.forces_n, settings["selection"])
    info = {**res.info, **verdict.record()}
    if other is not None:
        info["other_optimal_forces"] = encode_array(other, exact=True)
    status = res.status
    if verdict.refuted:
        status, info["attempts"] = "inaccurate", [*info.get("attempts", []), verdict.refuted]
    return exact, measured, dataclasses.replace(res, forces_n=reported, status=status, info=info), verdict


def measure_point(exact: Dataset, measured: Dataset, forces_n: np.ndarray) -> tuple[dict[str, float], dict[str, np.ndarray]]:
    """Every registered metric and the per-contact arrays of one point's inferred forces."""
    unit = float(measured.meta.get("length_unit_m", 1.0))
    stress = stresses_from_forces(measured, np.nan_to_num(forces_n)) / unit**2
    ev = Evaluation(exact, measured, forces_n, stress)
    return measure(ev), ev.contact_arrays()


#: the metrics reported for the method's exact answer where it is known
EXACT_METRICS = ("f_e", "theta_e_deg", "zeroed_fraction")


def optimum_metrics(exact: Dataset, measured: Dataset, metrics: dict[str, float],
                    info: dict[str, Any]) -> dict[str, float]:
    """What the optimum says beyond the reported point's metrics: ``spread_<m>`` (how far
    each metric moves to the other point of a non-identified optimum, recorded in ``info``),
    ``exact_<m>`` (the metric of the method's exact answer, the true forces, where they
    attain an identified optimum) and ``optimum_moved``."""
    out: dict[str, float] = {"optimum_moved": float(info.get("optimum_moved", np.nan))}
    if "other_optimal_forces" in info:
        other, _ = measure_point(exact, measured, decode_array(info["other_optimal_forces"]))
        out.update({f"spread_{k}": abs(v - other[k]) for k, v in metrics.items() if k in other})
    if info.get("certified") and info.get("identified"):
        known, _ = measure_point(exact, measured, measured.force_n)
        out.update({f"exact_{k}": known[k] for k in EXACT_METRICS})
    return out


def evaluate_inference(point: Point) -> PointResult:
    """Perturb, infer, examine the optimum, measure one point."""
    exact, measured, res, _ = solve_and_examine(point)
    metrics, arrays = measure_point(exact, measured, res.forces_n)
    metrics.update(optimum_metrics(exact, measured, metrics, res.info))
    metrics["solve_time_s"] = res.solve_seconds
    info = {**res.info, "iterations": res.iterations}
    return PointResult(metrics=metrics, status=res.status, arrays=arrays, info=info, forces_n=res.forces_n)


def remeasure(point: Point, forces_n: np.ndarray, stored: dict[str, Any]) -> tuple[dict[str, float], dict[str, np.ndarray]]:
    """Metrics of a cached point from its stored entry (forces, info; no solve); the solve
    time is the stored one."""
    exact, measured = perturbed(point)
    metrics, arrays = measure_point(exact, measured, forces_n)
    metrics.update(optimum_metrics(exact, measured, metrics, stored.get("info", {})))
    metrics["solve_time_s"] = stored.get("metrics", {}).get("solve_time_s", float("nan"))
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
    h = hashlib.sha256((code_hash(measure_point) + code_hash(optimum_metrics)).encode())
    for e in METRICS.entries():
        h.update(f"{e.name}:{e.code_hash}".encode())
    return h.hexdigest()


def metrics_reported() -> list[str]:
    """Every registered metric, what the optimum says of them (optimum_metrics) and the solve time."""
    from ..inference.metrics import metric_names

    names = metric_names()
    return [*names, "optimum_moved", *(f"spread_{m}" for m in names), *(f"exact_{m}" for m in EXACT_METRICS),
            "solve_time_s"]


def _fields() -> dict[str, Any]:
    return {f.name: f.default for f in dataclasses.fields(InferenceSettings)}


EVALUATORS.register("inference", evaluate_inference, table="inference", settings=canonical_inference_settings,
                    key=key_parts, code=solve_and_examine, measure_code=measure_code, remeasure=remeasure,
                    fields=_fields(), metrics=metrics_reported)
