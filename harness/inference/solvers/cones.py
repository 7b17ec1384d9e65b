"""Algebra of a product of second-order cones: the interior point's kernels.

A vector of the product is flat; cone k is ``x[starts[k]:starts[k + 1]]``, of any size
d >= 1: {x : x0 >= |x[1:]|}. A cone of size 1 is the half-line x0 >= 0. Each function
runs the same arithmetic, in the same order, in one of two implementations: NumPy
(harness.inference.solvers.cone_arrays) or numba-compiled loops
(harness.inference.solvers.cones_compiled), which are faster per call but cost ~0.7 s to
load in a process (importing numba, loading the cached kernels). A process uses NumPy
until the compiled kernels would have paid for themselves: at once for vectors of
:data:`COMPILED_FROM` entries or more, else once its NumPy kernels have handled
:data:`COMPILED_AFTER` entries in all (then for good). So one ``harness infer`` of a
shipped packing never loads numba, and a sweep worker solving many loads it once.
"""

from __future__ import annotations

import numpy as np

from . import cone_arrays as _arrays
from . import cones_compiled as _compiled

#: Measured on the 591-sphere packing and jittered lattices of 2,500 and 10,000 spheres
#: (tests/synthetic.py; s-space of ~20 entries per sphere; ~400-500 kernel calls a solve;
#: results/speed/README.md, "Start-up of harness infer"): the NumPy kernels take 14-19 ns
#: per entry and call more than the compiled ones (86 ms a 591-sphere solve, 0.33 s at
#: 2,500 spheres, 1.5 s at 10,000), against ~0.7 s to load the compiled ones once. So a
#: vector of this many entries (~5,000 spheres) goes compiled at once...
COMPILED_FROM = 100_000
#: ... and a process switches to the compiled kernels once its NumPy kernels have handled
#: this many entries (~0.7 s of their extra time; about ten 591-sphere solves)
COMPILED_AFTER = 40_000_000

_numpy_entries = 0  # handled so far by this process's NumPy kernels


def _in_numpy(entries: int) -> bool:
    """Whether a call on a vector of this many entries runs in NumPy (then counted)."""
    global _numpy_entries
    if entries >= COMPILED_FROM or _numpy_entries >= COMPILED_AFTER:
        return False
    _numpy_entries += entries
    return True


def identity(starts: np.ndarray, size: int) -> np.ndarray:
    """e: 1 at the first entry of every cone, 0 elsewhere."""
    if _in_numpy(size):
        return _arrays.identity(starts, size)
    return _compiled.identity(starts, size)


def prod(starts: np.ndarray, u: np.ndarray, v: np.ndarray) -> np.ndarray:
    """u o v, cone by cone."""
    if _in_numpy(len(u)):
        return _arrays.prod(starts, u, v)
    return _compiled.prod(starts, u, v)


def div(starts: np.ndarray, lam: np.ndarray, rhs: np.ndarray) -> np.ndarray:
    """x with lam o x = rhs (lam inside the cones)."""
    if _in_numpy(len(rhs)):
        return _arrays.div(starts, lam, rhs)
    return _compiled.div(starts, lam, rhs)


def max_step(starts: np.ndarray, x: np.ndarray, d: np.ndarray) -> float:
    """Largest alpha with x + alpha d in the cones (x inside); inf if every cone allows
    any step, 0.0 if a cone that limits it gives no positive finite root."""
    if _in_numpy(len(x)):
        return _arrays.max_step(starts, x, d)
    return _compiled.max_step(starts, x, d)


def min_eig(starts: np.ndarray, x: np.ndarray) -> np.ndarray:
    """Smallest eigenvalue x0 - |x[1:]| of each cone's part of x."""
    if _in_numpy(len(x)):
        return _arrays.min_eig(starts, x)
    return _compiled.min_eig(starts, x)


def lift(starts: np.ndarray, x: np.ndarray, floor: float) -> None:
    """Shift each cone's part of x along its axis until its smallest eigenvalue is at
    least ``floor`` (in place)."""
    if _in_numpy(len(x)):
        _arrays.lift(starts, x, floor)
    else:
        _compiled.lift(starts, x, floor)


def nt_scaling(starts: np.ndarray, s: np.ndarray, y: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Nesterov-Todd scaling W = eta (2 v v' - J) per cone, W y = W^-1 s (s, y inside):
    (eta per cone, v with v' J v = 1 per cone). NaN where a point is outside its cone."""
    if _in_numpy(len(s)):
        return _arrays.nt_scaling(starts, s, y)
    return _compiled.nt_scaling(starts, s, y)


def scale(starts: np.ndarray, eta: np.ndarray, v: np.ndarray, x: np.ndarray, power: int) -> np.ndarray:
    """W^power x for power 1, -1, 2 or -2, cone by cone, with W = eta (2 v v' - J)
    (the formulas: harness.inference.solvers.cones_compiled.scale)."""
    if _in_numpy(len(x)):
        return _arrays.scale(starts, eta, v, x, power)
    return _compiled.scale(starts, eta, v, x, power)


def inverse_square_upper3(eta: np.ndarray, v: np.ndarray, d: np.ndarray) -> np.ndarray:
    """Upper triangles (entries 00, 01, 02, 11, 12, 22 per cone) of D W^-2 D for cones of
    size 3, W^-2 = (I + 4 |u|^2 u u' - 2 u v' - 2 v u') / eta^2 with u = J v."""
    if _in_numpy(len(v)):
        return _arrays.inverse_square_upper3(eta, v, d)
    return _compiled.inverse_square_upper3(eta, v, d)
