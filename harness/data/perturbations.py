"""Error scenarios as seeded, composable transformations Dataset -> Dataset (spec section 8).

Every step takes a Dataset and an ``rng`` (a numpy Generator, used when the step draws)
and returns a new Dataset; the input is never changed. Steps register themselves in
``harness.registry.PERTURBATIONS`` under the name a scenario uses, exactly as an outside
step does. ``apply_chain`` composes named steps in the order given, each with its own
generator derived from (seed, replicate, step), so adding a step never changes the draws
of the others.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from typing import Any

import numpy as np

from .conventions import WALL
from .dataset import Dataset
from ..errors import UserError
from ..registry import PERTURBATIONS

#: stress-noise standard deviations per unit E (spec section 8): diagonal, off-diagonal
NOISE_DIAGONAL = 1e-4
NOISE_OFF_DIAGONAL = 5e-5
#: the same per Voigt component (11, 22, 33, 23, 13, 12), in units of E
STRESS_NOISE_FRACTION = np.array([NOISE_DIAGONAL] * 3 + [NOISE_OFF_DIAGONAL] * 3)


def stress_noise_sd(ds: Dataset, scale: float = 1.0) -> np.ndarray:
    """(6,) standard deviation of the stress noise, in the dataset's stress unit."""
    e = ds.youngs_modulus_pa * scale
    return np.array([NOISE_DIAGONAL] * 3 + [NOISE_OFF_DIAGONAL] * 3) * e


@PERTURBATIONS.register("stress_noise", draws=True, bounds={"scale": (0.0, float("inf"))})
def add_stress_noise(ds: Dataset, scale: float, rng: np.random.Generator) -> Dataset:
    """Independent Gaussian noise on every stress component: sd E*1e-4 (diagonal), E*5e-5 (shear), x scale.

    Missing (NaN) stresses stay missing."""
    if scale < 0:
        raise ValueError(f"noise scale must be >= 0, not {scale}")
    noise = rng.standard_normal(ds.stress_pa.shape) * stress_noise_sd(ds, scale)
    return ds.replace(stress_pa=ds.stress_pa + noise)


@PERTURBATIONS.register("missing_stresses", draws=True, bounds={"n_p": (0.0, 1.0)})
def drop_stresses(ds: Dataset, n_p: float, rng: np.random.Generator) -> Dataset:
    """A random fraction n_p of particles loses its 6 stress rows (stress set to NaN)."""
    _check_fraction(n_p, "missing-stress fraction n_p")
    n = int(round(n_p * ds.n_particles))
    lost = rng.choice(ds.n_particles, size=n, replace=False)
    stress = ds.stress_pa.copy()
    stress[lost] = np.nan
    return ds.replace(stress_pa=stress)


@PERTURBATIONS.register("missing_contacts", draws=True, bounds={"n_c": (0.0, 1.0)})
def drop_contacts(ds: Dataset, n_c: float, rng: np.random.Generator) -> Dataset:
    """A random fraction n_c of contacts is deleted (its force columns go)."""
    _check_fraction(n_c, "missing-contact fraction n_c")
    n = int(round(n_c * ds.n_contacts))
    keep = np.ones(ds.n_contacts, bool)
    keep[rng.choice(ds.n_contacts, size=n, replace=False)] = False
    return ds.select_contacts(keep)


