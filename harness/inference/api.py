"""High-level inference: Dataset + settings -> InferenceResult (forces, solve report, errors)."""

from __future__ import annotations

import dataclasses
import logging
from collections.abc import Mapping
from dataclasses import asdict, dataclass
from typing import TYPE_CHECKING, Any

import numpy as np

from ..data.dataset import Dataset
from ..data.table_checks import did_you_mean
from ..errors import UserError
from .metrics import Evaluation, ForceErrors, force_errors, measure
from ..mechanics.operators import stresses_from_forces
from .optimal_set import DEFAULT_SELECTION, OptimalSet, Selection
from .optimal_set import examine as examine_optimum
from .problem import DEFAULT_LAMBDA, Cone, Objective, Problem, build_problem
from .solution import InferenceError, Solution
from .attempts import solve_with_fallback

if TYPE_CHECKING:
    from .solvers.ipm_ import ReuseCache

log = logging.getLogger(__name__)


def _number(x: Any) -> bool:
    return isinstance(x, (int, float, np.integer, np.floating)) and not isinstance(x, (bool, np.bool_)) \
        and bool(np.isfinite(x))


def _integer(x: Any) -> bool:
    return isinstance(x, (int, np.integer)) and not isinstance(x, (bool, np.bool_))


#: the type and range of every InferenceSettings field, checked when the settings are made (a
#: scenario's [inference] table, `harness infer` flags, a bench suite): (test, rule for the message)
SETTING_RULES: dict[str, tuple[Any, str]] = {
    "method": (lambda x: _integer(x) and x in (1, 2, 3), "1, 2 or 3"),
    "norm": (lambda x: _integer(x) and x in (1, 2), "1 or 2"),
    "lam": (lambda x: x is None or (_number(x) and x > 0), "a finite number > 0 (or left out: the method's default)"),
    "objective": (lambda x: x in ("norm", "squared"), "'norm' or 'squared'"),
    "cone": (lambda x: x in ("soc", "pyramid"), "'soc' or 'pyramid'"),
    "facets": (lambda x: _integer(x) and x >= 3, "an integer >= 3"),
    "solver": (lambda x: isinstance(x, str) and x != "", "a back-end name"),
    "tol": (lambda x: _number(x) and 0 < x <= 0.1, "a finite number in (0, 0.1]"),
    "max_iter": (lambda x: x is None or (_integer(x) and x >= 1), "an integer >= 1 (or left out)"),
    "solver_options": (lambda x: isinstance(x, tuple) and all(isinstance(kv, tuple) and len(kv) == 2
                                                            and isinstance(kv[0], str) for kv in x),
                       "a table of back-end keywords"),
    "selection": (lambda x: x in ("least_norm", "solver"), "'least_norm' or 'solver'"),
}


@dataclass(frozen=True)
class InferenceSettings:
    """What to solve and how. ``lam`` left out is the method's default (DEFAULT_LAMBDA: 1;
    none for method 1), filled in when the settings are made. ``solver``: a back-end name ("auto": the structured interior point where it
    applies, else Clarabel; harness.inference.solvers.auto). ``tol``: solver tolerance (gap and feasibility). ``solver_options``:
    extra back-end keywords as (name, value) pairs, e.g. (("linear_solver", "qdldl"),).
    ``selection``: the point reported where the optimum does not pin the forces
    (harness.inference.optimal_set): "least_norm" (the smallest sum of squared forces on
    the optimal set, the same whatever the back-end) or "solver" (the back-end's own)."""

    method: int = 3
    norm: int = 2
    lam: float | None = None
    objective: Objective = "norm"
    cone: Cone = "soc"
    facets: int = 8
    solver: str = "auto"
    tol: float = 1e-8
    max_iter: int | None = None
    solver_options: tuple[tuple[str, Any], ...] = ()
    selection: Selection = DEFAULT_SELECTION

    def __post_init__(self) -> None:
        for name, (ok, rule) in SETTING_RULES.items():
            value = getattr(self, name)
            if not ok(value):
                raise UserError(f"{name} = {value!r}: must be {rule}")
        lam = DEFAULT_LAMBDA[self.method] if self.lam is None else self.lam
        object.__setattr__(self, "lam", None if lam is None else float(lam))

    @classmethod
    def from_dict(cls, table: Mapping[str, Any]) -> InferenceSettings:
        """The settings of a table (a scenario's [inference], a suite's method settings,
        measured.toml): an unknown key is an error naming the known ones; ``solver_options``
        a table of back-end keywords."""
        known = [f.name for f in dataclasses.fields(cls)]
        unknown = sorted(set(table) - set(known))
        if unknown:
            hint = did_you_mean(unknown[0], known) if len(unknown) == 1 else ""
            raise UserError(f"unknown setting(s) {', '.join(unknown)}{hint}; known: {', '.join(known)}")
        kw = dict(table)
        if isinstance(kw.get("solver_options"), Mapping):
            kw["solver_options"] = tuple(sorted(kw["solver_options"].items()))
        return cls(**kw)

    def to_dict(self) -> dict[str, Any]:
        d = asdict(self)
        d["solver_options"] = dict(self.solver_options)
        return d


