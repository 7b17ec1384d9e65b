"""Algebra of a product of second-order cones, compiled by numba (at the first call, not
at import: importing numba and loading the cached kernels takes ~0.7 s, which
harness.inference.solvers.cones spends only on problems large enough to gain from it).

A vector of the product is flat; cone k is ``x[starts[k]:starts[k + 1]]``, of any size
d >= 1: {x : x0 >= |x[1:]|}. A cone of size 1 is the half-line x0 >= 0, so the
nonnegative unknowns need no case of their own. The Jordan product of a cone is
u o v = (u . v, u0 v[1:] + v0 u[1:]), its identity e = (1, 0, ..., 0), J = diag(1, -1, ...).

One loop over the cones replaces the dozens of NumPy calls per operation that the
interior point made before (on the 591-sphere problem ~2,000 calls per iteration,
each a few microseconds, half of the solve's time: measured in
results/inference_scaling/README.md).
"""

from __future__ import annotations

import functools
import math

import numpy as np


class _jit:
    """A kernel compiled by numba at its first call (cached on disk, cache=True); the
    Python function stays its ``__wrapped__`` (the code hash of the solvers reads it).
    A kernel calls no other kernel: numba would meet this wrapper, not a compiled one."""

    def __init__(self, func):
        functools.update_wrapper(self, func)
        self._compiled = None

    def __call__(self, *args):
        if self._compiled is None:
            from numba import njit

            self._compiled = njit(cache=True, error_model="numpy", nogil=True)(self.__wrapped__)
        return self._compiled(*args)


@_jit
def identity(starts: np.ndarray, size: int) -> np.ndarray:
    """e: 1 at the first entry of every cone, 0 elsewhere."""
    e = np.zeros(size)
    for k in range(len(starts) - 1):
        e[starts[k]] = 1.0
    return e


@_jit
def prod(starts: np.ndarray, u: np.ndarray, v: np.ndarray) -> np.ndarray:
    """u o v, cone by cone."""
    out = np.empty_like(u)
    for k in range(len(starts) - 1):
        a, b = starts[k], starts[k + 1]
        u0, v0 = u[a], v[a]
        dot = u0 * v0
        for i in range(a + 1, b):
            dot += u[i] * v[i]
            out[i] = u0 * v[i] + v0 * u[i]
        out[a] = dot
    return out


@_jit
def div(starts: np.ndarray, lam: np.ndarray, rhs: np.ndarray) -> np.ndarray:
    """x with lam o x = rhs (lam inside the cones)."""
    out = np.empty_like(rhs)
    for k in range(len(starts) - 1):
        a, b = starts[k], starts[k + 1]
        l0 = lam[a]
        n2, dot = 0.0, 0.0
        for i in range(a + 1, b):
            n2 += lam[i] * lam[i]
            dot += lam[i] * rhs[i]
        x0 = (l0 * rhs[a] - dot) / ((l0 - math.sqrt(n2)) * (l0 + math.sqrt(n2)))
        out[a] = x0
        for i in range(a + 1, b):
            out[i] = (rhs[i] - x0 * lam[i]) / l0
    return out


@_jit
def max_step(starts: np.ndarray, x: np.ndarray, d: np.ndarray) -> float:
    """Largest alpha with x + alpha d in the cones (x inside); inf if every cone allows
    any step, 0.0 if a cone that limits it gives no positive finite root."""
    alpha, hit = np.inf, False
    for k in range(len(starts) - 1):
        a, b = starts[k], starts[k + 1]
        x0, d0 = x[a], d[a]
        if b - a == 1:  # half-line: the root itself, not through the quadratic's rounding
            if d0 < 0.0:
                hit = True
                r = -x0 / d0
                if r > 0.0 and r < alpha:
                    alpha = r
            continue
        dd, xd, xx = 0.0, 0.0, 0.0
        for i in range(a + 1, b):
            dd += d[i] * d[i]
            xd += x[i] * d[i]
            xx += x[i] * x[i]
        qa = d0 * d0 - dd
        if not (qa < 0.0 or d0 < 0.0):
            continue
        qb = x0 * d0 - xd
        qc = (x0 - math.sqrt(xx)) * (x0 + math.sqrt(xx))
        den = -qb + math.sqrt(max(qb * qb - qa * qc, 0.0))
        if not den > 0.0 and qc > 0.0:
            # no root ahead: d runs along the cone's boundary (qa is 0 but for rounding,
            # found by the property test: x = (2, 1), d = (9 - 1 ulp, -9)); only the apex can stop it
            if d0 >= 0.0:
                continue
            r = -x0 / d0
        else:
            r = qc / den
        hit = True
        if r > 0.0 and r < alpha:
            alpha = r
    if hit and alpha == np.inf:
        return 0.0
    return alpha


@_jit
def min_eig(starts: np.ndarray, x: np.ndarray) -> np.ndarray:
    """Smallest eigenvalue x0 - |x[1:]| of each cone's part of x."""
    out = np.empty(len(starts) - 1)
    for k in range(len(starts) - 1):
        a, b = starts[k], starts[k + 1]
        n2 = 0.0
        for i in range(a + 1, b):
            n2 += x[i] * x[i]
        out[k] = x[a] - math.sqrt(n2)
    return out


@_jit
def lift(starts: np.ndarray, x: np.ndarray, floor: float) -> None:
    """Shift each cone's part of x along its axis until its smallest eigenvalue is at
    least ``floor`` (in place)."""
    for k in range(len(starts) - 1):
        a, b = starts[k], starts[k + 1]
        n2 = 0.0
        for i in range(a + 1, b):
            n2 += x[i] * x[i]
        eig = x[a] - math.sqrt(n2)  # min_eig's
        if eig < floor:
            x[a] += floor - eig