@PERTURBATIONS.register("virtual_contacts", draws=False, bounds={"n_r": (0.0, float("inf"))})
def add_virtual_contacts(ds: Dataset, n_r: float, rng: np.random.Generator | None = None) -> Dataset:
    """Over-detection: a contact for every non-touching pair with (d - R_p - R_q)/(R_p + R_q) < n_r/100.

    The virtual contact sits midway across the gap on the line of centres, with the
    particle-particle friction and a true force of zero.
    """
    if n_r < 0:
        raise UserError(f"n_r must be >= 0, got {n_r}")
    from scipy.spatial import cKDTree  # here: scipy.spatial takes 0.1-0.3 s to import

    tree = cKDTree(ds.centre_m)
    reach = 2 * ds.radius_m.max() * (1 + n_r / 100)
    pairs = tree.query_pairs(reach, output_type="ndarray")
    if len(pairs) == 0:
        return ds
    p, q = pairs[:, 0], pairs[:, 1]
    d_vec = ds.centre_m[p] - ds.centre_m[q]
    dist = np.linalg.norm(d_vec, axis=1)
    sum_r = ds.radius_m[p] + ds.radius_m[q]
    gap = (dist - sum_r) / sum_r
    touching = _pair_keys(ds.contact_p[ds.contact_q >= 0], ds.contact_q[ds.contact_q >= 0], ds.n_particles)
    new = (gap >= 0) & (gap < n_r / 100) & ~np.isin(_pair_keys(p, q, ds.n_particles), touching)
    p, q, d_vec, dist = p[new], q[new], d_vec[new], dist[new]
    n = d_vec / dist[:, None]
    # midway across the gap: from the surface of q, half the gap along n
    gap_len = dist - ds.radius_m[p] - ds.radius_m[q]
    point = ds.centre_m[q] + n * (ds.radius_m[q] + gap_len / 2)[:, None]
    mu = float(ds.meta.get("materials", {}).get("friction_pp", np.max(ds.contact_friction, initial=0.0)))
    k = len(p)
    return ds.replace(
        contact_p=np.concatenate([ds.contact_p, p]),
        contact_q=np.concatenate([ds.contact_q, q]),
        contact_wall=np.concatenate([ds.contact_wall, np.full(k, WALL)]),
        contact_point_m=np.vstack([ds.contact_point_m, point]),
        contact_normal=np.vstack([ds.contact_normal, n]),
        contact_friction=np.concatenate([ds.contact_friction, np.full(k, mu)]),
        force_n=None if ds.force_n is None else np.vstack([ds.force_n, np.zeros((k, 3))]),
        contact_virtual=np.concatenate([ds.virtual_mask, np.ones(k, bool)]),
    )


@PERTURBATIONS.register("stiffness_factor", draws=False, bounds={"u_f": (0.0, float("inf"))})
def scale_stresses(ds: Dataset, u_f: float, rng: np.random.Generator | None = None) -> Dataset:
    """Stiffness error: every stress multiplied by u_f."""
    return ds.replace(stress_pa=ds.stress_pa * u_f)


@PERTURBATIONS.register("friction", draws=False, bounds={"mu": (0.0, float("inf"))})
def set_friction(ds: Dataset, mu: float, rng: np.random.Generator | None = None) -> Dataset:
    """Friction error: the mu of particle-particle contacts in the constraints (walls keep theirs)."""
    if mu < 0:
        raise UserError(f"friction coefficient must be >= 0, got {mu}")
    return ds.replace(contact_friction=np.where(ds.contact_q >= 0, mu, ds.contact_friction))


@PERTURBATIONS.register("wall_friction", draws=False, bounds={"mu": (0.0, float("inf"))})
def set_wall_friction(ds: Dataset, mu: float, rng: np.random.Generator | None = None) -> Dataset:
    """The mu of particle-wall contacts in the constraints (0: frictionless, one unknown each;
    > 0: a Coulomb cone, three unknowns); particle-particle contacts keep theirs."""
    if mu < 0:
        raise UserError(f"wall friction coefficient must be >= 0, got {mu}")
    return ds.replace(contact_friction=np.where(ds.contact_q < 0, mu, ds.contact_friction))


@PERTURBATIONS.register("friction_scatter", draws=True, bounds={"relative_sd": (0.0, float("inf"))})
def scatter_friction(ds: Dataset, relative_sd: float, rng: np.random.Generator) -> Dataset:
    """Per-contact friction scatter: mu_a = mu (1 + sd N(0,1)), clipped at 0 (pair contacts)."""
    mu = ds.contact_friction * (1 + relative_sd * rng.standard_normal(ds.n_contacts))
    return ds.replace(contact_friction=np.where(ds.contact_q >= 0, np.clip(mu, 0, None), ds.contact_friction))


@PERTURBATIONS.register("unit_change", draws=False, bounds={"metres_per_unit": (0.0, float("inf"))})
def change_length_unit(ds: Dataset, metres_per_unit: float = 1e-6, rng: np.random.Generator | None = None) -> Dataset:
    """Express every length in a new unit (default micrometres) in all balance laws.

    Positions and radii / unit, volumes / unit^3, stresses (and E) x unit^2 so that
    V sigma keeps its value in N x unit; forces stay in newtons.
    """
    s = 1.0 / metres_per_unit
    materials = {**ds.meta.get("materials", {})}
    if "youngs_modulus_pa" in materials:
        materials["youngs_modulus_pa"] = materials["youngs_modulus_pa"] / s**2
    meta = {**ds.meta, "materials": materials, "length_unit_m": ds.meta.get("length_unit_m", 1.0) * metres_per_unit}
    return ds.replace(centre_m=ds.centre_m * s, radius_m=ds.radius_m * s, volume_m3=ds.volume_m3 * s**3,
                      stress_pa=ds.stress_pa / s**2, contact_point_m=ds.contact_point_m * s,
                      wall_point_m=ds.wall_point_m * s, meta=meta)


