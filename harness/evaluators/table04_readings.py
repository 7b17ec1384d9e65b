"""Readings of the paper's Table IV spreads, as a scenario evaluator (no inference).

Table IV gives per DEM state std(|f| / <|f|>) and std(sigma_vM / <sigma_vM>) without saying
over what they run. ``evaluate_reading`` computes both under one named reading (the
``reading`` key of the point's inference settings) on the exact dataset:

- ``spec``: every contact (pair and wall), every particle, population sd (ddof = 0), as
  harness.analysis.dem_statistics.table04;
- ``pair_only``: particle-particle contacts only (the stress spread as spec);
- ``interior_only``: contacts and particles away from the walls (no wall contact);
- ``normal_only``: the normal part |f . n| instead of |f|;
- ``per_particle_mean``: the mean |f| over each particle's contacts, spread over particles;
- ``ddof1``: sample sd (ddof = 1);
- ``pressure``: |tr sigma| / 3 instead of sigma_vM;
- ``stress_norm``: the Frobenius norm of sigma instead of sigma_vM.
"""

from __future__ import annotations

from functools import lru_cache

import numpy as np

from ..data.conventions import von_mises
from ..data.dataset import Dataset
from ..errors import UserError
from ..sweep.point_result import PointResult
from ..sweep.spec import Point

READINGS = ("spec", "pair_only", "interior_only", "normal_only", "per_particle_mean", "ddof1", "pressure",
            "stress_norm")


@lru_cache(maxsize=8)
def _load(path: str) -> Dataset:
    return Dataset.load(path)


def _spread(x: np.ndarray, ddof: int = 0) -> float:
    """std(x / <x>), dimensionless."""
    return float(np.std(x / x.mean(), ddof=ddof))


def _per_particle_mean(ds: Dataset, f: np.ndarray) -> np.ndarray:
    """Mean |f| (N) over each particle's contacts; particles without contacts left out."""
    pair = ds.contact_q >= 0
    ends = np.concatenate([ds.contact_p, ds.contact_q[pair]])
    mags = np.concatenate([f, f[pair]])
    total = np.bincount(ends, weights=mags, minlength=ds.n_particles)
    count = np.bincount(ends, minlength=ds.n_particles)
    return total[count > 0] / count[count > 0]


def spreads(ds: Dataset, reading: str) -> dict[str, float]:
    """(std_normalised_force, std_normalised_von_mises) of one dataset under ``reading``."""
    if reading not in READINGS:
        raise UserError(f"unknown Table IV reading {reading!r}; known: {', '.join(READINGS)}")
    f = np.linalg.norm(ds.force_n, axis=1)
    stress = von_mises(ds.stress_pa)
    ddof = 1 if reading == "ddof1" else 0
    if reading == "pair_only":
        f = f[ds.contact_q >= 0]
    elif reading == "interior_only":
        walled = np.unique(ds.contact_p[ds.contact_q < 0])
        inner = ~np.isin(ds.contact_p, walled) & ~np.isin(ds.contact_q, walled) & (ds.contact_q >= 0)
        f, stress = f[inner], np.delete(stress, walled)
    elif reading == "normal_only":
        f = np.abs(np.einsum("ij,ij->i", ds.force_n, ds.contact_normal))
    elif reading == "per_particle_mean":
        f = _per_particle_mean(ds, f)
    elif reading == "pressure":
        stress = np.abs(ds.stress_pa[:, :3].sum(axis=1)) / 3
    elif reading == "stress_norm":
        s = ds.stress_pa
        stress = np.sqrt((s[:, :3] ** 2).sum(axis=1) + 2 * (s[:, 3:] ** 2).sum(axis=1))
    return {"std_normalised_force": _spread(f, ddof), "std_normalised_von_mises": _spread(stress, ddof)}


def evaluate_reading(point: Point) -> PointResult:
    """Both Table IV spreads of the point's dataset under ``point.settings["reading"]``."""
    reading = dict(point.settings).get("reading", "spec")
    return PointResult(metrics=spreads(_load(point.dataset), reading), status="ok")
