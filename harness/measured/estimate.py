"""Error estimates without ground truth (spec section 9): A, the regression on A, Monte-Carlo.

A = Sigma / |<tr sigma_p>| with Sigma the diagonal stress-noise sd (default E x 1e-4) and
the mean trace over the particles that have a stress. The regression estimate evaluates
f_e = a A and theta_e = b - c / (A + d) (the fit of regression.py). The Monte-Carlo
estimate treats the inferred forces as the truth, makes their stresses K_st f / V
(missing stresses stay missing), adds seeded Gaussian noise of the measured level,
infers again and measures the errors, per replicate and per contact.
"""

from __future__ import annotations

import logging
import warnings
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from ..data.dataset import Dataset
from ..inference.metrics import FORCE_CLASSES, directed_angle_errors_deg
from ..mechanics.operators import stresses_from_forces

log = logging.getLogger(__name__)


def stress_amplitude(ds: Dataset, sigma_pa: float) -> float:
    """A = sigma_pa / |<tr sigma_p>| over the particles with a stress (NaN if none)."""
    trace = ds.stress_pa[:, :3].sum(axis=1)
    trace = trace[np.isfinite(trace)]
    if not len(trace) or trace.mean() == 0:
        return float("nan")
    return float(sigma_pa / abs(trace.mean()))


def stress_amplitude_interval(ds: Dataset, sigma_pa: float) -> tuple[float, float]:
    """2-sigma interval of A from the noise of the mean trace alone: each measured trace
    carries noise of sd sqrt(3) sigma_pa, so <tr sigma_p> over n particles is uncertain by
    s = sqrt(3) sigma_pa / sqrt(n); A in [sigma / (|<tr>| + 2 s), sigma / (|<tr>| - 2 s)]
    (upper end inf when |<tr>| <= 2 s: the data do not bound A)."""
    trace = ds.stress_pa[:, :3].sum(axis=1)
    trace = trace[np.isfinite(trace)]
    if not len(trace):
        return float("nan"), float("nan")
    m, s = abs(trace.mean()), np.sqrt(3.0) * sigma_pa / np.sqrt(len(trace))
    return float(sigma_pa / (m + 2 * s)), float(sigma_pa / (m - 2 * s)) if m > 2 * s else float("inf")


def noise_sd_voigt(sd_pa: tuple[float, float]) -> np.ndarray:
    """(6,) sd per Voigt component from (diagonal, off-diagonal)."""
    return np.array([sd_pa[0]] * 3 + [sd_pa[1]] * 3, float)


@dataclass(frozen=True)
class MonteCarloEstimate:
    """Errors of re-inference from synthetic noisy stresses, the inferred forces taken as truth.

    ``per_class``: class -> {"f_e", "f_e_sd", "theta_e_deg", "theta_e_deg_sd", "n_contacts"}
    (mean and sd over replicates; classes all, above_mean, above_2mean by |f_inferred|).
    Per contact (N_c,): ``magnitude_sd_n`` sd over replicates of |f|; ``magnitude_bias_n``
    mean of |f_r| - |f|; ``magnitude_rmse_n``; ``direction_sd_deg`` root-mean-square angle
    between f_r and the inferred f; ``angle_mean_deg`` its mean."""

    replicates: int
    seed: int
    n_failed: int
    statuses: dict[str, int]
    per_class: dict[str, dict[str, float]]
    magnitude_sd_n: np.ndarray
    magnitude_bias_n: np.ndarray
    magnitude_rmse_n: np.ndarray
    direction_sd_deg: np.ndarray
    angle_mean_deg: np.ndarray
    A_synthetic: list[float] = field(default_factory=list)

    def summary(self) -> dict[str, Any]:
        return {"replicates": self.replicates, "seed": self.seed, "n_failed": self.n_failed,
                "statuses": self.statuses, "per_class": self.per_class,
                "A_synthetic_mean": float(np.mean(self.A_synthetic)) if self.A_synthetic else None}