@dataclass(frozen=True)
class InferenceResult:
    """Inferred forces with the solve report and, when a ground truth is known, errors.

    ``evaluation``: the metrics' view of this result (harness.inference.metrics.Evaluation), None
    when there is no ground truth; ``metrics``: every registered metric by name;
    ``optimal_set``: whether the optimum pins the forces and, with a ground truth, whether
    the true forces attain it (None when not examined); ``forces_n`` are the reported
    forces (the settings' selection where the optimum does not pin them);
    ``spread``: per metric, how far it moves to the other point of the optimal set."""

    settings: InferenceSettings
    solution: Solution
    n_equations: int
    n_unknowns: int
    stress_pa: np.ndarray
    evaluation: Evaluation | None = None
    metrics: dict[str, float] | None = None
    problem: Problem | None = None
    optimal_set: OptimalSet | None = None
    reported_forces_n: np.ndarray | None = None
    spread: dict[str, float] | None = None

    @property
    def forces_n(self) -> np.ndarray:
        return self.solution.forces_n if self.reported_forces_n is None else self.reported_forces_n

    @property
    def force_errors(self) -> dict[str, ForceErrors] | None:
        """ForceErrors per class ("all", "above_mean", "above_2mean")."""
        return None if self.evaluation is None else self.evaluation.force_errors

    @property
    def stress_errors(self) -> dict[str, float] | None:
        """sigma_e per Voigt component over all particles."""
        return None if self.evaluation is None else self.evaluation.stress_errors

    @property
    def withheld_stress_errors(self) -> dict[str, float] | None:
        """sigma_e per Voigt component over the particles without a stress."""
        return None if self.evaluation is None else self.evaluation.withheld_stress_errors

    def summary(self) -> dict[str, Any]:
        """JSON-able summary (f_e, theta_e, sigma_e, status, timings, sizes)."""
        s = self.solution
        out: dict[str, Any] = {
            "status": s.status, "native_status": s.native_status, "solver": s.solver,
            "solver_version": s.solver_version, "formulation": s.formulation,
            "attempt": s.attempt, "attempts": list(s.attempts), "degenerate": s.degenerate,
            "iterations": s.iterations, "build_seconds": s.build_seconds,
            "solve_seconds": s.solve_seconds, "objective": s.objective,
            "objective_terms": {"eq_N_m": s.objective_terms[0], "st_N_m": s.objective_terms[1]},
            "primal_residual": s.primal_residual, "dual_residual": s.dual_residual,
            "n_equations": self.n_equations, "n_unknowns": self.n_unknowns,
            "settings": self.settings.to_dict(),
        }
        if self.optimal_set is not None:
            out.update(self.optimal_set.record())
        if self.spread:
            out["spread"] = self.spread
        if self.metrics is not None:
            out["metrics"] = self.metrics  # every registered metric, under its one name
            out.update({k: self.metrics[k] for k in ("f_e", "theta_e_deg", "zeroed_fraction")})
        return out


def solve_settings(settings: InferenceSettings) -> dict[str, Any]:
    """Back-end keyword arguments implied by the settings."""
    kw: dict[str, Any] = {"tol": settings.tol}
    if settings.max_iter is not None:
        kw["max_iter"] = settings.max_iter
    kw.update(dict(settings.solver_options))
    return kw


