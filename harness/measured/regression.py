"""The regression of f_e and theta_e on A (paper's Eqs. 28-29, spec section 9), as data.

Where the coefficients come from, in order: the Fig. 17 scenario's provenance
(results/fig17/provenance.json, key extras.regression, written by `harness scenario`),
else this package's own fit cached in results/measured_validation/regression.json
(`harness measured-validate --refit` makes it from the shipped E x P datasets with the
same noise and inference settings as scenarios/fig17.toml).
"""

from __future__ import annotations

import json
import logging
from collections.abc import Callable, Sequence
from dataclasses import asdict, dataclass
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd

from ..errors import UserError

log = logging.getLogger(__name__)

REPO = Path(__file__).resolve().parents[2]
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
    """f_e = a A (fraction of <|f|>), theta_e = b - c / (A + d) (degrees), fitted over
    ``n_points`` with A in [A_min, A_max]; ``source`` says where the numbers come from."""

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

    def f_e(self, A: float | np.ndarray) -> float | np.ndarray:
        return self.a * np.asarray(A, float)

    def theta_e_deg(self, A: float | np.ndarray) -> float | np.ndarray:
        return self.b - self.c / (np.asarray(A, float) + self.d)

    def in_range(self, A: float) -> bool:
        return bool(self.A_min <= A <= self.A_max)

    def to_dict(self) -> dict[str, Any]:
        return asdict(self)


def fit_from_points(points: pd.DataFrame, source: str) -> RegressionFit:
    """Fit over a table with columns A, f_e, theta_e_deg (the same fit code as Fig. 17)."""
    from ..figures.scenario_plots import fit_regression

    tidy = points.assign(ok=True) if "ok" not in points else points
    fit = fit_regression(tidy, on="A")
    return _from_extras(fit, source, float(tidy["A"].min()), float(tidy["A"].max()))


def _from_extras(reg: dict[str, Any], source: str, a_min: float, a_max: float) -> RegressionFit:
    lin, th = reg["f_e = a A"], reg["theta_e = b - c / (A + d)"]
    if "b" not in th:
        raise UserError(f"{source}: the theta_e fit failed ({th.get('error')})")
    return RegressionFit(a=lin["a"], b=th["b"], c=th["c"], d=th["d"], n_points=int(reg["n_points"]),
                         A_min=a_min, A_max=a_max, source=source, a_sd=lin.get("a_sd", np.nan),
                         b_sd=th.get("b_sd", np.nan), c_sd=th.get("c_sd", np.nan), d_sd=th.get("d_sd", np.nan))


def load_regression(prefer: str = "auto") -> RegressionFit | None:
    """The fit to use (see the module docstring), or None when there is none yet.

    prefer: "auto" (Fig. 17 scenario first), "fig17" or "own"."""
    if prefer in ("auto", "fig17") and FIG17_PROVENANCE.is_file():
        try:
            prov = json.loads(FIG17_PROVENANCE.read_text())
            reg = prov["extras"]["regression"]
            tidy = FIG17_PROVENANCE.parent / "tidy.csv"
            a_rng = (np.nan, np.nan)
            if tidy.is_file():
                t = pd.read_csv(tidy)
                t = t[t["ok"]] if "ok" in t else t
                a_rng = (float(t["A"].min()), float(t["A"].max()))
            return _from_extras(reg, str(FIG17_PROVENANCE), *a_rng)
        except (KeyError, ValueError, UserError, json.JSONDecodeError) as err:
            log.warning("%s: no usable regression (%s); trying the cached own fit", FIG17_PROVENANCE, err)
    if prefer in ("auto", "own") and OWN_FIT.is_file():
        d = json.loads(OWN_FIT.read_text())
        return RegressionFit(**{k: d[k] for k in RegressionFit.__dataclass_fields__ if k in d})
    return None


def grid_names(root: Path) -> list[str]:
    """The shipped E x P grid datasets present under ``root``."""
    names = [f"{g}_E{e}GPa_P{p:g}MPa" for g in GEOMETRIES for e in GRID_E_GPA for p in GRID_P_MPA]
    return [n for n in names if (root / n / "dataset.json").is_file()]


def regression_points(paths: Sequence[Path], settings=None, seed: int = FIT_SEED,
                      replicates: int = FIT_REPLICATES, k_offset: int = 0,
                      progress: Callable[[int], None] | None = None,
                      noise_scales: Sequence[float] | None = None) -> pd.DataFrame:
    """Noisy inference on each ground-truth dataset: one row per (dataset, replicate)
    with A (from the noisy stresses), f_e and theta_e_deg. Noise: add_stress_noise x 1
    (or x noise_scales[k]) drawn from default_rng([seed, k_offset + k, replicate]) for dataset k."""
    from ..dataset import Dataset
    from ..inference import InferenceSettings, infer
    from ..perturbations import NOISE_DIAGONAL, add_stress_noise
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
                         "f_e": fe.f_e, "theta_e_deg": fe.theta_e,
                         "f_e_strong": res.force_errors["above_mean"].f_e,
                         "theta_e_strong_deg": res.force_errors["above_mean"].theta_e,
                         "solve_seconds": res.solution.solve_seconds})
            if progress is not None:
                progress(1)
    return pd.DataFrame(rows)


def write_own_fit(points: pd.DataFrame, fit_path: Path = OWN_FIT, points_path: Path = OWN_POINTS) -> RegressionFit:
    fit = fit_from_points(points[points["ok"]], str(fit_path.relative_to(REPO)) if fit_path.is_relative_to(REPO)
                          else str(fit_path))
    fit_path.parent.mkdir(parents=True, exist_ok=True)
    points.to_csv(points_path, index=False)
    fit_path.write_text(json.dumps({**fit.to_dict(), "seed": FIT_SEED, "replicates": FIT_REPLICATES,
                                    "datasets": sorted(points["dataset"].unique().tolist())}, indent=2) + "\n")
    return fit