def synthetic_truth(ds: Dataset, forces_n: np.ndarray) -> Dataset:
    """The dataset whose exact forces are ``forces_n``: stresses K_st f / V, NaN where ds has none."""
    stress = stresses_from_forces(ds, forces_n)
    stress[np.isnan(ds.stress_pa).any(axis=1)] = np.nan
    return ds.replace(force_n=np.asarray(forces_n, float), stress_pa=stress)


def monte_carlo(ds: Dataset, forces_n: np.ndarray, noise_sd_pa: tuple[float, float], settings,
                replicates: int = 20, seed: int = 0,
                progress: Callable[[int], None] | None = None) -> MonteCarloEstimate:
    """Monte-Carlo error estimate; replicate r draws from default_rng([seed, r]).

    ``progress`` is called with 1 after each replicate (the CLI passes a tqdm update)."""
    from ..inference import infer

    if replicates < 1:
        raise ValueError(f"replicates must be >= 1, got {replicates}")
    truth = synthetic_truth(ds, forces_n)
    sd = noise_sd_voigt(noise_sd_pa)
    mag_true = np.linalg.norm(truth.force_n, axis=1)
    mags, angles, rows, statuses = [], [], {k: [] for k in FORCE_CLASSES}, {}
    A_syn = []
    for r in range(replicates):
        rng = np.random.default_rng([seed, r])
        noisy = truth.replace(stress_pa=truth.stress_pa + rng.standard_normal(truth.stress_pa.shape) * sd)
        A_syn.append(stress_amplitude(noisy, noise_sd_pa[0]))
        res = infer(noisy, settings, truth=truth, require_optimal=False)
        statuses[res.solution.status] = statuses.get(res.solution.status, 0) + 1
        if progress is not None:
            progress(1)
        if res.solution.status != "optimal" or not np.all(np.isfinite(res.forces_n)):
            log.warning("Monte-Carlo replicate %d: solver status %s; left out", r, res.solution.status)
            continue
        mags.append(np.linalg.norm(res.forces_n, axis=1))
        angles.append(directed_angle_errors_deg(res.forces_n, truth.force_n))
        for k, fe in res.force_errors.items():
            rows[k].append((fe.f_e, fe.theta_e, fe.n_contacts))
    n_ok = len(mags)
    if n_ok == 0:
        nan = np.full(ds.n_contacts, np.nan)
        return MonteCarloEstimate(replicates, seed, replicates, statuses, {}, nan, nan, nan, nan, nan, A_syn)
    mags, angles = np.array(mags), np.array(angles)
    per_class = {}
    for k, vals in rows.items():
        v = np.array(vals, float)
        per_class[k] = {"f_e": float(np.nanmean(v[:, 0])),
                        "f_e_sd": float(np.nanstd(v[:, 0], ddof=1)) if n_ok > 1 else float("nan"),
                        "theta_e_deg": float(np.nanmean(v[:, 1])),
                        "theta_e_deg_sd": float(np.nanstd(v[:, 1], ddof=1)) if n_ok > 1 else float("nan"),
                        "n_contacts": int(v[0, 2])}
    diff = mags - mag_true
    with warnings.catch_warnings():  # a contact with no direction in any replicate keeps a NaN spread
        warnings.simplefilter("ignore", RuntimeWarning)
        direction_sd, angle_mean = np.sqrt(np.nanmean(angles**2, axis=0)), np.nanmean(angles, axis=0)
    return MonteCarloEstimate(
        replicates=replicates, seed=seed, n_failed=replicates - n_ok, statuses=statuses, per_class=per_class,
        magnitude_sd_n=mags.std(axis=0, ddof=1) if n_ok > 1 else np.zeros(ds.n_contacts),
        magnitude_bias_n=diff.mean(axis=0), magnitude_rmse_n=np.sqrt((diff**2).mean(axis=0)),
        direction_sd_deg=direction_sd, angle_mean_deg=angle_mean,
        A_synthetic=A_syn,
    )
