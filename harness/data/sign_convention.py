"""Catch data written in the other sign convention (spec section 2: tension positive).

A packing of cohesionless grains pushed together has compressive particle stresses:
with the contact point at ``c_p - r n`` and a repulsive force ``f = f_n n`` (f_n >= 0)
on p, each term ``x (x) f`` of ``sigma_p = (1/V) sum x (x) f`` has a negative trace. So
under our convention (tension positive, the force on p by q, the normal into p) a
compressed packing has ``s11 + s22 + s33 < 0`` for nearly every grain and ``f . n > 0``
for nearly every contact. Data in the geomechanics convention (compression positive)
show the opposite, and the Coulomb cones then admit only forces near zero. These
checks turn that into a message that names the convention instead of a silent
"optimal" solve with meaningless forces.
"""

from __future__ import annotations

import numpy as np

from ..errors import UserError

CONVENTION = ("this harness uses tension positive (a compressed packing has negative normal stresses "
              "s11, s22, s33) and fx fy fz = the force on p by q, with the normal into p")
#: more than this fraction of grains with a tensile trace, and a tensile mean: wrong sign
TENSILE_ERROR = 0.5
#: more than this fraction (but not wrong-signed as a whole): ambiguous, warn
TENSILE_WARN = 0.25
#: recovered stresses below this fraction of the given ones: the solve found "no forces"
VANISHING_FORCES = 1e-2


class SignConventionError(UserError, ValueError):
    """Stresses or forces whose sign contradicts the convention (most likely the other convention)."""


def tensile_fraction(stress_pa: np.ndarray) -> tuple[float, int, int, float]:
    """(fraction of grains with s11+s22+s33 > 0, their number, grains with a nonzero known trace,
    mean trace in Pa) over the grains whose stress is known."""
    trace = stress_pa[:, 0] + stress_pa[:, 1] + stress_pa[:, 2]
    trace = trace[np.isfinite(trace) & (trace != 0)]
    if not len(trace):
        return 0.0, 0, 0, 0.0
    n_tensile = int((trace > 0).sum())
    return n_tensile / len(trace), n_tensile, len(trace), float(trace.mean())


def stress_sign_problem(stress_pa: np.ndarray, noise_sd_pa: float | None = None) -> tuple[str | None, str | None]:
    """(error message, warning message) about the stresses' sign; each None when there is none.

    ``noise_sd_pa``: the standard deviation of each diagonal stress component's noise, when
    known. Very noisy stresses of a compressed packing can show a tensile mean trace by
    chance; when the mean trace is within 4 standard errors (sqrt(3) sd / sqrt(n)) of zero,
    noise alone explains it and the sign is only warned about."""
    frac, n_tensile, n, mean = tensile_fraction(stress_pa)
    what = (f"s11 + s22 + s33 > 0 for {n_tensile} of {n} particles, mean {mean:.3g} Pa")
    noise_explains = bool(noise_sd_pa and np.isfinite(noise_sd_pa) and n
                          and mean < 4 * np.sqrt(3) * noise_sd_pa / np.sqrt(n))
    if frac > TENSILE_ERROR and mean > 0 and noise_explains:
        return None, (f"the stresses are mostly tensile ({what}), but within the stress noise "
                      f"(sd {noise_sd_pa:.3g} Pa) of a compressed packing; {CONVENTION}")
    if frac > TENSILE_ERROR and mean > 0:
        return (f"the stresses are mostly tensile ({what}); {CONVENTION}. If your data use compression "
                "positive (common in geomechanics), negate s11 ... s12", None)
    if frac > TENSILE_WARN or mean > 0:
        return None, (f"many stresses are tensile ({what}); {CONVENTION}. Check the sign convention of "
                      "s11 ... s12 (compression positive must be negated)")
    return None, None


def force_sign_problem(force_n: np.ndarray, normal: np.ndarray) -> str | None:
    """An error message when most contact forces pull the grains together (f . n < 0)."""
    fn = np.einsum("ij,ij->i", force_n, normal)
    nonzero = fn != 0
    n_pull = int((fn < 0).sum())
    if nonzero.any() and n_pull > TENSILE_ERROR * nonzero.sum():
        return (f"most contact forces are attractive (f . n < 0 for {n_pull} of {int(nonzero.sum())} contacts); "
                f"{CONVENTION}, so a repulsive contact has f . n > 0. Negate fx fy fz if they are the force "
                "on q by p")
    return None


def vanishing_forces_problem(given_pa: np.ndarray, recovered_pa: np.ndarray) -> str | None:
    """An error message when the inferred forces explain (almost) none of the given stresses."""
    known = np.isfinite(given_pa).all(axis=1)
    given = float(np.linalg.norm(given_pa[known]))
    if not known.any() or given == 0:
        return None
    ratio = float(np.linalg.norm(recovered_pa[known])) / given
    if ratio < VANISHING_FORCES:
        frac, n_tensile, n, _ = tensile_fraction(given_pa)
        return (f"the inferred forces are ~0 while the stresses are not (|K_st f / V| = {ratio:.2g} of |s|; "
                f"{n_tensile} of {n} particles have a tensile trace): the stresses cannot be matched by "
                f"repulsive contact forces. {CONVENTION}; data in compression-positive convention must be negated")
    return None
