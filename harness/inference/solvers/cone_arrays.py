"""The cone algebra of :mod:`harness.inference.solvers.cones` in NumPy, for problems too small
to pay numba's start-up (importing numba and loading its cached kernels took ~0.7 s of a
~2 s ``harness infer`` of the 591-sphere packing: results/speed/README.md).

The cones of one size d are handled together as a (d, n) array, component by component
(row j holds entry j of each of the n cones), so a kernel makes a few NumPy calls per cone
size instead of a loop over the cones. Every operation is the compiled kernel's, in its
order, so on cones of up to 17 entries (the friction cones, the half-lines) the results are
the same to the bit; the sums over a larger cone (the two of Eq. 12's residuals, one entry
per equation) are NumPy's pairwise sums, not the loops' running ones (an exact running sum
took 45 us a call on the 591-sphere problem's cones, the pairwise one 3 us), which agree to
rounding (tests/test_ipm.py compares the two implementations on random cones).
"""

from __future__ import annotations

import functools

import numpy as np

#: sums of at most this many terms are added one by one as in the compiled loops, longer ones
#: (the few large cones) pairwise
_ROWWISE = 16


class _Size:
    """The cones of one size ``d``: where their entries lie, and their numbers ``cones``."""

    def __init__(self, d: int, cones: np.ndarray, heads: np.ndarray):
        self.d, self.n = d, len(cones)
        self.cones = _span(cones, 1)
        self.entries = _span(heads, d)
        if not isinstance(self.entries, slice):
            self.entries = heads[None, :] + np.arange(d)[:, None]

    def take(self, x: np.ndarray) -> np.ndarray:
        """(d, n) entries of these cones in x: a contiguous copy when d <= n (row-wise
        arithmetic on long rows), else a view (the long axis is then the contiguous one)."""
        if not isinstance(self.entries, slice):
            return x[self.entries]
        by_cone = x[self.entries].reshape(self.n, self.d)
        return np.ascontiguousarray(by_cone.T) if self.d <= self.n else by_cone.T

    def put(self, out: np.ndarray, values: np.ndarray) -> None:
        """Write (d, n) ``values`` into these cones' entries of out."""
        if isinstance(self.entries, slice) and self.d <= self.n:
            for j in range(self.d):  # long strided rows: faster than one transposed copy
                out[self.entries.start + j:self.entries.stop:self.d] = values[j]
        elif isinstance(self.entries, slice):
            out[self.entries].reshape(self.n, self.d)[...] = values.T
        else:
            out[self.entries] = values


def _span(first: np.ndarray, step: int) -> slice | np.ndarray:
    """slice(first[0], ..., step) when ``first`` runs by ``step``, else ``first`` itself."""
    if len(first) and np.array_equal(first, first[0] + step * np.arange(len(first))):
        return slice(int(first[0]), int(first[0]) + step * len(first))
    return first


@functools.lru_cache(maxsize=8)
def _sizes_of(key: bytes) -> tuple[_Size, ...]:
    starts = np.frombuffer(key, dtype=np.int64)
    sizes = np.diff(starts)
    return tuple(_Size(int(d), np.flatnonzero(sizes == d), starts[:-1][sizes == d]) for d in np.unique(sizes))


def _sizes(starts: np.ndarray) -> tuple[_Size, ...]:
    """The cones of ``starts`` grouped by size (cached: the interior point passes one
    ``starts`` for a whole solve)."""
    return _sizes_of(np.ascontiguousarray(starts, dtype=np.int64).tobytes())


def _run_sum(first: np.ndarray, terms: np.ndarray, sign: float = 1.0) -> np.ndarray:
    """first + sign terms[0] + sign terms[1] + ... per cone (terms (k, n)): up to _ROWWISE
    terms added from the first to the last as the compiled loops do (``total = first;
    total += sign * term``), more pairwise."""
    add = np.add if sign > 0 else np.subtract  # x - y is x + (-y), to the bit
    if len(terms) > _ROWWISE:
        return add(first, np.add.reduce(terms, axis=0))
    if not len(terms):
        return first.copy()
    total = add(first, terms[0])
    for term in terms[1:]:
        add(total, term, out=total)
    return total


