"""Synthetic sphere packings with exactly balanced, admissible contact forces (test helper).

A jittered simple-cubic lattice of spheres inside a box of six frictionless walls;
contacts join lattice neighbours and boundary particles to their walls. Forces are an
isotropic-compression guess plus a random null-space component, projected onto the
null space of K_eq (in the reduced unknowns, so wall forces stay normal): they balance
to machine precision and lie strictly inside the friction cones.
"""

from __future__ import annotations

import numpy as np
import scipy.sparse as sp

from harness.data.conventions import WALL
from harness.data.dataset import Dataset
from harness.inference.problem import local_basis
from harness.mechanics.operators import build_operators, stresses_from_forces

WALL_NAMES = ("x-", "x+", "y-", "y+", "z-", "z+")
WALL_NORMALS = np.array(  # into the packing
    [[1, 0, 0], [-1, 0, 0], [0, 1, 0], [0, -1, 0], [0, 0, 1], [0, 0, -1]], dtype=float
)


def _null_projector(K: sp.spmatrix, v: np.ndarray) -> np.ndarray:
    """v minus its min-norm correction so that K v = 0 (exact to ~1e-14 relative).

    Factorises the quasi-definite [[I, K^T], [K, -delta I]] (AMD-ordered LDL^T from
    qdldl); the tiny delta only handles rank deficiency (particles whose contact points
    are collinear with the centre) and is removed by iterative refinement.
    """
    import qdldl

    K = sp.csc_matrix(K)
    m, n = K.shape
    delta = 1e-10 * float(abs(K).max()) ** 2
    kkt = sp.bmat([[sp.identity(n), K.T], [K, -delta * sp.identity(m)]], format="csc")
    lu = qdldl.Solver(kkt)
    out = v.copy()
    for _ in range(8):
        res = K @ out
        sol = lu.solve(np.concatenate([np.zeros(n), res]))
        out = out - sol[:n]
    return out


def lattice_packing(
    n_side: int | tuple[int, int, int] = 5,
    *,
    seed: int = 0,
    radius_m: float = 5e-4,
    jitter: float = 0.08,
    mu: float = 0.4,
    mu_wall: float = 0.0,
    youngs_modulus_pa: float = 1e9,
    mean_force_n: float = 1.0,
    randomness: float = 0.3,
    balanced: bool = True,
) -> Dataset:
    """A jittered cubic packing of n_side**3 spheres with exact stresses (b = K_st f_GT).

    Neighbours on the lattice touch (contact point on the line of centres, split by
    radius); spacing is 2 * radius_m. ``balanced=False`` skips the null-space
    projection (forces admissible but not in equilibrium: for speed benchmarks only).
    """
    rng = np.random.default_rng(seed)
    dims = (n_side,) * 3 if np.isscalar(n_side) else tuple(n_side)
    spacing = 2.0 * radius_m
    idx = np.stack(np.meshgrid(*[np.arange(d) for d in dims], indexing="ij"), -1).reshape(-1, 3)
    n_p = len(idx)
    centre = (idx + 0.5) * spacing + rng.normal(scale=jitter * radius_m, size=(n_p, 3))
    radius = radius_m * (1.0 + rng.uniform(-0.05, 0.05, n_p))
    lin = np.ravel_multi_index(idx.T, dims)

    # pair contacts: +1 neighbour along each axis
    ps, qs = [], []
    for axis in range(3):
        has = idx[:, axis] < dims[axis] - 1
        nb = idx[has].copy()
        nb[:, axis] += 1
        ps.append(lin[has])
        qs.append(np.ravel_multi_index(nb.T, dims))
    p = np.concatenate(ps)
    q = np.concatenate(qs)
    d = centre[p] - centre[q]
    n_pair = d / np.linalg.norm(d, axis=1, keepdims=True)
    x_pair = centre[q] + (radius[q] / (radius[p] + radius[q]))[:, None] * (centre[p] - centre[q])

    # wall contacts
    wp, ww = [], []
    for w in range(6):
        axis, upper = divmod(w, 2)
        on = idx[:, axis] == (dims[axis] - 1 if upper else 0)
        wp.append(np.flatnonzero(on))
        ww.append(np.full(on.sum(), w))
    wp = np.concatenate(wp)
    ww = np.concatenate(ww)
    n_wall = WALL_NORMALS[ww]
    x_wall = centre[wp] - radius[wp, None] * n_wall

    contact_p = np.concatenate([p, wp])
    contact_q = np.concatenate([q, np.full(len(wp), WALL)])
    contact_wall = np.concatenate([np.full(len(p), WALL), ww])
    normal = np.concatenate([n_pair, n_wall])
    point = np.concatenate([x_pair, x_wall])
    friction = np.concatenate([np.full(len(p), mu), np.full(len(wp), mu_wall)])
    box = np.array(dims) * spacing
    wall_point = np.array([[0, 0, 0], box, [0, 0, 0], box, [0, 0, 0], box], dtype=float)

    ds = Dataset(
        particle_id=np.arange(n_p) + 1,
        centre_m=centre,
        radius_m=radius,
        volume_m3=4.0 / 3.0 * np.pi * radius**3,
        stress_pa=np.zeros((n_p, 6)),
        contact_p=contact_p,
        contact_q=contact_q,
        contact_wall=contact_wall,
        contact_point_m=point,
        contact_normal=normal,
        contact_friction=friction,
        force_n=None,
        wall_name=WALL_NAMES,
        wall_normal=WALL_NORMALS.copy(),
        wall_point_m=wall_point,
        meta={"materials": {"youngs_modulus_pa": youngs_modulus_pa}, "source": "synthetic"},
    )

    frictional = friction > 0
    T, _ = local_basis(normal, frictional)
    n_c = len(contact_p)
    k = np.where(frictional, 3, 1)
    first = np.concatenate([[0], np.cumsum(k)[:-1]])
    u0 = np.zeros(T.shape[1])
    u0[first] = mean_force_n
    if balanced:
        K = build_operators(ds).K_eq @ T
        u_base = _null_projector(K, u0)
        # random balanced perturbation, shrunk until every force is well inside its cone
        z = _null_projector(K, rng.normal(size=T.shape[1]))
        z *= mean_force_n / np.abs(z).max()
    else:
        u_base = u0
        z = rng.normal(size=T.shape[1]) * mean_force_n * 0.3
        z[first] = np.abs(z[first])
    alpha = randomness
    for _ in range(30):
        f = (T @ (u_base + alpha * z)).reshape(n_c, 3)
        fn = np.einsum("ij,ij->i", f, normal)
        ft = np.linalg.norm(f - fn[:, None] * normal, axis=1)
        if fn.min() > 0.05 * mean_force_n and np.all(ft[frictional] < 0.8 * mu * fn[frictional]):
            break
        alpha *= 0.7
    else:
        raise RuntimeError("synthetic forces left the friction cone; lower the jitter")
    return ds.replace(force_n=f, stress_pa=stresses_from_forces(ds, f))
