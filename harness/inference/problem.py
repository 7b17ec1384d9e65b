"""The force-inference optimisation problem (spec section 5), solver independent.

Unknowns are local force components per contact, f_n then (f_t1, f_t2) when the contact
has friction (frictionless contacts carry only f_n), divided by a force scale; rows are
divided by a length scale so both norms of Eq. 12 are O(1). Back-ends turn a Problem
into their own standard form.
"""

from __future__ import annotations

import logging
from dataclasses import dataclass, replace
from typing import Literal

import numpy as np
import scipy.sparse as sp

from ..data.conventions import tangent_frames
from ..data.dataset import Dataset
from ..mechanics.operators import Operators, build_operators

log = logging.getLogger(__name__)

Objective = Literal["norm", "squared"]
Cone = Literal["soc", "pyramid"]

#: lambda used when none is given, per method.
DEFAULT_LAMBDA = {1: None, 2: 1.0, 3: 1.0}


@dataclass(frozen=True)
class Problem:
    """One inference problem in scaled units.

    Method 1: minimise ||A_st x - b|| subject to A_eq x = 0 (``lam`` is None).
    Methods 2, 3, objective "norm": minimise lam ||A_eq x||_j + ||A_st x - b||_j (Eq. 12).
    Objective "squared" (j = 2 only): minimise lam ||A_eq x||^2 + ||A_st x - b||^2, the
    weight lam multiplying the squared norm (not lam^2).
    Constraints per frictional contact: x_n >= 0 and ||x_t|| <= mu x_n (cone "soc"),
    or the inscribed ``facets``-sided pyramid (cone "pyramid"); frictionless: x_n >= 0.

    A_eq: (m_eq, n_u), A_st: (m_st, n_u) dimensionless; b: (m_st,);
    basis: (3 N_c, n_u) maps x to global forces in units of force_scale_n;
    first_unknown: (N_c,) column of each contact's f_n; frictional, mu: (N_c,).
    Physical quantities: f = force_scale_n * basis @ x (N), residuals times
    force_scale_n * length_scale_m (N m).
    """

    method: int
    norm: int
    lam: float | None
    objective: Objective
    cone: Cone
    facets: int
    A_eq: sp.csr_matrix
    A_st: sp.csr_matrix
    b: np.ndarray
    basis: sp.csr_matrix
    first_unknown: np.ndarray
    frictional: np.ndarray
    mu: np.ndarray
    force_scale_n: float
    length_scale_m: float

    def __post_init__(self) -> None:
        n_u = self.A_eq.shape[1]
        n_c = len(self.first_unknown)
        if self.method not in (1, 2, 3):
            raise ValueError(f"method must be 1, 2 or 3, not {self.method!r}")
        if self.norm not in (1, 2):
            raise ValueError(f"norm j must be 1 or 2, not {self.norm!r}")
        if self.objective not in ("norm", "squared"):
            raise ValueError(f"objective must be 'norm' or 'squared', not {self.objective!r}")
        if self.objective == "squared" and self.norm != 2:
            raise ValueError("the squared objective is defined for j = 2 only")
        if self.cone not in ("soc", "pyramid"):
            raise ValueError(f"cone must be 'soc' or 'pyramid', not {self.cone!r}")
        if self.cone == "pyramid" and self.facets < 3:
            raise ValueError(f"a pyramid needs at least 3 facets, not {self.facets}")
        if (self.method == 1) != (self.lam is None):
            raise ValueError("method 1 takes no lambda; methods 2 and 3 need one")
        if self.lam is not None and not self.lam > 0:
            raise ValueError(f"lambda must be positive, not {self.lam}")
        if self.A_st.shape[1] != n_u or self.basis.shape != (3 * n_c, n_u):
            raise ValueError("A_eq, A_st and basis disagree on the number of unknowns")
        if self.b.shape != (self.A_st.shape[0],):
            raise ValueError(f"b has shape {self.b.shape}, expected ({self.A_st.shape[0]},)")
        if self.frictional.shape != (n_c,) or self.mu.shape != (n_c,):
            raise ValueError("frictional and mu must have one entry per contact")
        if np.any(self.mu[self.frictional] <= 0):
            raise ValueError("a frictional contact needs mu > 0")
        expected = int(np.where(self.frictional, 3, 1).sum())
        if n_u != expected:
            raise ValueError(f"{n_u} unknowns, but the contacts need {expected}")

    @property
    def n_unknowns(self) -> int:
        return self.A_eq.shape[1]

    @property
    def n_equations(self) -> int:
        return self.A_eq.shape[0] + self.A_st.shape[0]

    @property
    def n_contacts(self) -> int:
        return len(self.first_unknown)

    def forces(self, x: np.ndarray) -> np.ndarray:
        """(N_c, 3) global forces (N) from scaled unknowns x."""
        return (self.force_scale_n * (self.basis @ x)).reshape(-1, 3)

    def unknowns(self, forces_n: np.ndarray) -> np.ndarray:
        """Scaled unknowns x from (N_c, 3) global forces (projected on the basis)."""
        return (self.basis.T @ np.asarray(forces_n, float).ravel()) / self.force_scale_n

    def residual_norms(self, x: np.ndarray) -> tuple[float, float]:
        """(||K_eq f||_j, ||K_st f - b_st||_j) in N m, in this problem's norm j."""
        scale = self.force_scale_n * self.length_scale_m
        r1 = self.A_eq @ x
        r2 = self.A_st @ x - self.b
        return (scale * float(np.linalg.norm(r1, self.norm)),
                scale * float(np.linalg.norm(r2, self.norm)))

    def objective_value(self, x: np.ndarray) -> float:
        """The objective of this problem at x, in physical units (N m, or (N m)^2)."""
        eq, st = self.residual_norms(x)
        lam = 0.0 if self.lam is None else self.lam
        if self.objective == "squared":
            return lam * eq**2 + st**2
        return lam * eq + st

    def block_scaled(self) -> "Problem":
        """The same problem with each norm block divided by one scalar, its RMS row norm:
        A_eq / s_eq, (A_st, b) / s_st, lambda s_eq / s_st (lambda s_eq^2 / s_st^2 for the
        squared objective). The objective becomes the original one divided by s_st (s_st^2),
        so the optimiser is unchanged; only a scalar per norm keeps a sum of norms intact."""
        s_eq = _rms_row_norm(self.A_eq)
        s_st = _rms_row_norm(self.A_st)
        lam = self.lam
        if lam is not None:
            ratio = s_eq / s_st
            lam = lam * (ratio**2 if self.objective == "squared" else ratio)
        return replace(self, A_eq=(self.A_eq / s_eq).tocsr(), A_st=(self.A_st / s_st).tocsr(),
                       b=self.b / s_st, lam=lam)


