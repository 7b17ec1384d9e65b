"""The regression of f_e and theta_e on A (paper's Eqs. 28-29, spec section 9, and the
better-fitting forms of harness.analysis.regression_fit), as data.

Where the coefficients come from, in order: the Fig. 17 scenario's provenance
(results/fig17/provenance.json, key extras.regression, written by `harness run fig17`),
else this package's own fit cached in results/measured_validation/regression.json
(`harness measured-validate --refit` makes it from the shipped E x P datasets with the
same noise and inference settings as scenarios/fig17.toml).
"""

from __future__ import annotations

import json
import logging
from collections.abc import Callable, Sequence
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd

from ..analysis.regression_fit import evaluate, fit_regression
from ..errors import UserError
from ..paths import REPO

log = logging.getLogger(__name__)

FIG17_PROVENANCE = REPO / "results" / "fig17" / "provenance.json"
OWN_FIT = REPO / "results" / "measured_validation" / "regression.json"
OWN_POINTS = REPO / "results" / "measured_validation" / "regression_points.csv"
#: the noise and inference of scenarios/fig17.toml: stress noise x 1, default InferenceSettings
FIT_SEED = 2022
FIT_REPLICATES = 3
GRID_E_GPA = (1, 10, 100, 500)
GRID_P_MPA = (0.1, 0.5, 1.0, 10.0, 50.0)
GEOMETRIES = ("uniaxial", "triaxial")


@dataclass(frozen=True)
class RegressionFit:
    """The paper's f_e = a A (fraction of <|f|>) and theta_e = b - c / (A + d) (degrees), and
    the better-fitting forms chosen by leave-one-dataset-out error (``chosen``, parameters in
    ``models``; harness.analysis.regression_fit), fitted over ``n_points`` with ``A_column``
    (A_true: A of the exact stresses) in [A_min, A_max]; ``source`` says where the numbers
    come from and ``points`` which table they were fitted on."""

    a: float
    b: float
    c: float
    d: float
    n_points: int
    A_min: float
    A_max: float
    source: str
    a_sd: float = float("nan")
    b_sd: float = float("nan")
    c_sd: float = float("nan")
    d_sd: float = float("nan")
    A_column: str = "A"
    points: str = ""
    chosen: dict[str, str] = field(default_factory=dict)
    models: dict[str, dict[str, Any]] = field(default_factory=dict)

    def f_e(self, A: float | np.ndarray) -> float | np.ndarray:
        return self.a * np.asarray(A, float)

    def theta_e_deg(self, A: float | np.ndarray) -> float | np.ndarray:
        return self.b - self.c / (np.asarray(A, float) + self.d)

    @property
    def has_best(self) -> bool:
        return bool(self.chosen)

    def best(self, quantity: str, A: float | np.ndarray) -> float | np.ndarray:
        """The chosen form's estimate of ``quantity`` ("f_e" or "theta_e_deg") at A."""
        name = self.chosen[quantity]
        model = self.models[quantity][name]
        if "params" not in model:  # this form's fit failed on these points
            return np.full(np.shape(A), np.nan) if np.ndim(A) else float("nan")
        return evaluate(quantity, name, model["params"], A)

    def best_summary(self) -> dict[str, Any]:
        """The chosen forms: formula, parameters with 1-sigma, leave-one-out residuals."""
        return {q: {"form": n, **{k: self.models[q][n][k] for k in ("formula", "params", "params_sd", "rms_log_loo",
                                                                       "loo_ratio_by_band") if k in self.models[q][n]}}
                for q, n in self.chosen.items()}

    def in_range(self, A: float) -> bool:
        return bool(self.A_min <= A <= self.A_max)

    def to_dict(self) -> dict[str, Any]:
        return asdict(self)

    @classmethod
    def from_fit(cls, reg: dict[str, Any], source: str, points: str = "") -> RegressionFit:
        """From a fit_regression() result; the range is that of the A column the fit used."""
        lin, th = reg["f_e = a A"], reg["theta_e = b - c / (A + d)"]
        if "b" not in th:
            raise UserError(f"{source}: the theta_e fit failed ({th.get('error')})")
        return cls(a=lin["a"], b=th["b"], c=th["c"], d=th["d"], n_points=int(reg["n_points"]),
                   A_min=float(reg["A_min"]), A_max=float(reg["A_max"]), source=source,
                   a_sd=lin.get("a_sd", np.nan), b_sd=th.get("b_sd", np.nan), c_sd=th.get("c_sd", np.nan),
                   d_sd=th.get("d_sd", np.nan), A_column=reg.get("A_column", "A"), points=points,
                   chosen=dict(reg.get("chosen", {})), models=reg.get("models", {}))


def fit_from_points(points: pd.DataFrame, source: str, on: str | None = None, loo: bool = True,
                    chosen: dict[str, str] | None = None, points_path: str = "") -> RegressionFit:
    """Fit over a table with columns A_true (or A), f_e, theta_e_deg, dataset (the Fig. 17 fit code)."""
    on = on or ("A_true" if "A_true" in points else "A")
    tidy = points.assign(ok=True) if "ok" not in points else points
    return RegressionFit.from_fit(fit_regression(tidy, on=on, loo=loo, chosen=chosen), source, points_path)


