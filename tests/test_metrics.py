"""Spec section 7 error measures on hand-made cases."""

from __future__ import annotations

import numpy as np
import pytest

from harness.inference.metrics import (angle_errors_deg, force_errors, force_errors_by_class,
                             magnitude_errors, normalised_errors, spurious_forces, stress_errors)

N = np.array([[0, 0, 1.0], [1, 0, 0], [0, 1, 0], [0, 0, 1]])
TRUE = np.array([[0, 0, 2.0], [1, 0, 0], [0, 1, 0], [0, 0, 1.0]])  # mean |f| = 1.25


def test_magnitude_errors_are_differences_of_magnitudes():
    f = np.array([[0, 2.0, 0], [2, 0, 0], [0, 1, 0], [0, 0, 0.5]])
    np.testing.assert_allclose(magnitude_errors(f, TRUE), [0, 1, 0, -0.5])
    e = force_errors(f, TRUE, N)
    assert e.f_e == pytest.approx((0 + 1 + 0 + 0.5) / 4 / 1.25)
    assert e.f_se == pytest.approx((1 - 0.5) / 4 / 1.25)
    # normal parts: n.f - n.f_GT = [-2, 1, 0, -0.5]
    assert e.f_n_e == pytest.approx(3.5 / 4 / 1.25)
    assert e.f_n_se == pytest.approx(-1.5 / 4 / 1.25)
    assert e.theta_e == pytest.approx(90 / 4)
    np.testing.assert_allclose(normalised_errors(f, TRUE), [0, 0.8, 0, 0.4])


def test_angles_and_zero_forces():
    g = np.array([[1.0, 0, 0]] * 5 + [[0, 0, 0]] * 2)
    f = np.array([[1, 0, 0], [0, 3, 0], [-1, 0, 0], [1, 1, 0], [0, 0, 0], [0, 0, 0], [1, 0, 0.0]])
    np.testing.assert_allclose(angle_errors_deg(f, g), [0, 90, 180, 45, 90, 0, 90], atol=1e-6)
    # nearly parallel vectors: the cosine is clipped, no NaN
    assert np.isfinite(angle_errors_deg([[1, 1e-9, 0]], [[1 + 1e-16, 0, 0]])).all()


def test_barely_touching_contacts_have_no_orientation_error():
    # a true force of 1e-14 <|f_GT|> (a barely touching pair) inferred at the solver's
    # tolerance in another direction: left out of theta_e, but counted in f_e
    g = np.array([[0, 0, 1.0], [0, 0, 1.0], [1e-14, 0, 0]])
    f = np.array([[0, 0, 1.0], [0, 1.0, 1.0], [0, 1e-9, 0]])
    e = force_errors(f, g, g / np.linalg.norm(g, axis=1)[:, None])
    assert e.theta_e == pytest.approx(45 / 2)
    assert e.n_contacts == 3 and e.f_e == pytest.approx((2**0.5 - 1 + 1e-9 - 1e-14) / 3 / ((2 + 1e-14) / 3))


def test_mask_and_classes():
    f = TRUE * 1.1
    mask = np.array([True, True, True, False])
    e = force_errors(f, TRUE, N, mask)
    assert e.n_contacts == 3 and e.f_e == pytest.approx(0.1)
    classes = force_errors_by_class(f, TRUE, N)
    assert classes["all"].n_contacts == 4
    assert classes["above_mean"].n_contacts == 1  # only |f| = 2 > 1.25
    assert classes["above_2mean"].n_contacts == 0 and np.isnan(classes["above_2mean"].f_e)


def test_stress_errors_per_component():
    t = np.array([[1.0, 2, 3, 0, 1, 1], [1, 2, 3, 0, -1, 1]])
    s = t.copy()
    s[0, 0] = 2.0
    err = stress_errors(s, t)
    assert err["11"] == pytest.approx(0.5) and err["22"] == 0
    assert np.isnan(err["23"])  # true component identically zero
    assert stress_errors(s, t, np.array([False, True]))["11"] == 0
    assert list(err) == ["11", "22", "33", "23", "13", "12"]


def test_spurious_forces():
    f = np.array([[0, 0, 1.0], [0, 0, 3.0], [0, 0, 0]])
    out = spurious_forces(f, np.array([False, True, True]), 2.0)
    assert out == {"n_virtual": 2, "mean_norm": 0.75, "max_norm": 1.5}


def test_zeroed_contacts_leave_theta_e_and_are_counted():
    # contact 2 is inferred at the cone apex (1e-7 <|f_GT|>): its direction is the solver's
    # last iterate, so two solves that differ only there must give the same theta_e
    g = np.array([[0, 0, 1.0], [0, 0, 1.0], [0, 0, 1.0], [0, 0, 1.0]])
    base = np.array([[0, 0, 1.0], [0, 1.0, 1.0], [0, 0, 1e-7], [0, 0, 1.0]])
    other = base.copy()
    other[2] = [1e-7, 0, 0]  # same magnitude, another direction
    a, b = force_errors(base, g, g), force_errors(other, g, g)
    assert a.theta_e == b.theta_e == pytest.approx(45 / 3)
    assert a.zeroed_fraction == pytest.approx(1 / 4)
    assert a.f_e == pytest.approx((2**0.5 - 1 + 1 - 1e-7) / 4)  # f_e keeps the zeroed contact
    # a contact without a true force is not "zeroed", whatever was inferred
    c = force_errors(np.array([[0, 0, 1.0], [0, 0, 0]]), np.array([[0, 0, 1.0], [0, 0, 1e-12]]), g[:2])
    assert c.zeroed_fraction == 0 and c.theta_e == 0


def test_directed_angle_errors_are_nan_without_direction():
    from harness.inference.metrics import directed_angle_errors_deg

    g = np.array([[0, 0, 1.0], [0, 0, 1.0], [1e-12, 0, 0]])
    f = np.array([[0, 1.0, 0], [0, 0, 1e-9], [0, 0, 1.0]])
    out = directed_angle_errors_deg(f, g)
    assert out[0] == pytest.approx(90) and np.isnan(out[1]) and np.isnan(out[2])
