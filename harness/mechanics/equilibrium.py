"""How static a set of contact forces is: per-particle residuals, rattlers, global ratio.

These figures decide whether a DEM snapshot is accepted as ground truth and are
reported by ``harness dataset info``.
"""

from __future__ import annotations

from dataclasses import asdict, dataclass

import numpy as np

from ..data.dataset import Dataset
from .operators import build_operators, contact_ends, mean_coordination

#: stated wherever a coordination number is shown
COORDINATION_DEFINITION = "(2 N_pair + N_wall) / N_particles: contacts per particle, wall contacts included, rattlers included"


@dataclass(frozen=True)
class EquilibriumReport:
    """Equilibrium figures of one force set (dimensionless unless named)."""

    equilibrium_residual: float  # |K_eq f| / |K_st f| with the method-3 operators
    max_force_residual: float  # worst |sum f| over particles with >= 2 contacts / <|f|>
    median_force_residual: float
    max_moment_residual: float  # worst |sum r x f| / (<|f|> R_p), particles with >= 2 contacts
    n_rattlers: int  # particles with fewer than 2 contacts (walls counted)
    coordination: float
    mean_force_n: float

    def to_dict(self) -> dict:
        return asdict(self)

    def accepted(self, global_tol: float = 1e-6, particle_tol: float = 1e-5) -> bool:
        return self.equilibrium_residual <= global_tol and self.max_force_residual <= particle_tol


def contacts_per_particle(ds: Dataset) -> np.ndarray:
    particle, _, _ = contact_ends(ds)
    return np.bincount(particle, minlength=ds.n_particles)


def equilibrium_report(ds: Dataset, forces_n: np.ndarray | None = None) -> EquilibriumReport:
    """Residuals of ``forces_n`` (default: the dataset's ground-truth forces)."""
    f = ds.force_n if forces_n is None else np.asarray(forces_n, float)
    if f is None:
        raise ValueError("the dataset has no forces to check")
    ops = build_operators(ds.replace(stress_pa=np.zeros((ds.n_particles, 6))))
    eq = ops.K_eq @ f.ravel()
    st = ops.K_st @ f.ravel()
    per = eq.reshape(-1, 6)
    mean_f = float(np.linalg.norm(f, axis=1).mean()) if len(f) else 0.0
    with np.errstate(divide="ignore", invalid="ignore"):
        force_res = np.linalg.norm(per[:, :3], axis=1) / ops.kappa_m / mean_f
        moment_res = np.linalg.norm(per[:, 3:], axis=1) / ds.radius_m / mean_f
    counts = contacts_per_particle(ds)
    held = counts >= 2
    if not held.any() or mean_f == 0.0:  # a loose gas: nothing is held, nothing is static
        force_res = moment_res = np.full(ds.n_particles, np.inf)
        held = np.ones(ds.n_particles, bool)
    return EquilibriumReport(
        equilibrium_residual=float(np.linalg.norm(eq) / np.linalg.norm(st)) if mean_f else float("inf"),
        max_force_residual=float(force_res[held].max()),
        median_force_residual=float(np.median(force_res[held])),
        max_moment_residual=float(moment_res[held].max()),
        n_rattlers=int(np.count_nonzero(~held)),
        coordination=mean_coordination(ds),
        mean_force_n=mean_f,
    )