def infer(
    ds: Dataset,
    settings: InferenceSettings = InferenceSettings(),
    *,
    truth: Dataset | None = None,
    true_contacts: np.ndarray | None = None,
    require_optimal: bool = True,
    examine: bool = True,
    solver_cache: ReuseCache | None = None,
) -> InferenceResult:
    """Infer the contact forces of ``ds``.

    Errors (every registered metric) are computed against ``truth`` (default: ``ds``
    itself when it carries forces; it must have the same contacts), averaged over
    ``true_contacts`` (mask, default: the non-virtual contacts); the others count as
    virtual. Ground-truth stresses are K_st f_GT / V of ``truth`` (spec section 6).
    ``examine``: certify the solve against the truth and test whether the optimum pins the
    forces (harness.inference.optimal_set; a solver point that the true forces beat is not
    optimal). Raises InferenceError unless the solve is optimal (``require_optimal=False``
    returns the result with its status instead). ``solver_cache``: kept for the next call
    (harness.inference.solvers.ipm_.ReuseCache: the ipm's operators and factorisation).
    """
    try:
        problem = build_problem(ds, method=settings.method, norm=settings.norm, lam=settings.lam,
                                objective=settings.objective, cone=settings.cone,
                                facets=settings.facets)
    except ValueError as err:
        raise UserError(str(err)) from None
    try:
        solution = solve_with_fallback(problem, settings.solver, solve_settings(settings), cache=solver_cache)
    except ValueError as err:
        raise UserError(f"{settings.solver}: {err}") from None
    log.info("inference: %s after %d iterations, %.3f s", solution.status, solution.iterations,
             solution.solve_seconds)
    truth = truth if truth is not None else (ds if ds.force_n is not None else None)
    if truth is not None and (truth.force_n is None or truth.n_contacts != ds.n_contacts):
        raise UserError("the ground truth must carry forces for the same contacts")
    verdict = None
    reported, other = solution.forces_n, None
    if examine:
        verdict = examine_optimum(problem, solution.forces_n, solution.objective, solution.ok, tol=settings.tol,
                                  true_forces_n=None if truth is None else truth.force_n,
                                  centred=lambda: centred_problem(ds, problem))
        if verdict.refuted:
            solution = dataclasses.replace(solution, status="inaccurate", attempts=(*solution.attempts, verdict.refuted))
        reported, other = verdict.reported(solution.forces_n, settings.selection)
    if require_optimal:
        solution.require_optimal()
    stress = stresses_from_forces(ds, np.nan_to_num(reported))
    ev = metrics = spread = None
    if truth is not None:
        virtual = ds.virtual_mask if true_contacts is None else ~np.asarray(true_contacts, bool)
        measured = ds.replace(force_n=truth.force_n, contact_virtual=virtual)
        exact = truth.replace(stress_pa=stresses_from_forces(truth, truth.force_n))
        ev = Evaluation(exact, measured, reported, stress)
        metrics = measure(ev)
        if other is not None:
            alt = measure(Evaluation(exact, measured, other, stresses_from_forces(ds, np.nan_to_num(other))))
            spread = metric_spread(metrics, alt)
    return InferenceResult(settings, solution, problem.n_equations, problem.n_unknowns, stress, ev, metrics,
                           problem, verdict, None if other is None else reported, spread)


def centred_problem(ds: Dataset, problem: Problem) -> Problem:
    """For the rank test: method 3's problem of ``ds`` (lever arms about the particle centres),
    which has the same contacts and rows as methods 1 and 2 and their rank."""
    return problem if problem.method == 3 else build_problem(ds, method=3)


def metric_spread(metrics: dict[str, float], other: dict[str, float]) -> dict[str, float]:
    """|metric - other| for every metric finite in both (NaN where one is not)."""
    return {k: float(abs(v - other[k])) if np.isfinite(v) and np.isfinite(other.get(k, np.nan)) else float("nan")
            for k, v in metrics.items() if k in other}


__all__ = ["InferenceSettings", "InferenceResult", "InferenceError", "infer", "force_errors"]