def _tail_sum(terms: np.ndarray) -> np.ndarray:
    """0.0 + terms[0] + terms[1] + ... per cone: a compiled loop's ``total = 0.0; total += term``."""
    return _run_sum(np.zeros(terms.shape[1]), terms)


def identity(starts: np.ndarray, size: int) -> np.ndarray:
    """e: 1 at the first entry of every cone, 0 elsewhere."""
    e = np.zeros(size)
    e[starts[:-1]] = 1.0
    return e


def prod(starts: np.ndarray, u: np.ndarray, v: np.ndarray) -> np.ndarray:
    """u o v, cone by cone."""
    out = np.empty_like(u)
    for g in _sizes(starts):
        U, V = g.take(u), g.take(v)
        P = U * V
        W = np.empty_like(U)
        W[0] = _run_sum(P[0], P[1:])
        W[1:] = U[0] * V[1:] + V[0] * U[1:]
        g.put(out, W)
    return out


def div(starts: np.ndarray, lam: np.ndarray, rhs: np.ndarray) -> np.ndarray:
    """x with lam o x = rhs (lam inside the cones)."""
    out = np.empty_like(rhs)
    with np.errstate(all="ignore"):
        for g in _sizes(starts):
            L, R = g.take(lam), g.take(rhs)
            l0 = L[0]
            n2, dot = _tail_sum(L[1:] * L[1:]), _tail_sum(L[1:] * R[1:])
            x0 = (l0 * R[0] - dot) / ((l0 - np.sqrt(n2)) * (l0 + np.sqrt(n2)))
            W = np.empty_like(R)
            W[0] = x0
            W[1:] = (R[1:] - x0 * L[1:]) / l0
            g.put(out, W)
    return out


def max_step(starts: np.ndarray, x: np.ndarray, d: np.ndarray) -> float:
    """Largest alpha with x + alpha d in the cones (x inside); inf if every cone allows
    any step, 0.0 if a cone that limits it gives no positive finite root."""
    alpha, hit = np.inf, False
    with np.errstate(all="ignore"):
        for g in _sizes(starts):
            X, D = g.take(x), g.take(d)
            x0, d0 = X[0], D[0]
            if g.d == 1:  # half-lines: the root itself, not through the quadratic's rounding
                limits = d0 < 0.0
                r = -x0[limits] / d0[limits]
            else:
                dd, xd, xx = _tail_sum(D[1:] * D[1:]), _tail_sum(X[1:] * D[1:]), _tail_sum(X[1:] * X[1:])
                qa = d0 * d0 - dd
                qb = x0 * d0 - xd
                qc = (x0 - np.sqrt(xx)) * (x0 + np.sqrt(xx))
                den = -qb + np.sqrt(np.maximum(qb * qb - qa * qc, 0.0))
                # no root ahead: d runs along the cone's boundary; only the apex can stop it
                apex = ~(den > 0.0) & (qc > 0.0)
                limits = ((qa < 0.0) | (d0 < 0.0)) & (~apex | (d0 < 0.0))
                r = np.where(apex, -x0 / d0, qc / den)[limits]
            hit = hit or bool(limits.any())
            r = r[(r > 0.0) & (r < alpha)]
            if len(r):
                alpha = float(r.min())
    if hit and alpha == np.inf:
        return 0.0
    return alpha


def min_eig(starts: np.ndarray, x: np.ndarray) -> np.ndarray:
    """Smallest eigenvalue x0 - |x[1:]| of each cone's part of x."""
    out = np.empty(len(starts) - 1)
    for g in _sizes(starts):
        X = g.take(x)
        out[g.cones] = X[0] - np.sqrt(_tail_sum(X[1:] * X[1:]))
    return out


def lift(starts: np.ndarray, x: np.ndarray, floor: float) -> None:
    """Shift each cone's part of x along its axis until its smallest eigenvalue is at
    least ``floor`` (in place)."""
    eig = min_eig(starts, x)
    low = eig < floor
    x[starts[:-1][low]] += floor - eig[low]