def load_regression(prefer: str = "auto") -> RegressionFit | None:
    """The fit to use (see the module docstring), or None when there is none yet.

    prefer: "auto" (Fig. 17 scenario first), "fig17" or "own"."""
    if prefer in ("auto", "fig17") and FIG17_PROVENANCE.is_file():
        tidy = FIG17_PROVENANCE.parent / "tidy.csv"
        try:
            reg = dict(json.loads(FIG17_PROVENANCE.read_text())["extras"]["regression"])
            if "A_min" not in reg:  # stored before the fit recorded its range: take it from its own A column
                t = pd.read_csv(tidy)
                t = t[t["ok"]] if "ok" in t else t
                col = t[reg.get("A_column", "A")]
                reg["A_min"], reg["A_max"] = float(col.min()), float(col.max())
            return RegressionFit.from_fit(reg, _rel(FIG17_PROVENANCE), _rel(tidy))
        except (KeyError, ValueError, OSError, UserError, json.JSONDecodeError) as err:
            log.warning("%s: no usable regression (%s); trying the cached own fit", FIG17_PROVENANCE, err)
    if prefer in ("auto", "own") and OWN_FIT.is_file():
        d = json.loads(OWN_FIT.read_text())
        return RegressionFit(**{k: d[k] for k in RegressionFit.__dataclass_fields__ if k in d})
    return None


def _rel(path: Path) -> str:
    """``path`` relative to the repository when inside it (portable provenance), else absolute."""
    return str(path.relative_to(REPO)) if path.is_relative_to(REPO) else str(path)


def fit_points(fit: RegressionFit) -> pd.DataFrame | None:
    """The table the fit was made on (for leave-one-out refits), or None when it is not on disk."""
    path = Path(fit.points) if fit.points else None
    if path is not None and not path.is_absolute():
        path = REPO / path
    return pd.read_csv(path) if path is not None and path.is_file() else None


def grid_names(root: Path) -> list[str]:
    """The shipped E x P grid datasets present under ``root``."""
    names = [f"{g}_E{e}GPa_P{p:g}MPa" for g in GEOMETRIES for e in GRID_E_GPA for p in GRID_P_MPA]
    return [n for n in names if (root / n / "dataset.json").is_file()]


def regression_points(paths: Sequence[Path], settings=None, seed: int = FIT_SEED,
                      replicates: int = FIT_REPLICATES, k_offset: int = 0,
                      progress: Callable[[int], None] | None = None,
                      noise_scales: Sequence[float] | None = None) -> pd.DataFrame:
    """Noisy inference on each ground-truth dataset: one row per (dataset, replicate)
    with A (from the noisy stresses), A_true (from the exact ones), f_e and theta_e_deg. Noise: add_stress_noise x 1
    (or x noise_scales[k]) drawn from default_rng([seed, k_offset + k, replicate]) for dataset k."""
    from ..data.dataset import Dataset
    from ..inference import InferenceSettings, infer
    from ..data.perturbations import NOISE_DIAGONAL, add_stress_noise
    from .estimate import stress_amplitude

    settings = settings or InferenceSettings()
    rows = []
    for k, path in enumerate(paths):
        exact = Dataset.load(path)
        scale = 1.0 if noise_scales is None else float(noise_scales[k])
        for rep in range(replicates):
            noisy = add_stress_noise(exact, scale, np.random.default_rng([seed, k_offset + k, rep]))
            res = infer(noisy, settings, truth=exact, require_optimal=False)
            ok = res.solution.status == "optimal"
            fe = res.force_errors["all"]
            rows.append({"dataset": path.name, "replicate": rep, "ok": ok, "status": res.solution.status,
                         "noise_scale": scale,
                         "A": stress_amplitude(noisy, scale * NOISE_DIAGONAL * exact.youngs_modulus_pa),
                         "A_true": stress_amplitude(exact, scale * NOISE_DIAGONAL * exact.youngs_modulus_pa),
                         "f_e": fe.f_e, "theta_e_deg": fe.theta_e,
                         "f_e_strong": res.force_errors["above_mean"].f_e,
                         "theta_e_strong_deg": res.force_errors["above_mean"].theta_e,
                         "solve_seconds": res.solution.solve_seconds})
            if progress is not None:
                progress(1)
    return pd.DataFrame(rows)


def write_own_fit(points: pd.DataFrame, fit_path: Path = OWN_FIT, points_path: Path = OWN_POINTS) -> RegressionFit:
    """Fit on A_true over the successful points, write the points (CSV) and the fit (JSON)."""
    fit = fit_from_points(points[points["ok"]], _rel(fit_path), points_path=_rel(points_path))
    fit_path.parent.mkdir(parents=True, exist_ok=True)
    points.to_csv(points_path, index=False)
    fit_path.write_text(json.dumps({**fit.to_dict(), "seed": FIT_SEED, "replicates": FIT_REPLICATES,
                                    "datasets": sorted(points["dataset"].unique().tolist())}, indent=2) + "\n")
    return fit
