"""Perturbations: each a seeded Dataset -> Dataset transformation; composition is ordered."""

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings, strategies as st

from harness.dem.assemble import assemble_stage
from harness.dem.config import DemConfig
from harness.errors import UserError
from harness.data.perturbations import (add_stress_noise, add_virtual_contacts, apply_chain, change_length_unit,
                                   drop_contacts, drop_stresses, shift_origin, stress_noise_sd)

from .datafiles import SMALL_CONFIG, SMALL_STAGE, SMALL_WALL_POSITIONS


@pytest.fixture(scope="module")
def ds():
    return assemble_stage(SMALL_STAGE, DemConfig(**SMALL_CONFIG), SMALL_WALL_POSITIONS,
                          {"materials": {"youngs_modulus_pa": 1e9, "friction_pp": 0.4}})


def test_stress_noise_level(ds):
    big = ds.replace(stress_pa=np.zeros((20000, 6)), particle_id=np.arange(20000))
    noise = add_stress_noise(big, 2.0, np.random.default_rng(0)).stress_pa
    np.testing.assert_allclose(noise.std(axis=0), [2e5] * 3 + [1e5] * 3, rtol=0.03)
    np.testing.assert_allclose(stress_noise_sd(ds), [1e5] * 3 + [5e4] * 3)


def test_same_seed_same_draws_and_input_untouched(ds):
    before = ds.stress_pa.copy()
    chain = [("stress_noise", {"scale": 1.0}), ("missing_stresses", {"n_p": 0.25}), ("missing_contacts", {"n_c": 0.1})]
    a, b = apply_chain(ds, chain, seed=3, replicate=1), apply_chain(ds, chain, seed=3, replicate=1)
    np.testing.assert_array_equal(a.stress_pa, b.stress_pa)
    assert a.n_contacts == b.n_contacts == ds.n_contacts - round(0.1 * ds.n_contacts)
    c = apply_chain(ds, chain, seed=3, replicate=2)
    assert not np.array_equal(np.nan_to_num(a.stress_pa), np.nan_to_num(c.stress_pa))
    np.testing.assert_array_equal(ds.stress_pa, before)


def test_missing_stresses_count(ds):
    out = drop_stresses(ds, 0.25, np.random.default_rng(1))
    assert np.isnan(out.stress_pa).any(axis=1).sum() == 20


def test_missing_contacts_keep_their_forces(ds):
    out = drop_contacts(ds, 0.5, np.random.default_rng(1))
    # the kept rows are rows of the original, with their own ground-truth force
    kept = {tuple(r) for r in np.round(ds.force_n, 15)}
    assert all(tuple(r) in kept for r in np.round(out.force_n, 15))


def test_virtual_contacts_geometry(ds):
    out = add_virtual_contacts(ds, 5.0)
    v = out.virtual_mask
    assert v.sum() > 0 and not v[: ds.n_contacts].any()
    p, q = out.contact_p[v], out.contact_q[v]
    d = np.linalg.norm(out.centre_m[p] - out.centre_m[q], axis=1)
    sum_r = out.radius_m[p] + out.radius_m[q]
    assert np.all((d - sum_r) / sum_r < 0.05) and np.all(d > sum_r)
    # the point is midway across the gap on the line of centres
    surface_p = out.centre_m[p] - out.contact_normal[v] * out.radius_m[p, None]
    surface_q = out.centre_m[q] + out.contact_normal[v] * out.radius_m[q, None]
    np.testing.assert_allclose(out.contact_point_m[v], (surface_p + surface_q) / 2, atol=1e-15)
    np.testing.assert_array_equal(out.force_n[v], 0.0)
    # more tolerance, more virtual contacts
    assert add_virtual_contacts(ds, 20.0).virtual_mask.sum() > v.sum()


@settings(max_examples=20, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(unit=st.sampled_from([1e-6, 1e-3, 1e2]), shift=st.lists(st.floats(-1e4, 1e4), min_size=3, max_size=3))
def test_unit_and_origin_keep_the_balance_laws(ds, unit, shift):
    """V sigma in N x unit keeps its value; lever arms x - c are unchanged by a shift."""
    out = shift_origin(change_length_unit(ds, unit), shift)
    np.testing.assert_allclose(out.volume_m3[:, None] * out.stress_pa, ds.volume_m3[:, None] * ds.stress_pa / unit,
                               rtol=1e-12)
    r_new = out.contact_point_m - out.centre_m[out.contact_p]
    r_old = (ds.contact_point_m - ds.centre_m[ds.contact_p]) / unit
    # a shift costs the positions' digits: the bound is rounding at the shifted magnitude
    scale = np.abs(out.contact_point_m).max()
    np.testing.assert_allclose(r_new, r_old, rtol=1e-9, atol=8 * np.finfo(float).eps * scale)


def test_bad_parameters_are_clear(ds):
    with pytest.raises(UserError, match="unknown perturbation 'noise'"):
        apply_chain(ds, [("noise", {})], seed=0)
    with pytest.raises(UserError, match=r"'missing_stresses': n_p = 1.5 is outside \[0, 1\]"):
        apply_chain(ds, [("missing_stresses", {"n_p": 1.5})], seed=0)
    with pytest.raises(UserError, match="'stress_noise': unknown parameter.s. sigma; missing scale; its parameters: scale"):
        apply_chain(ds, [("stress_noise", {"sigma": 1})], seed=0)