def nt_scaling(starts: np.ndarray, s: np.ndarray, y: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Nesterov-Todd scaling W = eta (2 v v' - J) per cone, W y = W^-1 s (s, y inside):
    (eta per cone, v with v' J v = 1 per cone). NaN where a point is outside its cone."""
    eta = np.empty(len(starts) - 1)
    v = np.empty_like(s)
    with np.errstate(all="ignore"):
        for g in _sizes(starts):
            S, Y = g.take(s), g.take(y)
            s0, y0, st, yt = S[0], Y[0], S[1:], Y[1:]
            ns, ny, sy = _tail_sum(st * st), _tail_sum(yt * yt), _tail_sum(st * yt)
            rs = np.sqrt((s0 - np.sqrt(ns)) * (s0 + np.sqrt(ns)))  # sqrt det s
            ry = np.sqrt((y0 - np.sqrt(ny)) * (y0 + np.sqrt(ny)))
            eta[g.cones] = np.sqrt(rs / ry)
            gamma = np.sqrt(0.5 * (1.0 + (s0 * y0 + sy) / (rs * ry)))
            w0 = (s0 / rs + y0 / ry) / (2.0 * gamma)
            c = 1.0 / np.sqrt(2.0 * (w0 + 1.0))  # v = w^(1/2) in the Jordan algebra
            W = np.empty_like(S)
            W[0] = (w0 + 1.0) * c
            W[1:] = (st / rs - yt / ry) / (2.0 * gamma) * c
            g.put(v, W)
    return eta, v


def scale(starts: np.ndarray, eta: np.ndarray, v: np.ndarray, x: np.ndarray, power: int) -> np.ndarray:
    """W^power x for power 1, -1, 2 or -2, cone by cone (the formulas of the compiled
    kernel, harness.inference.solvers.cones_compiled.scale)."""
    out = np.empty_like(x)
    sign = 1.0 if power > 0 else -1.0
    with np.errstate(all="ignore"):
        for g in _sizes(starts):
            V, X = g.take(v), g.take(x)
            vx = V * X
            px = _run_sum(vx[0], vx[1:], sign)
            f = eta[g.cones] if power > 0 else 1.0 / eta[g.cones]
            W = np.empty_like(X)
            if power == 1 or power == -1:
                W[0] = f * (2.0 * px * V[0] - X[0])
                W[1:] = f * (2.0 * px * sign * V[1:] + X[1:])
            else:
                qx = _run_sum(vx[0], vx[1:], -sign)
                vv = V * V
                pp = _run_sum(vv[0], vv[1:])
                f = f * f
                g2 = 4.0 * pp * px - 2.0 * qx
                W[0] = f * (X[0] + g2 * V[0] - 2.0 * px * V[0])
                W[1:] = f * (X[1:] + g2 * sign * V[1:] + 2.0 * px * sign * V[1:])
            g.put(out, W)
    return out


#: (i, j) of the upper triangle of a 3 x 3 matrix, in the order of inverse_square_upper3
_UPPER3 = ((0, 0), (0, 1), (0, 2), (1, 1), (1, 2), (2, 2))


def inverse_square_upper3(eta: np.ndarray, v: np.ndarray, d: np.ndarray) -> np.ndarray:
    """Upper triangles (entries 00, 01, 02, 11, 12, 22 per cone) of D W^-2 D for cones of
    size 3, W^-2 = (I + 4 |u|^2 u u' - 2 u v' - 2 v u') / eta^2 with u = J v: ``eta`` one
    per cone, ``v`` and the diagonal ``d`` of D three per cone."""
    V, Dg = np.ascontiguousarray(v.reshape(-1, 3).T), np.ascontiguousarray(d.reshape(-1, 3).T)
    vv = V[0] * V[0] + V[1] * V[1] + V[2] * V[2]
    U = np.stack([V[0], -V[1], -V[2]])
    f = 1.0 / (eta * eta)
    out = np.empty((6, len(eta)))
    for m, (i, j) in enumerate(_UPPER3):
        w = 4.0 * vv * U[i] * U[j] - 2.0 * (U[i] * V[j] + V[i] * U[j])
        if i == j:
            w += 1.0
        out[m] = f * w * Dg[i] * Dg[j]
    return out.T.reshape(-1)
