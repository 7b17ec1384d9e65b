"""Columns a dataset's files may leave out: the reader derives them from the others, bit for bit.

A DEM packing's contact normals and contact points follow from the particle centres and
radii, and its true stresses from the contact forces and points. The shipped ground
truth is written without them (``Dataset.save(folder, lean=True)``) and ``Dataset.load``
computes them again. Each rule is a fixed sequence of IEEE operations (elementwise
``+ - * /`` and ``sqrt``, sums in a stated order, no library reduction whose order or
blocking could change between versions or machines), so the same inputs give the same
bits anywhere. The DEM assembler (harness.dem.assemble) computes the normals and points
with these very functions; the stress rule adds the terms in the order of
``harness.mechanics.operators.stresses_from_forces`` (``K_st f / V``, CSR rows summed in column order),
which a test checks. ``Dataset.save(lean=True)`` leaves a column out only when its rule
gives its values back bit for bit (:func:`derivable`), so leaving it out never changes a
number; a file that has the column keeps its own values.

Not derived: the particle volume (``4/3 pi R^3`` needs ``pow``, whose last bit depends on
the C library; and with one or two radii per packing the column costs next to nothing).
"""

from __future__ import annotations

import numpy as np

from .conventions import VOIGT_INDEX

#: the rules as the schema table states them (harness.data.schema)
NORMAL_RULE = "pair: (c_p − c_q) / ‖c_p − c_q‖; wall contact: the wall's normal"
POINT_RULE = ("pair: c_p − (R_p − δ/2) n with δ = R_p + R_q − ‖c_p − c_q‖ (the middle of the overlap); "
              "wall contact: c_p on the wall's plane (axis-aligned wall: that coordinate of the wall's point)")
STRESS_RULE = ("the stress of the contact forces, σ_ij = Σ (r_i f_j + r_j f_i) / 2V over the particle's "
               "contacts in table order, r = contact point − centre, f = the force on the particle (fx fy fz at p, "
               "their negative at q)")


def norm3(v: np.ndarray) -> np.ndarray:
    """(N,) lengths of (N, 3) vectors as sqrt((x² + y²) + z²), in that order."""
    return np.sqrt((v[:, 0] * v[:, 0] + v[:, 1] * v[:, 1]) + v[:, 2] * v[:, 2])