def _rms_row_norm(A: sp.csr_matrix) -> float:
    """sqrt(sum A_ij^2 / rows), or 1 for an empty or zero matrix."""
    s = float(np.sqrt(A.multiply(A).sum() / A.shape[0])) if A.shape[0] else 0.0
    return s if np.isfinite(s) and s > 0 else 1.0


def local_basis(normals: np.ndarray, frictional: np.ndarray) -> tuple[sp.csr_matrix, np.ndarray]:
    """(3 N_c, n_u) map from local unknowns (f_n[, f_t1, f_t2]) to global forces, and
    the column of each contact's f_n. Frame: (n, t1, t2) of conventions.tangent_frames."""
    normals = np.asarray(normals, float)
    t1, t2 = tangent_frames(normals)
    n_c = len(normals)
    k = np.where(frictional, 3, 1)
    first = np.concatenate([[0], np.cumsum(k)[:-1]]).astype(np.int64)
    frames = np.stack([normals, t1, t2], axis=2)  # (N_c, xyz, local)
    rows = 3 * np.arange(n_c)[:, None, None] + np.arange(3)[None, :, None]
    cols = first[:, None, None] + np.arange(3)[None, None, :]
    rows, cols = np.broadcast_arrays(rows, cols)
    use = np.broadcast_to((np.arange(3)[None, :] < k[:, None])[:, None, :], rows.shape)
    basis = sp.csr_matrix((frames[use], (rows[use], cols[use])), shape=(3 * n_c, int(k.sum())))
    return basis, first


