"""Error measures between inferred and ground-truth forces and stresses (spec section 7).

Force measures compare magnitudes (|f| - |f_GT|, not |f - f_GT|). Averages run over
the true contacts that took part in the inference (``mask``); contacts that are not
true (virtual, zero ground-truth force) are reported separately.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .conventions import VOIGT

#: Strong-network classes: name -> threshold on |f_GT| / <|f_GT|> (strictly greater).
FORCE_CLASSES = {"all": None, "above_mean": 1.0, "above_2mean": 2.0}


def _arrays(inferred_n: np.ndarray, truth_n: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    f = np.asarray(inferred_n, float).reshape(-1, 3)
    g = np.asarray(truth_n, float).reshape(-1, 3)
    if f.shape != g.shape:
        raise ValueError(f"inferred {f.shape} and true {g.shape} forces differ in shape")
    return f, g


def _mask(mask: np.ndarray | None, n: int) -> np.ndarray:
    if mask is None:
        return np.ones(n, bool)
    mask = np.asarray(mask, bool)
    if mask.shape != (n,):
        raise ValueError(f"mask has shape {mask.shape}, expected ({n},)")
    return mask


def magnitude_errors(inferred_n: np.ndarray, truth_n: np.ndarray) -> np.ndarray:
    """Signed f_se^a = |f_a| - |f_GT,a| (N), per contact."""
    f, g = _arrays(inferred_n, truth_n)
    return np.linalg.norm(f, axis=1) - np.linalg.norm(g, axis=1)


def normal_errors(inferred_n: np.ndarray, truth_n: np.ndarray, normals: np.ndarray) -> np.ndarray:
    """Signed f_n,se^a = n_a . f_a - n_a . f_GT,a (N), per contact."""
    f, g = _arrays(inferred_n, truth_n)
    n = np.asarray(normals, float)
    return np.einsum("ij,ij->i", f - g, n)


def angle_errors_deg(inferred_n: np.ndarray, truth_n: np.ndarray) -> np.ndarray:
    """theta_e^a = arccos(f . f_GT / (|f| |f_GT|)) in degrees, cosine clipped to [-1, 1].

    Zero forces: theta = 0 if both forces are exactly zero, 90 degrees if exactly one is.
    """
    f, g = _arrays(inferred_n, truth_n)
    nf, ng = np.linalg.norm(f, axis=1), np.linalg.norm(g, axis=1)
    both = (nf > 0) & (ng > 0)
    cos = np.zeros(len(f))
    cos[both] = np.einsum("ij,ij->i", f[both], g[both]) / (nf[both] * ng[both])
    theta = np.degrees(np.arccos(np.clip(cos, -1.0, 1.0)))
    theta[(nf == 0) & (ng == 0)] = 0.0
    return theta


def directed_angle_errors_deg(inferred_n: np.ndarray, truth_n: np.ndarray,
                              mean_force_n: float | None = None) -> np.ndarray:
    """theta_e^a in degrees where both forces have a direction (see ``directed``), NaN
    elsewhere: the per-contact form of theta_e, for PDFs and per-contact uncertainties.
    ``mean_force_n`` defaults to the mean true magnitude."""
    f, g = _arrays(inferred_n, truth_n)
    if mean_force_n is None:
        mean_force_n = float(np.linalg.norm(g, axis=1).mean()) if len(g) else np.nan
    true_dir, inferred_dir = directed(f, g, mean_force_n)
    return np.where(true_dir & inferred_dir, angle_errors_deg(f, g), np.nan)


def stress_errors(inferred_pa: np.ndarray, truth_pa: np.ndarray,
                  particles: np.ndarray | None = None) -> dict[str, float]:
    """sigma^e_ij = sum_p |sigma^GT_ij - sigma_ij| / sum_p |sigma^GT_ij| per Voigt
    component (keys "11" ... "12"), over ``particles`` (mask or indices; default all).
    NaN when the selection is empty or the true component is identically zero."""
    s = np.asarray(inferred_pa, float).reshape(-1, 6)
    t = np.asarray(truth_pa, float).reshape(-1, 6)
    if particles is not None:
        s, t = s[particles], t[particles]
    num = np.abs(t - s).sum(axis=0)
    den = np.abs(t).sum(axis=0)
    with np.errstate(invalid="ignore", divide="ignore"):
        err = np.where(den > 0, num / den, np.nan)
    return {c: float(e) for c, e in zip(VOIGT, err)}


#: a true force below this fraction of <|f_GT|> has no defined direction: the contact
#: barely touches (a relaxed LIGGGHTS packing has ~1 % of them, at 1e-14 <|f_GT|>), and
#: any solver answers there with a force of its tolerance's size in a random direction
ZERO_FORCE_FRACTION = 1e-6
#: an inferred force below this fraction of <|f_GT|> sits at the cone apex: under noise the
#: sum-of-norms optimum zeroes a few percent of the contacts exactly, and the direction of
#: such a zero vector is whatever the solver's last iterate left (spec section 7)
ZEROED_FORCE_FRACTION = 1e-4


@dataclass(frozen=True)
class ForceErrors:
    """Force errors over one set of contacts. f_e and f_n_e are normalised by <|f_GT|>
    (fractions, over every contact); f_se, f_n_se signed means normalised likewise.
    theta_e in degrees, over the contacts where both forces have a direction (true
    > ZERO_FORCE_FRACTION <|f_GT|>, inferred > ZEROED_FORCE_FRACTION <|f_GT|>);
    zeroed_fraction: the fraction of contacts with a true force whose inferred force is
    below ZEROED_FORCE_FRACTION <|f_GT|> (left out of theta_e, kept in f_e)."""

    n_contacts: int
    f_e: float
    f_se: float
    f_n_e: float
    f_n_se: float
    theta_e: float
    zeroed_fraction: float


def force_errors(
    inferred_n: np.ndarray,
    truth_n: np.ndarray,
    normals: np.ndarray,
    mask: np.ndarray | None = None,
    *,
    mean_force_n: float | None = None,
) -> ForceErrors:
    """Averages over the contacts in ``mask`` (default all). Normalisation <|f_GT|> is
    the mean true magnitude over ``mask`` unless ``mean_force_n`` is given."""
    f, g = _arrays(inferred_n, truth_n)
    m = _mask(mask, len(f))
    if mean_force_n is None:
        mean_force_n = float(np.linalg.norm(g[m], axis=1).mean()) if m.any() else np.nan
    if not m.any():
        return ForceErrors(0, np.nan, np.nan, np.nan, np.nan, np.nan, np.nan)
    fse = magnitude_errors(f[m], g[m])
    fnse = normal_errors(f[m], g[m], np.asarray(normals, float)[m])
    true_dir, inferred_dir = directed(f[m], g[m], mean_force_n)
    theta = angle_errors_deg(f[m][true_dir & inferred_dir], g[m][true_dir & inferred_dir])
    return ForceErrors(
        n_contacts=int(m.sum()),
        f_e=float(np.abs(fse).mean() / mean_force_n),
        f_se=float(fse.mean() / mean_force_n),
        f_n_e=float(np.abs(fnse).mean() / mean_force_n),
        f_n_se=float(fnse.mean() / mean_force_n),
        theta_e=float(theta.mean()) if len(theta) else np.nan,
        zeroed_fraction=float((true_dir & ~inferred_dir).sum() / true_dir.sum()) if true_dir.any() else np.nan,
    )


def directed(inferred_n: np.ndarray, truth_n: np.ndarray, mean_force_n: float) -> tuple[np.ndarray, np.ndarray]:
    """(true force has a direction, inferred force has one) per contact: magnitudes above
    ZERO_FORCE_FRACTION and ZEROED_FORCE_FRACTION times ``mean_force_n`` (N)."""
    f, g = _arrays(inferred_n, truth_n)
    return (np.linalg.norm(g, axis=1) > ZERO_FORCE_FRACTION * mean_force_n,
            np.linalg.norm(f, axis=1) > ZEROED_FORCE_FRACTION * mean_force_n)


def force_errors_by_class(
    inferred_n: np.ndarray,
    truth_n: np.ndarray,
    normals: np.ndarray,
    mask: np.ndarray | None = None,
) -> dict[str, ForceErrors]:
    """force_errors for the classes of FORCE_CLASSES (all, |f_GT| > <|f_GT|>,
    |f_GT| > 2 <|f_GT|>), each normalised by the <|f_GT|> of all masked contacts."""
    f, g = _arrays(inferred_n, truth_n)
    m = _mask(mask, len(f))
    mag = np.linalg.norm(g, axis=1)
    mean = float(mag[m].mean()) if m.any() else np.nan
    out = {}
    for name, k in FORCE_CLASSES.items():
        sel = m if k is None else m & (mag > k * mean)
        out[name] = force_errors(f, g, normals, sel, mean_force_n=mean)
    return out


def normalised_errors(inferred_n: np.ndarray, truth_n: np.ndarray,
                      mask: np.ndarray | None = None) -> np.ndarray:
    """Per-contact f_e,n^a = | |f_a| - |f_GT,a| | / <|f_GT|> over the masked contacts."""
    f, g = _arrays(inferred_n, truth_n)
    m = _mask(mask, len(f))
    mean = np.linalg.norm(g[m], axis=1).mean()
    return np.abs(magnitude_errors(f[m], g[m])) / mean


def spurious_forces(inferred_n: np.ndarray, virtual: np.ndarray,
                    mean_force_n: float) -> dict[str, float]:
    """Forces inferred on virtual contacts (true force zero): count, mean and max
    magnitude normalised by the true mean force."""
    f = np.asarray(inferred_n, float).reshape(-1, 3)[np.asarray(virtual, bool)]
    mag = np.linalg.norm(f, axis=1)
    if not len(mag):
        return {"n_virtual": 0, "mean_norm": np.nan, "max_norm": np.nan}
    return {"n_virtual": int(len(mag)), "mean_norm": float(mag.mean() / mean_force_n),
            "max_norm": float(mag.max() / mean_force_n)}