def pair_normals(centre: np.ndarray, p: np.ndarray, q: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Unit normals (c_p - c_q) / |c_p - c_q| of particle pairs, and the centre distances."""
    d = centre[p] - centre[q]
    dist = norm3(d)
    return d / dist[:, None], dist


def pair_points(centre: np.ndarray, radius: np.ndarray, p: np.ndarray, q: np.ndarray, normal: np.ndarray,
                dist: np.ndarray) -> np.ndarray:
    """c_p - (R_p - delta/2) n, delta = R_p + R_q - |c_p - c_q|: the middle of the overlap."""
    overlap = radius[p] + radius[q] - dist
    return centre[p] - (radius[p] - overlap / 2)[:, None] * normal


def _axis_aligned(normal: np.ndarray) -> np.ndarray:
    return (np.count_nonzero(normal, axis=1) == 1) & (np.abs(normal).max(axis=1, initial=0.0) == 1.0)


def wall_points(centre: np.ndarray, p: np.ndarray, wall_point: np.ndarray, wall_normal: np.ndarray,
                w: np.ndarray) -> np.ndarray:
    """The centres of particles p on the planes of walls w: for an axis-aligned wall the
    centre with that coordinate replaced by the wall point's (exact), else the orthogonal
    projection c - ((c - w0) . n) n."""
    x = centre[p].copy()
    n, w0 = wall_normal[w], wall_point[w]
    aligned = _axis_aligned(n)
    rows = np.flatnonzero(aligned)
    axis = np.argmax(np.abs(n[rows]), axis=1)
    x[rows, axis] = w0[rows, axis]
    other = ~aligned
    if other.any():
        a, m = x[other] - w0[other], n[other]
        height = (a[:, 0] * m[:, 0] + a[:, 1] * m[:, 1]) + a[:, 2] * m[:, 2]
        x[other] = x[other] - height[:, None] * m
    return x


def contact_normals(centre: np.ndarray, p: np.ndarray, q: np.ndarray, is_wall: np.ndarray,
                    w: np.ndarray, wall_normal: np.ndarray) -> np.ndarray:
    """(N_c, 3) normals into p: along the centres for a pair, the wall's normal for a wall contact."""
    normal = np.empty((len(p), 3))
    pair = ~is_wall
    normal[pair] = pair_normals(centre, p[pair], q[pair])[0]
    normal[is_wall] = wall_normal[w[is_wall]]
    return normal


def contact_points(centre: np.ndarray, radius: np.ndarray, p: np.ndarray, q: np.ndarray, is_wall: np.ndarray,
                   w: np.ndarray, normal: np.ndarray, wall_point: np.ndarray, wall_normal: np.ndarray) -> np.ndarray:
    """(N_c, 3) contact points: the middle of the overlap along ``normal`` for a pair, the
    centre on the wall's plane for a wall contact."""
    point = np.empty((len(p), 3))
    pair = ~is_wall
    pp, qq = p[pair], q[pair]
    point[pair] = pair_points(centre, radius, pp, qq, normal[pair], norm3(centre[pp] - centre[qq]))
    point[is_wall] = wall_points(centre, p[is_wall], wall_point, wall_normal, w[is_wall])
    return point


def contact_stresses(centre: np.ndarray, volume: np.ndarray, p: np.ndarray, q: np.ndarray, point: np.ndarray,
                     force: np.ndarray) -> np.ndarray:
    """(N_p, 6) Voigt stresses of the contact forces: per particle and component, the terms
    (sign r_i) f_j of its contacts (sign +1 at p, -1 at q; r = point - centre) added one by
    one from 0 in contact order (a shear component: r_j f_i, then r_i f_j, i < j, then / 2),
    then / V."""
    n_c = len(p)
    pair = q >= 0
    contacts = np.arange(n_c)
    particle = np.concatenate([p, q[pair]])
    contact = np.concatenate([contacts, contacts[pair]])
    sign = np.concatenate([np.ones(n_c), -np.ones(int(pair.sum()))])
    order = np.lexsort((contact, particle))  # by particle, then contact
    particle, contact, sign = particle[order], contact[order], sign[order]
    rank = np.arange(len(particle)) - np.searchsorted(particle, particle, side="left")
    r = point[contact] - centre[particle]
    f = force[contact]
    steps = [np.flatnonzero(rank == k) for k in range(int(rank.max(initial=-1)) + 1)]
    out = np.zeros((len(volume), 6))
    for k, (i, j) in enumerate(VOIGT_INDEX):
        lo, hi = min(i, j), max(i, j)
        terms = [(sign * r[:, hi]) * f[:, lo]] + ([] if i == j else [(sign * r[:, lo]) * f[:, hi]])
        total = np.zeros(len(volume))
        for rows in steps:  # the k-th contact of every particle at once: each particle once per step
            at = particle[rows]
            for t in terms:
                total[at] = total[at] + t[rows]
        out[:, k] = total / (1.0 if i == j else 2.0)
    return out / volume[:, None]


def contact_geometry(ds) -> tuple[np.ndarray, np.ndarray]:
    """(normals, points), each (N_c, 3), of the contacts of dataset ``ds`` by the rules above,
    from its centres (m), radii (m) and walls: what a perturbation that moves or resizes
    particles calls to keep its contacts consistent (``ds.replace(contact_normal=n,
    contact_point_m=x)``)."""
    is_wall = ds.contact_q < 0
    w = np.where(is_wall, ds.contact_wall, 0)
    normal = contact_normals(ds.centre_m, ds.contact_p, ds.contact_q, is_wall, w, ds.wall_normal)
    point = contact_points(ds.centre_m, ds.radius_m, ds.contact_p, ds.contact_q, is_wall, w, normal,
                           ds.wall_point_m, ds.wall_normal)
    return normal, point


def _same(a: np.ndarray, b: np.ndarray) -> bool:
    return a.dtype == b.dtype and a.shape == b.shape and a.tobytes() == b.tobytes()


def derivable(ds) -> frozenset[str]:
    """Which column groups of dataset ``ds`` (a harness.data.dataset.Dataset) the reader would give
    back bit for bit if left out: "normal" (nx ny nz), "point" (x y z of the contacts),
    "stress" (s11 ... s12). The point rule is checked with ds's own normals and the stress
    rule with its own points: the values the reader has when it derives them."""
    is_wall = ds.contact_q < 0
    w = np.where(is_wall, ds.contact_wall, 0)
    with np.errstate(all="ignore"):  # a degenerate dataset just derives nothing
        normal = contact_normals(ds.centre_m, ds.contact_p, ds.contact_q, is_wall, w, ds.wall_normal)
        point = contact_points(ds.centre_m, ds.radius_m, ds.contact_p, ds.contact_q, is_wall, w, ds.contact_normal,
                               ds.wall_point_m, ds.wall_normal)
        stress = None if ds.force_n is None else contact_stresses(
            ds.centre_m, ds.volume_m3, ds.contact_p, ds.contact_q, ds.contact_point_m, ds.force_n)
    found = set()
    if _same(normal, ds.contact_normal):
        found.add("normal")
    if _same(point, ds.contact_point_m):
        found.add("point")
    if stress is not None and _same(stress, ds.stress_pa):
        found.add("stress")
    return frozenset(found)