def force_scale(ops: Operators, length_scale_m: float, n_contacts: int) -> float:
    """A typical contact force (N) from the stress rows: mean |tr(V sigma)| / (Z R),
    since tr(V sigma) = sum_a r_a . f_a ~ Z R f_n. Only conditions the problem."""
    b = ops.b_st.reshape(-1, 6)
    n_s = max(len(b), 1)
    z = max(2.0 * n_contacts / max(ops.K_eq.shape[0] // 6, 1), 1.0)
    scale = float(np.mean(np.abs(b[:, :3].sum(axis=1)))) / (z * length_scale_m) if len(b) else 0.0
    if not np.isfinite(scale) or scale <= 0:
        scale = float(np.abs(ops.b_st).max(initial=0.0)) / (n_s * length_scale_m)
    return scale if np.isfinite(scale) and scale > 0 else 1.0


def build_problem(
    ds: Dataset,
    *,
    method: int = 3,
    norm: int = 2,
    lam: float | None = None,
    objective: Objective = "norm",
    cone: Cone = "soc",
    facets: int = 8,
) -> Problem:
    """Assemble the Problem of ``method`` (1, 2, 3) for a dataset.

    Methods 1 and 2 use lever arms from the origin and kappa = 1 (spec section 5);
    lam defaults to 1 for methods 2 and 3 and must be None for method 1.

    Method 1 is assembled in an equivalent, origin-free form: per particle the origin
    rows are K_eq^o = T_p K_eq^c and K_st^o = K_st^c + sym(c_p (x) F_p), with K^c the
    rows about the particle centre c_p, F_p its force sum and T_p = [[I, 0], [[c_p]x, I]]
    invertible. So K_eq^o f = 0 and K_eq^c f = 0 are the same constraint, and on it
    F_p = 0 makes K_st^o f = K_st^c f: same feasible set, same objective, same optimum.
    The origin form carries lever arms 1e6 times the particle size after a 1 km origin
    shift, on which the interior point stops with a numerical error
    (tests/test_inference_backends.py).
    """
    if method not in (1, 2, 3):
        raise ValueError(f"method must be 1, 2 or 3, not {method!r}")
    if method == 1:
        if lam is not None:
            raise ValueError("method 1 has no lambda (equilibrium is a hard constraint)")
    elif lam is None:
        lam = DEFAULT_LAMBDA[method]
    if method == 3:
        ops = build_operators(ds, lever="centre", kappa="coordination")
    else:
        ops = build_operators(ds, lever="origin" if method == 2 else "centre", kappa="unit")
    mu = np.asarray(ds.contact_friction, float)
    frictional = mu > 0
    basis, first = local_basis(ds.contact_normal, frictional)
    length = float(np.mean(ds.radius_m))
    fscale = force_scale(ops, length, ds.n_contacts)
    A_eq = sp.csr_matrix(ops.K_eq @ basis) / length
    A_st = sp.csr_matrix(ops.K_st @ basis) / length
    b = ops.b_st / (fscale * length)
    log.debug("problem: method %d, %d equations, %d unknowns, F = %.3g N, L = %.3g m",
              method, A_eq.shape[0] + A_st.shape[0], A_eq.shape[1], fscale, length)
    return Problem(method, norm, lam, objective, cone, int(facets), A_eq.tocsr(), A_st.tocsr(),
                   b, basis, first, frictional, mu, fscale, length)
