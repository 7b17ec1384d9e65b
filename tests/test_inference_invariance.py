"""Unit change (m -> um) and origin shift (-1 km): method 3 is invariant, 1 and 2 are not.

Converting every length: positions x 1e6, volumes x 1e18, stresses x 1e-12 (so V sigma
is in N um), forces unchanged.
"""

from __future__ import annotations

import numpy as np
import pytest

from harness.data.dataset import Dataset
from harness.inference import InferenceSettings, infer
from harness.data.perturbations import add_stress_noise

from .synthetic import lattice_packing


def to_micrometres(ds: Dataset) -> Dataset:
    k = 1e6
    return ds.replace(centre_m=ds.centre_m * k, radius_m=ds.radius_m * k,
                      volume_m3=ds.volume_m3 * k**3, stress_pa=ds.stress_pa / k**2,
                      contact_point_m=ds.contact_point_m * k, wall_point_m=ds.wall_point_m * k)


def shift_origin(ds: Dataset, shift_m=(-1000.0, -1000.0, -1000.0)) -> Dataset:
    s = np.asarray(shift_m)
    return ds.replace(centre_m=ds.centre_m + s, contact_point_m=ds.contact_point_m + s,
                      wall_point_m=ds.wall_point_m + s)


@pytest.fixture(scope="module")
def exact():
    return lattice_packing(5, seed=4, mean_force_n=0.1)


@pytest.fixture(scope="module")
def noisy(exact):
    return add_stress_noise(exact, 1.0, np.random.default_rng(7))


def rel(a, b):
    return np.linalg.norm(a - b) / np.linalg.norm(b)


@pytest.mark.parametrize("transform", [to_micrometres, shift_origin])
def test_method3_is_invariant(exact, noisy, transform):
    base = infer(noisy)
    moved = infer(transform(noisy), truth=noisy)
    assert rel(moved.forces_n, base.forces_n) < 1e-4
    for key in ("f_e", "theta_e"):
        a = getattr(base.force_errors["all"], key)
        b = getattr(moved.force_errors["all"], key)
        assert abs(a - b) <= 1e-4 * max(abs(a), 1e-12)
    ex = infer(transform(exact), truth=exact)
    assert rel(ex.forces_n, exact.force_n) < 1e-6


@pytest.mark.parametrize("transform", [to_micrometres, shift_origin])
def test_method1_is_invariant(noisy, transform):
    """Method 1 is invariant in exact arithmetic (K_eq f = 0 makes origin lever arms
    equivalent), and build_problem writes it in that origin-free form: the -1 km shift
    that stopped the origin form with a numerical error (relative force change 0.22)
    now changes the forces by 2e-5 (measured), at the tolerance of the solve."""
    settings = InferenceSettings(method=1)
    base = infer(noisy, settings)
    moved = infer(transform(noisy), settings, truth=noisy)
    assert rel(moved.forces_n, base.forces_n) < 1e-4
    assert abs(moved.force_errors["all"].f_e - base.force_errors["all"].f_e) < 1e-5


# What method 2 loses, measured on this packing (noisy stresses): the relative change of
# the forces after the transformation: it re-weights its force rows (kappa = 1) when the
# unit changes, and the -1 km shift weights force balance 1e6 times the moments.
# Measured (5^3 packing, seed 7): m->um 0.37, shift 0.29, against < 1e-6 for method 3.
@pytest.mark.parametrize("method,transform,min_change", [
    (2, to_micrometres, 1e-2),
    (2, shift_origin, 1e-2),
])
def test_methods_1_and_2_are_not_invariant(noisy, method, transform, min_change):
    settings = InferenceSettings(method=method)
    base = infer(noisy, settings, require_optimal=False)
    moved = infer(transform(noisy), settings, truth=noisy, require_optimal=False)
    change = rel(moved.forces_n, base.forces_n)
    print(f"method {method}, {transform.__name__}: relative force change {change:.3g}, "
          f"f_e {base.force_errors['all'].f_e:.4g} -> {moved.force_errors['all'].f_e:.4g}, "
          f"status {moved.solution.status}")
    assert change > min_change
