"""Unit mistakes named as such: a radius column in another length unit than the positions
or the volumes (radii in micrometres with positions in millimetres reads as "every
contact point is one radius from the surface", which is true but says nothing)."""

from __future__ import annotations

import math

import numpy as np

from .units import LENGTH_UNITS

#: a given volume and the sphere volume of the given radius may differ by this factor
#: (a grain that is not a sphere) before a particle is reported
VOLUME_FACTOR = 2.0
#: share of the contacts that must fail the contact-point check before it is read as a unit mistake
MOST = 0.9


def _unit_named(metres: float) -> str | None:
    """The name of the length unit of ``metres`` per unit (within 10 %), if there is one."""
    for name, value in LENGTH_UNITS.items():
        if abs(math.log10(metres / value)) < 0.04:
            return name
    return None


def _length_factor_text(factor: float, unit: str, unit_m: float, against: str) -> str | None:
    """When ``factor`` (true radius / read radius, judged from ``against``: "positions" or
    "volumes") is a power of ten >= 10 away from 1, the sentence naming the likely unit of
    the radii; else None."""
    if not np.isfinite(factor) or factor <= 0:
        return None
    power = round(math.log10(factor))
    if power == 0 or abs(math.log10(factor) - power) > 0.15:
        return None
    likely = _unit_named(unit_m * 10.0**power)
    size = f"{10.0 ** abs(power):g} times too {'large' if power < 0 else 'small'}"
    guess = f"in {likely}" if likely else f"in a unit 1e{power} {unit}"
    theirs = f"{unit}^3" if against == "volumes" else unit
    return (f"the radii look {size} for the {against}: likely radii {guess} with {against} in {theirs} "
            f"([units] length = {unit!r} applies to x y z, radius and volume alike; convert the column)")


def radius_volume_mismatch(radius: np.ndarray, volume: np.ndarray, unit: str, unit_m: float
                           ) -> tuple[str | None, np.ndarray]:
    """(unit-mistake message or None, rows whose volume and sphere volume of the radius differ
    by more than VOLUME_FACTOR). Both arrays in the file's unit (length, length cubed)."""
    ratio = volume / (4.0 / 3.0 * np.pi * radius**3)
    off = (ratio > VOLUME_FACTOR) | (ratio < 1.0 / VOLUME_FACTOR)
    if off.mean() < MOST:
        return None, off
    factor = float(np.cbrt(np.median(ratio)))  # true radius / given radius, if the volumes are right
    text = _length_factor_text(factor, unit, unit_m, "volumes")
    if text is None:
        return None, off
    return (f"radius and volume disagree for {int(off.sum())} of {len(radius)} particles, the sphere of each "
            f"radius having about {1 / factor**3:.3g} times the given volume: {text}"), off


def contact_scale_mismatch(centre: np.ndarray, radius: np.ndarray, p: np.ndarray, q: np.ndarray,
                           is_wall: np.ndarray, far: np.ndarray, unit: str, unit_m: float) -> str | None:
    """A unit-mistake message when nearly every contact point is off the surfaces (``far``)
    because the radii and the positions disagree in scale: the centres of touching
    particles lie a power of ten apart from R_p + R_q. Lengths in metres."""
    pair = ~is_wall
    if far.mean() < MOST or not pair.any():
        return None
    d = np.linalg.norm(centre[p[pair]] - centre[q[pair]], axis=1)
    factor = float(np.median(d / (radius[p[pair]] + radius[q[pair]])))
    text = _length_factor_text(factor, unit, unit_m, "positions")
    if text is None:
        return None
    return (f"{int(far.sum())} of {len(far)} contact points are off the particles' surfaces and the centres of "
            f"touching particles lie {factor:.3g} (R_p + R_q) apart (median): {text}")
