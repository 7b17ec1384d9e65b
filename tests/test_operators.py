"""K_eq, K_st, b_st against a naive loop implementation, on random small packings."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from harness.data.conventions import VOIGT_INDEX, WALL
from harness.data.dataset import Dataset
from harness.mechanics.operators import build_operators, stresses_from_forces

from .synthetic import lattice_packing


def random_packing(seed: int, n_p: int, n_pair: int, n_wall: int) -> Dataset:
    """Arbitrary geometry (not a physical packing): the operators are pure algebra."""
    rng = np.random.default_rng(seed)
    centre = rng.uniform(-1e-2, 1e-2, (n_p, 3))
    radius = rng.uniform(2e-4, 8e-4, n_p)
    p = rng.integers(0, n_p, n_pair)
    q = (p + rng.integers(1, n_p, n_pair)) % n_p
    wp = rng.integers(0, n_p, n_wall)
    contact_p = np.concatenate([p, wp])
    contact_q = np.concatenate([q, np.full(n_wall, WALL)])
    n = rng.normal(size=(n_pair + n_wall, 3))
    n /= np.linalg.norm(n, axis=1, keepdims=True)
    point = centre[contact_p] + rng.normal(scale=5e-4, size=(n_pair + n_wall, 3))
    stress = rng.normal(size=(n_p, 6)) * 1e5
    return Dataset(
        particle_id=np.arange(n_p) * 7 + 3, centre_m=centre, radius_m=radius,
        volume_m3=4 / 3 * np.pi * radius**3, stress_pa=stress,
        contact_p=contact_p, contact_q=contact_q,
        contact_wall=np.concatenate([np.full(n_pair, WALL), np.zeros(n_wall, int)]),
        contact_point_m=point, contact_normal=n,
        contact_friction=np.full(n_pair + n_wall, 0.4), force_n=None,
        wall_name=("w",), wall_normal=np.array([[0, 0, 1.0]]), wall_point_m=np.zeros((1, 3)),
    )


def naive(ds: Dataset, f: np.ndarray, lever: str, kappa_m: np.ndarray):
    """Per-particle (K_eq f, K_st f) by explicit loops over contacts."""
    eq = np.zeros((ds.n_particles, 6))
    st_ = np.zeros((ds.n_particles, 6))
    for a in range(ds.n_contacts):
        for body, s in ((ds.contact_p[a], 1.0), (ds.contact_q[a], -1.0)):
            if body == WALL:
                continue
            r = ds.contact_point_m[a] - (ds.centre_m[body] if lever == "centre" else 0.0)
            fa = s * f[a]
            eq[body, :3] += kappa_m[body] * fa
            eq[body, 3:] += np.cross(r, fa)
            for k, (i, j) in enumerate(VOIGT_INDEX):
                st_[body, k] += (r[i] * fa[j] + r[j] * fa[i]) / (2.0 if i == j else 1.0)
    return eq.ravel(), st_


@settings(max_examples=40, deadline=None)
@given(seed=st.integers(0, 2**31), n_p=st.integers(1, 6), n_pair=st.integers(0, 10),
       n_wall=st.integers(0, 4), lever=st.sampled_from(["centre", "origin"]))
def test_operators_match_naive_loops(seed, n_p, n_pair, n_wall, lever):
    if n_p == 1:
        n_pair = 0
    ds = random_packing(seed, n_p, n_pair, n_wall)
    f = np.random.default_rng(seed + 1).normal(size=(ds.n_contacts, 3))
    ops = build_operators(ds, lever=lever, kappa="coordination" if lever == "centre" else "unit")
    eq, st_ = naive(ds, f, lever, ops.kappa_m)
    assert ops.K_eq.shape == (6 * n_p, 3 * ds.n_contacts)
    np.testing.assert_allclose(ops.K_eq @ f.ravel(), eq, rtol=1e-12, atol=1e-15)
    np.testing.assert_allclose(ops.K_st @ f.ravel(), st_.ravel(), rtol=1e-12, atol=1e-15)
    # right-hand side: V sigma with shear rows doubled
    b = (ds.volume_m3[:, None] * ds.stress_pa * np.array([1, 1, 1, 2, 2, 2])).ravel()
    np.testing.assert_allclose(ops.b_st, b, rtol=1e-14)
    # stresses_from_forces inverts the stress rows: V sigma = sym(sum r (x) f)
    if lever == "centre":
        stress = stresses_from_forces(ds, f)
        np.testing.assert_allclose(stress * ds.volume_m3[:, None] * [1, 1, 1, 2, 2, 2], st_,
                                   rtol=1e-10, atol=1e-12 * np.abs(st_).max(initial=1))


def test_balanced_forces_have_zero_equilibrium_rows():
    ds = lattice_packing(4, seed=3)
    ops = build_operators(ds)
    f = ds.force_n.ravel()
    assert np.linalg.norm(ops.K_eq @ f) < 1e-13 * np.linalg.norm(ops.K_st @ f) / ds.radius_m.mean()
    np.testing.assert_allclose(ops.K_st @ f, ops.b_st, rtol=1e-12, atol=1e-12 * np.abs(ops.b_st).max())


def test_uniform_stress_on_a_closed_particle():
    """Forces f = sigma . n dA over a sphere's surface give V_sphere... = V sigma exactly
    for a uniform traction field (Gauss): sum r (x) sigma n dA = V sigma."""
    rng = np.random.default_rng(0)
    sigma = rng.normal(size=(3, 3))
    sigma = sigma + sigma.T
    R = 1e-3
    # Lebedev-free quadrature: a fine Fibonacci sphere with equal areas
    k = 4000
    i = np.arange(k) + 0.5
    phi = np.arccos(1 - 2 * i / k)
    th = np.pi * (1 + 5**0.5) * i
    out = np.stack([np.cos(th) * np.sin(phi), np.sin(th) * np.sin(phi), np.cos(phi)], 1)
    area = 4 * np.pi * R**2 / k
    # f_a is the force on the particle; traction on outward normal = sigma . out
    f = (out @ sigma) * area
    ds = Dataset(
        particle_id=np.array([1]), centre_m=np.array([[0.3, -0.2, 5.0]]), radius_m=np.array([R]),
        volume_m3=np.array([4 / 3 * np.pi * R**3]), stress_pa=np.zeros((1, 6)),
        contact_p=np.zeros(k, int), contact_q=np.full(k, WALL), contact_wall=np.zeros(k, int),
        contact_point_m=np.array([[0.3, -0.2, 5.0]]) + R * out, contact_normal=-out,
        contact_friction=np.full(k, 0.4), force_n=f, wall_name=("w",),
        wall_normal=np.array([[0, 0, 1.0]]), wall_point_m=np.zeros((1, 3)),
    )
    from harness.data.conventions import tensor_to_voigt

    stress = stresses_from_forces(ds, f)[0]
    np.testing.assert_allclose(stress, tensor_to_voigt(sigma), rtol=0, atol=2e-3 * np.abs(sigma).max())
    ops = build_operators(ds)
    assert np.abs(ops.K_eq @ f.ravel()).max() < 1e-3 * np.abs(sigma).max() * R**2 * 10


def test_nan_stress_drops_that_particles_rows():
    ds = lattice_packing(3, seed=1)
    stress = ds.stress_pa.copy()
    stress[[2, 5], 1] = np.nan
    ops_full = build_operators(ds)
    ops = build_operators(ds.replace(stress_pa=stress))
    assert ops.K_st.shape == (6 * (ds.n_particles - 2), 3 * ds.n_contacts)
    assert ops.K_eq.shape == ops_full.K_eq.shape  # balance rows stay
    keep = np.setdiff1d(np.arange(ds.n_particles), [2, 5])
    np.testing.assert_array_equal(ops.stress_particles, keep)
    rows = (6 * keep[:, None] + np.arange(6)).ravel()
    np.testing.assert_allclose(ops.K_st.toarray(), ops_full.K_st.toarray()[rows])
    np.testing.assert_allclose(ops.b_st, ops_full.b_st[rows])


def test_walls_have_no_rows():
    ds = lattice_packing(3, seed=2)
    ops = build_operators(ds)
    assert ops.K_eq.shape[0] == 6 * ds.n_particles
    wall = np.flatnonzero(ds.is_wall_contact)
    # a wall contact's columns touch exactly its particle's rows
    cols = ops.K_eq[:, 3 * wall[0]: 3 * wall[0] + 3].tocoo()
    assert set(cols.row // 6) == {ds.contact_p[wall[0]]}


@pytest.mark.parametrize("bad", [dict(lever="x"), dict(kappa="x")])
def test_bad_options(bad):
    with pytest.raises(ValueError):
        build_operators(lattice_packing(2), **bad)