@PERTURBATIONS.register("origin_shift", draws=False)
def shift_origin(ds: Dataset, shift_m: Sequence[float] = (-1000.0, -1000.0, -1000.0),
                 rng: np.random.Generator | None = None) -> Dataset:
    """Translate every position by shift_m (default (-1, -1, -1) km, in the dataset's length unit)."""
    v = np.asarray(shift_m, float)
    return ds.replace(centre_m=ds.centre_m + v, contact_point_m=ds.contact_point_m + v,
                      wall_point_m=ds.wall_point_m + v)


@PERTURBATIONS.register("contact_point_noise", draws=True, bounds={"sigma_px": (0.0, float("inf")), "pixel_m": (0.0, float("inf"))})
def jitter_contact_points(ds: Dataset, sigma_px: float, pixel_m: float, rng: np.random.Generator) -> Dataset:
    """Sub-pixel Gaussian noise on contact points: sd sigma_px x pixel_m in each direction."""
    noise = rng.standard_normal(ds.contact_point_m.shape) * sigma_px * pixel_m
    return ds.replace(contact_point_m=ds.contact_point_m + noise)


@PERTURBATIONS.register("centre_noise", draws=True, bounds={"sigma_px": (0.0, float("inf")), "pixel_m": (0.0, float("inf"))})
def jitter_centres(ds: Dataset, sigma_px: float, pixel_m: float, rng: np.random.Generator) -> Dataset:
    """Sub-pixel Gaussian noise on particle centres; pair normals follow the noisy centres."""
    centre = ds.centre_m + rng.standard_normal(ds.centre_m.shape) * sigma_px * pixel_m
    pair = ds.contact_q >= 0
    normal = ds.contact_normal.copy()
    d = centre[ds.contact_p[pair]] - centre[ds.contact_q[pair]]
    normal[pair] = d / np.linalg.norm(d, axis=1, keepdims=True)
    return ds.replace(centre_m=centre, contact_normal=normal)


def apply_chain(ds: Dataset, steps: Sequence[tuple[str, dict[str, Any]]], seed: int, replicate: int = 0) -> Dataset:
    """Apply named perturbations in order; step k draws from default_rng([seed, replicate, k])."""
    for k, (name, params) in enumerate(steps):
        entry = PERTURBATIONS.get(name)
        check_step(name, params)
        ds = entry.obj(ds, **params, rng=np.random.default_rng([seed, replicate, k]))
        if not isinstance(ds, Dataset):
            raise UserError(f"perturbation {name!r} ({entry.origin}) returned {type(ds).__name__}, not a Dataset")
    return ds


def check_step(name: str, params: dict[str, Any]) -> None:
    """Check a step's parameters against its registered signature and bounds (before any
    point runs); the message names the step and the allowed parameters."""
    caps = PERTURBATIONS.get(name).capabilities
    unknown = [p for p in params if p not in caps["params"]] if not caps["accepts_any"] else []
    missing = [p for p in caps["required"] if p not in params]
    if unknown or missing:
        what = "; ".join(x for x in (unknown and f"unknown parameter(s) {', '.join(unknown)}",
                                     missing and f"missing {', '.join(missing)}") if x)
        raise UserError(f"perturbation {name!r}: {what}; its parameters: {', '.join(caps['params']) or 'none'}")
    for p, (lo, hi) in caps["bounds"].items():
        if p not in params:
            continue
        v = params[p]
        if not isinstance(v, (int, float)) or isinstance(v, bool) or not math.isfinite(v):
            raise UserError(f"perturbation {name!r}: {p} = {v!r} must be a finite number in [{lo:g}, {hi:g}]")
        if not lo <= v <= hi:
            raise UserError(f"perturbation {name!r}: {p} = {v} is outside [{lo:g}, {hi:g}]")


def chain_draws(steps: Sequence[tuple[str, dict[str, Any]]]) -> bool:
    """Whether any step draws random numbers (else seed and replicate do not matter)."""
    return any(PERTURBATIONS.get(name).capabilities["draws"] for name, _ in steps)


def _check_fraction(value: float, what: str) -> None:
    if not 0.0 <= value <= 1.0:
        raise UserError(f"{what} must be in [0, 1], got {value}")


def _pair_keys(p: np.ndarray, q: np.ndarray, n: int) -> np.ndarray:
    lo, hi = np.minimum(p, q), np.maximum(p, q)
    return lo.astype(np.int64) * n + hi
