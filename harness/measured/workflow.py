"""The measured-data workflow: infer the forces, recover every stress, estimate the errors."""

from __future__ import annotations

import logging
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

import numpy as np

from ..data.sign_convention import SignConventionError, vanishing_forces_problem
from .estimate import MonteCarloEstimate, monte_carlo, stress_amplitude, stress_amplitude_interval
from .reader import MeasuredData
from .recommend import advice, load_recommendations
from .regression import RegressionFit, load_regression

log = logging.getLogger(__name__)


@dataclass(frozen=True)
class MeasuredResult:
    """Everything infer-measured reports. Forces in N (on the particle by the other body);
    ``stress_pa`` (N_p, 6) recovered K_st f / V for every particle."""

    data: MeasuredData
    inference: Any  # InferenceResult
    A: float
    regression: RegressionFit | None
    montecarlo: MonteCarloEstimate | None
    warnings: tuple[str, ...]
    #: 2-sigma interval of A from the noise of the mean trace (stress_amplitude_interval)
    A_interval: tuple[float, float] = (float("nan"), float("nan"))
    #: which estimate the DEM validation says to trust at this A (recommend.advice), or None
    recommendation: dict[str, Any] | None = None

    @property
    def forces_n(self) -> np.ndarray:
        return self.inference.forces_n

    def summary(self) -> dict[str, Any]:
        """The --json report (first the documented keys, then details)."""
        ds = self.data.dataset
        reg, mc = self.regression, self.montecarlo
        mc_all = mc.per_class.get("all", {}) if mc else {}
        out: dict[str, Any] = {
            "A": self.A,
            "f_e_regression": float(reg.f_e(self.A)) if reg else None,
            "theta_e_regression": float(reg.theta_e_deg(self.A)) if reg else None,
            "f_e_montecarlo": mc_all.get("f_e"),
            "theta_e_montecarlo": mc_all.get("theta_e_deg"),
            "f_e_regression_best": float(reg.best("f_e", self.A)) if reg and reg.has_best else None,
            "theta_e_regression_best": float(reg.best("theta_e_deg", self.A)) if reg and reg.has_best else None,
            "A_interval": list(self.A_interval),
            "recommendation": self.recommendation,
            "n_particles": ds.n_particles,
            "n_contacts": ds.n_contacts,
            "n_missing_stresses": self.data.n_missing_stresses,
        }
        out["units"] = {"f_e": "fraction of the mean force magnitude", "theta_e": "degrees",
                        "forces": "N", "stresses": self.data.config.stress_unit}
        out["regression"] = ({**{k: v for k, v in reg.to_dict().items() if k not in ("models", "chosen")},
                              "A_in_fitted_range": reg.in_range(self.A), "best": reg.best_summary()} if reg else
                             {"error": "no regression fit available (run `harness measured-validate --refit` "
                                       "or the fig17 scenario)"})
        out["montecarlo"] = mc.summary() if mc else None
        s = self.inference.solution
        out["solve"] = {"status": s.status, "solver": s.solver, "iterations": s.iterations,
                        "solve_seconds": s.solve_seconds, "settings": self.inference.settings.to_dict()}
        out["mean_force_n"] = float(np.linalg.norm(self.forces_n, axis=1).mean())
        out["warnings"] = list(self.warnings)
        return out


def run_measured(data: MeasuredData, *, replicates: int = 20, seed: int = 0,
                 progress: Callable[[int], None] | None = None,
                 regression: RegressionFit | None | str = "auto",
                 recommendation: dict[str, Any] | None | str = "auto") -> MeasuredResult:
    """Infer, then estimate the errors (regression on A and ``replicates`` Monte-Carlo draws).

    ``regression``: a fit, None (skip), or "auto" (load_regression()). replicates = 0
    skips the Monte-Carlo estimate. ``recommendation``: the advice of the DEM validation at
    this A, None, or "auto" (recommend.advice on results/measured_validation/recommendation.json)."""
    from ..inference import infer

    ds, cfg = data.dataset, data.config
    settings = cfg.inference_settings()
    result = infer(ds, settings)  # raises InferenceError (a UserError) unless optimal
    if sign := vanishing_forces_problem(ds.stress_pa, result.stress_pa):
        raise SignConventionError(f"{data.folder}: {sign}")
    warnings = list(data.warnings)
    A = stress_amplitude(ds, cfg.stress_noise_sd_pa[0])
    A_lo, A_hi = stress_amplitude_interval(ds, cfg.stress_noise_sd_pa[0])
    if A_hi > 2 * A:
        warnings.append(f"A = {A:.3g} is poorly determined: the mean stress trace is within a few noise sd of "
                        f"zero, so A lies anywhere in [{A_lo:.3g}, {A_hi:.3g}] (2 sigma), and every estimate "
                        "below is uncertain by as much")
    reg = load_regression() if regression == "auto" else regression
    if reg is not None and not reg.in_range(A):
        warnings.append(f"A = {A:.3g} is outside the range of A the regression was fitted on "
                        f"([{reg.A_min:.3g}, {reg.A_max:.3g}] on {reg.A_column}): its estimate is an extrapolation")
    if reg is None:
        warnings.append("no regression fit is available: only the Monte-Carlo estimate is given")
    elif not reg.has_best:
        warnings.append(f"{reg.source} holds only the paper's fit (run `harness run fig17` for the better form)")
    rec = advice(load_recommendations(), A) if recommendation == "auto" else recommendation
    mc = None
    if replicates > 0:
        mc = monte_carlo(ds, result.forces_n, cfg.stress_noise_sd_pa, settings, replicates, seed, progress)
        if mc.n_failed:
            warnings.append(f"{mc.n_failed} of {replicates} Monte-Carlo solves did not reach an optimum "
                            f"({mc.statuses}); they are left out")
    for w in warnings[len(data.warnings):]:
        log.info("%s", w)
    return MeasuredResult(data, result, A, reg, mc, tuple(warnings), (A_lo, A_hi), rec)
