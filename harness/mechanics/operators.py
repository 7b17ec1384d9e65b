"""Sparse balance operators K_eq, K_st and right-hand side b_st (spec section 3).

Row layout: particle p owns K_eq rows 6p..6p+2 (force balance, scaled by kappa_p)
and 6p+3..6p+5 (moment balance about c_p); K_st has six Voigt rows per particle
that has a stress. Column block 3a..3a+2 is the force f_a on p(a) (newtons).
Built from COO triplets, vectorised over contact ends; no Python loop over contacts.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Literal

import numpy as np
import scipy.sparse as sp

from ..data.conventions import VOIGT_INDEX, kappa_coefficient
from ..data.dataset import Dataset

LeverArm = Literal["centre", "origin"]
KappaRule = Literal["coordination", "unit"]

# Structural patterns of one contact end's 6x3 blocks (fixed, so the sparsity
# pattern never depends on the data).
_EQ_MASK = np.vstack([np.eye(3, dtype=bool), ~np.eye(3, dtype=bool)])
_ST_MASK = np.array([[m in (i, j) for m in range(3)] for i, j in VOIGT_INDEX])
_SHEAR_FACTOR = np.array([1.0 if i == j else 2.0 for i, j in VOIGT_INDEX])


@dataclass(frozen=True)
class Operators:
    """The linear operators of one dataset.

    K_eq: (6 N_p, 3 N_c) equilibrium rows, units m (force rows carry kappa_p).
    K_st: (6 N_s, 3 N_c) stress-force rows of the N_s particles with a stress, units m.
    b_st: (6 N_s,) right-hand side V_p sigma_p (shear rows doubled), units N m.
    stress_particles: (N_s,) indices of the particles that own the K_st rows.
    kappa_m: (N_p,) kappa_p used in the force rows.
    """

    K_eq: sp.csr_matrix
    K_st: sp.csr_matrix
    b_st: np.ndarray
    stress_particles: np.ndarray
    kappa_m: np.ndarray

    @property
    def n_equations(self) -> int:
        return self.K_eq.shape[0] + self.K_st.shape[0]

    @property
    def n_unknowns(self) -> int:
        return self.K_eq.shape[1]


def mean_coordination(ds: Dataset) -> float:
    """Mean contacts per particle, wall contacts included: (2 N_pp + N_pw) / N_p."""
    n_pair = int(np.count_nonzero(ds.contact_q >= 0))
    n_wall = ds.n_contacts - n_pair
    return (2 * n_pair + n_wall) / ds.n_particles


def contact_ends(ds: Dataset) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(particle, contact, sign) for every particle end of every contact."""
    contacts = np.arange(ds.n_contacts)
    pair = ds.contact_q >= 0
    particle = np.concatenate([ds.contact_p, ds.contact_q[pair]])
    contact = np.concatenate([contacts, contacts[pair]])
    sign = np.concatenate([np.ones(ds.n_contacts), -np.ones(int(pair.sum()))])
    return particle, contact, sign


def _blocks_to_csr(blocks, particle, contact, mask, n_rows_per, shape, row_of_particle=None):
    rows_p = particle if row_of_particle is None else row_of_particle[particle]
    rows = n_rows_per * rows_p[:, None, None] + np.arange(n_rows_per)[None, :, None]
    cols = 3 * contact[:, None, None] + np.arange(3)[None, None, :]
    rows, cols = np.broadcast_arrays(rows, cols)
    sel = np.broadcast_to(mask, blocks.shape)
    return sp.csr_matrix((blocks[sel], (rows[sel], cols[sel])), shape=shape)


def build_operators(
    ds: Dataset, *, lever: LeverArm = "centre", kappa: KappaRule = "coordination"
) -> Operators:
    """Build K_eq, K_st and b_st for a dataset.

    lever="centre", kappa="coordination" is the paper's method 3; lever="origin",
    kappa="unit" gives the older, origin-dependent matrices of methods 1 and 2.
    Particles whose stress has any NaN component get no K_st rows.
    """
    n_p, n_c = ds.n_particles, ds.n_contacts
    particle, contact, sign = contact_ends(ds)
    r = ds.contact_point_m[contact]
    if lever == "centre":
        r = r - ds.centre_m[particle]
    elif lever != "origin":
        raise ValueError(f"lever must be 'centre' or 'origin', not {lever!r}")
    if kappa == "coordination":
        kappa_m = kappa_coefficient(mean_coordination(ds)) * ds.radius_m
    elif kappa == "unit":
        kappa_m = np.ones(n_p)
    else:
        raise ValueError(f"kappa must be 'coordination' or 'unit', not {kappa!r}")

    n_e = len(particle)
    eq = np.zeros((n_e, 6, 3))
    eq[:, [0, 1, 2], [0, 1, 2]] = kappa_m[particle, None]
    x, y, z = r[:, 0], r[:, 1], r[:, 2]
    # moment rows: skew(r) so that row k of the block times f is (r x f)_k
    eq[:, 3, 1], eq[:, 3, 2] = -z, y
    eq[:, 4, 0], eq[:, 4, 2] = z, -x
    eq[:, 5, 0], eq[:, 5, 1] = -y, x
    eq *= sign[:, None, None]

    st = np.zeros((n_e, 6, 3))
    for k, (i, j) in enumerate(VOIGT_INDEX):
        if i == j:
            st[:, k, i] = r[:, i]
        else:
            st[:, k, j] = r[:, i]
            st[:, k, i] = r[:, j]
    st *= sign[:, None, None]

    K_eq = _blocks_to_csr(eq, particle, contact, _EQ_MASK, 6, (6 * n_p, 3 * n_c))

    has_stress = ~np.isnan(ds.stress_pa).any(axis=1)
    stress_particles = np.flatnonzero(has_stress)
    row_of = np.full(n_p, -1)
    row_of[stress_particles] = np.arange(len(stress_particles))
    keep = has_stress[particle]
    K_st = _blocks_to_csr(
        st[keep], particle[keep], contact[keep], _ST_MASK, 6,
        (6 * len(stress_particles), 3 * n_c), row_of_particle=row_of,
    )
    b_st = (
        ds.volume_m3[stress_particles, None] * ds.stress_pa[stress_particles] * _SHEAR_FACTOR
    ).ravel()
    return Operators(K_eq, K_st, b_st, stress_particles, kappa_m)


def stresses_from_forces(ds: Dataset, forces_n: np.ndarray) -> np.ndarray:
    """Per-particle Voigt stresses (Pa) K_st f / V of every particle, from (N_c, 3) forces."""
    full = ds.replace(stress_pa=np.zeros((ds.n_particles, 6)))
    ops = build_operators(full, kappa="unit")
    vs = (ops.K_st @ np.asarray(forces_n, float).ravel()).reshape(-1, 6) / _SHEAR_FACTOR
    return vs / ds.volume_m3[:, None]