@_jit
def nt_scaling(starts: np.ndarray, s: np.ndarray, y: np.ndarray):
    """Nesterov-Todd scaling W = eta (2 v v' - J) per cone, W y = W^-1 s (s, y inside):
    (eta per cone, v with v' J v = 1 per cone). NaN where a point is outside its cone."""
    eta = np.empty(len(starts) - 1)
    v = np.empty_like(s)
    for k in range(len(starts) - 1):
        a, b = starts[k], starts[k + 1]
        ns, ny, sy = 0.0, 0.0, 0.0
        for i in range(a + 1, b):
            ns += s[i] * s[i]
            ny += y[i] * y[i]
            sy += s[i] * y[i]
        rs = math.sqrt((s[a] - math.sqrt(ns)) * (s[a] + math.sqrt(ns)))  # sqrt det s
        ry = math.sqrt((y[a] - math.sqrt(ny)) * (y[a] + math.sqrt(ny)))
        eta[k] = math.sqrt(rs / ry)
        # normalised sb = s / rs, yb = y / ry; w = (sb + J yb) / (2 gamma) with
        # gamma^2 = (1 + sb . yb) / 2, so w' J w = 1 and (2 w w' - J) yb = sb
        gamma = math.sqrt(0.5 * (1.0 + (s[a] * y[a] + sy) / (rs * ry)))
        w0 = (s[a] / rs + y[a] / ry) / (2.0 * gamma)
        c = 1.0 / math.sqrt(2.0 * (w0 + 1.0))  # v = w^(1/2) in the Jordan algebra
        v[a] = (w0 + 1.0) * c
        for i in range(a + 1, b):
            v[i] = (s[i] / rs - y[i] / ry) / (2.0 * gamma) * c
    return eta, v


@_jit
def scale(starts: np.ndarray, eta: np.ndarray, v: np.ndarray, x: np.ndarray, power: int) -> np.ndarray:
    """W^power x for power 1, -1, 2 or -2, cone by cone, with W = eta (2 v v' - J):
    W x = eta (2 v (v . x) - J x), W^-1 x = (2 u (u . x) - J x) / eta with u = J v,
    W^2 x = eta^2 (x + 4 |v|^2 v (v . x) - 2 v (u . x) - 2 u (v . x)), and W^-2 the same
    with u and v exchanged and 1 / eta^2. (Applying the 3 x 3 matrices to the friction
    cones instead lost the accuracy of the last iterations: measured.)"""
    out = np.empty_like(x)
    for k in range(len(starts) - 1):
        a, b = starts[k], starts[k + 1]
        # p = v for W and W^2, u = J v for their inverses; q the other
        sign = 1.0 if power > 0 else -1.0
        px, qx, pp = v[a] * x[a], v[a] * x[a], v[a] * v[a]
        for i in range(a + 1, b):
            px += sign * v[i] * x[i]
            qx -= sign * v[i] * x[i]
            pp += v[i] * v[i]
        f = eta[k] if power > 0 else 1.0 / eta[k]
        if power == 1 or power == -1:
            out[a] = f * (2.0 * px * v[a] - x[a])
            for i in range(a + 1, b):
                out[i] = f * (2.0 * px * sign * v[i] + x[i])
        else:
            f = f * f
            g = 4.0 * pp * px - 2.0 * qx
            out[a] = f * (x[a] + g * v[a] - 2.0 * px * v[a])
            for i in range(a + 1, b):
                out[i] = f * (x[i] + g * sign * v[i] + 2.0 * px * sign * v[i])
    return out


@_jit
def inverse_square_upper3(eta: np.ndarray, v: np.ndarray, d: np.ndarray) -> np.ndarray:
    """Upper triangles (entries 00, 01, 02, 11, 12, 22 per cone) of D W^-2 D for cones of
    size 3, W^-2 = (I + 4 |u|^2 u u' - 2 u v' - 2 v u') / eta^2 with u = J v: ``eta`` one
    per cone, ``v`` and the diagonal ``d`` of D three per cone."""
    nc = len(eta)
    out = np.empty(6 * nc)
    u = np.empty(3)
    for k in range(nc):
        b = 3 * k
        vv = v[b] * v[b] + v[b + 1] * v[b + 1] + v[b + 2] * v[b + 2]
        u[0], u[1], u[2] = v[b], -v[b + 1], -v[b + 2]
        f = 1.0 / (eta[k] * eta[k])
        m = 0
        for i in range(3):
            for j in range(i, 3):
                w = 4.0 * vv * u[i] * u[j] - 2.0 * (u[i] * v[b + j] + v[b + i] * u[j])
                if i == j:
                    w += 1.0
                out[6 * k + m] = f * w * d[b + i] * d[b + j]
                m += 1
    return out


def compile_all() -> None:
    """Compile every kernel for the argument types the interior point passes (int64 cone
    starts, float64 vectors) into numba's on-disk cache, as scripts/setup.sh does once per
    checkout: a process that switches to the compiled kernels then loads them (~0.7 s)
    instead of compiling them (several seconds)."""
    starts = np.array([0, 3, 4], dtype=np.int64)
    s, d = np.array([2.0, 0.5, 0.5, 1.0]), np.array([1.0, -0.5, 0.25, -1.0])
    eta, v = nt_scaling(starts, s, s)
    identity(starts, 4)
    prod(starts, s, d)
    div(starts, s, d)
    max_step(starts, s, d)
    min_eig(starts, s)
    lift(starts, d.copy(), 1.0)
    for power in (1, -1, 2, -2):
        scale(starts, eta, v, d, power)
    inverse_square_upper3(eta[:1], v[:3], d[:3])
