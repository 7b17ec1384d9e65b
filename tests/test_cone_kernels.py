"""The interior point's cone kernels in their two implementations (harness.inference.solvers.cones):
NumPy (cone_arrays, problems below COMPILED_FROM) against numba's compiled loops
(cones_compiled), and the rule that picks one. The kernels' algebra itself is tested through
cones in tests/test_ipm.py."""

from __future__ import annotations

import numpy as np
from hypothesis import given, settings
from hypothesis import strategies as st

from harness.inference.solvers import cone_arrays, cones, cones_compiled

#: entries of a direction: zero, or of a size a solver meets (not 1e-300)
ENTRY = st.floats(-10, 10).filter(lambda v: v == 0 or abs(v) > 1e-6)


def _interior(draw, d: int) -> np.ndarray:
    body = np.array(draw(st.lists(st.floats(-10, 10), min_size=d - 1, max_size=d - 1)))
    return np.concatenate([[np.linalg.norm(body) + draw(st.floats(1e-3, 10))], body])


@st.composite
def kernel_inputs(draw, largest: int, whole: bool = False):
    """(starts, s and y inside the cones, a direction d): cones of sizes 1 to ``largest``;
    ``whole``: every entry a small whole number, so that every sum of products is exact
    whatever its order."""
    sizes = draw(st.lists(st.integers(1, largest), min_size=1, max_size=5))
    starts = np.concatenate([[0], np.cumsum(sizes)]).astype(np.int64)
    if not whole:
        s, y = (np.concatenate([_interior(draw, d) for d in sizes]) for _ in range(2))
        return starts, s, y, np.array(draw(st.lists(ENTRY, min_size=len(s), max_size=len(s))))
    entry = st.integers(-10, 10).map(float)

    def inside(d: int) -> np.ndarray:
        body = np.array(draw(st.lists(entry, min_size=d - 1, max_size=d - 1)))
        return np.concatenate([[np.floor(np.linalg.norm(body)) + draw(st.integers(1, 10))], body])

    s, y = (np.concatenate([inside(d) for d in sizes]) for _ in range(2))
    return starts, s, y, np.array(draw(st.lists(entry, min_size=len(s), max_size=len(s))))


def _kernel_results(kernels, starts, s, y, d, whole: bool = False) -> dict[str, np.ndarray]:
    """Every kernel of ``kernels`` (cone_arrays or cones_compiled) on one input; ``whole``:
    W^p scaled by whole numbers (eta 2, v = y), not by the Nesterov-Todd scaling."""
    eta, v = kernels.nt_scaling(starts, s, y)
    scaling = (np.full(len(starts) - 1, 2.0), y) if whole else (eta, v)
    lifted = d.copy()
    kernels.lift(starts, lifted, 0.5)
    out = {"identity": kernels.identity(starts, len(s)), "prod": kernels.prod(starts, s, d),
           "div": kernels.div(starts, s, d), "max_step": np.array([kernels.max_step(starts, s, d)]),
           "min_eig": kernels.min_eig(starts, d), "eta": eta, "v": v, "lift": lifted}
    out.update({f"scale{p}": kernels.scale(starts, *scaling, d, p) for p in (1, -1, 2, -2)})
    n3 = len(s) // 3
    out["upper3"] = kernels.inverse_square_upper3(eta[:n3] if len(eta) >= n3 else np.ones(n3), s[:3 * n3],
                                                  np.abs(d[:3 * n3]) + 0.1)
    return out


@settings(max_examples=300, deadline=None)
@given(kernel_inputs(largest=8))
def test_numpy_kernels_equal_the_compiled_ones_to_the_bit(case):
    """Cones of up to 17 entries (friction cones, half-lines): the NumPy kernels (problems
    below COMPILED_FROM) and numba's compiled ones do the same arithmetic in the same order."""
    ours, compiled = _kernel_results(cone_arrays, *case), _kernel_results(cones_compiled, *case)
    for name, value in compiled.items():
        assert ours[name].tobytes() == value.tobytes(), name


@settings(max_examples=100, deadline=None)
@given(kernel_inputs(largest=60, whole=True))
def test_numpy_kernels_equal_the_compiled_ones_on_large_cones_where_sums_are_exact(case):
    """On larger cones (Eq. 12's two residual cones) the NumPy sums are pairwise, the
    compiled ones running, which round differently; on whole numbers every sum is exact in
    either order, and the results are the same to the bit."""
    ours = _kernel_results(cone_arrays, *case, whole=True)
    compiled = _kernel_results(cones_compiled, *case, whole=True)
    for name, value in compiled.items():
        assert ours[name].tobytes() == value.tobytes(), name


def test_large_problems_and_long_runs_use_the_compiled_kernels(monkeypatch):
    """The dispatch: NumPy, but numba from COMPILED_FROM entries on, and for good once the
    NumPy kernels of the process have handled COMPILED_AFTER entries."""
    calls = []
    monkeypatch.setattr(cone_arrays, "prod", lambda *a: calls.append("numpy"))
    monkeypatch.setattr(cones_compiled, "prod", lambda *a: calls.append("compiled"))
    monkeypatch.setattr(cones, "_numpy_entries", 0)
    monkeypatch.setattr(cones, "COMPILED_AFTER", 7)
    starts, x = np.array([0, 3], np.int64), np.ones(3)
    cones.prod(starts, x, x)
    monkeypatch.setattr(cones, "COMPILED_FROM", 3)
    cones.prod(starts, x, x)
    monkeypatch.setattr(cones, "COMPILED_FROM", 4)
    for _ in range(3):
        cones.prod(starts, x, x)
    assert calls == ["numpy", "compiled", "numpy", "numpy", "compiled"]


def test_compile_all_compiles_the_types_the_interior_point_passes():
    """scripts/setup.sh fills numba's cache with compile_all: each kernel then has a
    compiled version for int64 starts and float64 vectors."""
    cones_compiled.compile_all()
    for name in ("identity", "prod", "div", "max_step", "min_eig", "lift", "nt_scaling", "scale",
                 "inverse_square_upper3"):
        assert getattr(cones_compiled, name)._compiled.signatures, name
