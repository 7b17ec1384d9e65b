"""Intel MKL's sparse linear algebra (libmkl_rt of the ``mkl`` wheel, called by ctypes):
the Cholesky factorisation of Pardiso and sparse matrix-vector products.

    factor = PardisoCholesky(pattern)      # ordering and symbolic factorisation, once
    factor.factor(values)                  # numeric factorisation, each time the values change
    x = factor.solve(rhs)                  # rhs (n,) or (n, k)
    y = SparseProduct(A) @ x               # A csr_matrix, x (n,)

``pattern`` is the upper triangle of a symmetric positive definite matrix in CSR form with
sorted indices; ``values`` are its data in that order. Measured on the normal equations of
Eq. 12 (results/inference_scaling/): the numeric factorisation of a 22,372-unknown problem
took 0.11 s against CHOLMOD's 0.67 s (Debian's SuiteSparse 5.12) and QDLDL's 11 s.
"""

from __future__ import annotations

import ctypes
import ctypes.util
import functools
import os
import sys
from pathlib import Path

import numpy as np
import scipy.sparse as sp

#: Pardiso's matrix type: real symmetric positive definite
_SPD = 2


class PardisoError(RuntimeError):
    """Pardiso returned an error code (-4: zero pivot, the matrix is not positive definite)."""


class _Descr(ctypes.Structure):
    """MKL's struct matrix_descr."""
    _fields_ = [("type", ctypes.c_int), ("mode", ctypes.c_int), ("diag", ctypes.c_int)]


#: MKL sparse BLAS constants (mkl_spblas.h)
_NON_TRANSPOSE, _GENERAL, _INDEX_BASE_ZERO, _FILL_LOWER, _DIAG_NON_UNIT = 10, 20, 0, 40, 50


@functools.lru_cache(maxsize=1)
def _mkl():
    """MKL's runtime library: $PYPARDISO_MKL_RT, the mkl wheel's lib/ of this
    environment, or the system's libmkl_rt (ImportError naming the wheel if none)."""
    def candidates():
        yield os.environ.get("PYPARDISO_MKL_RT", "")
        yield from sorted(str(p) for p in (Path(sys.prefix) / "lib").glob("libmkl_rt.so*"))
        yield ctypes.util.find_library("mkl_rt") or ""  # last: it runs ldconfig and gcc (~20-40 ms)

    for path in filter(None, candidates()):
        try:
            lib = ctypes.CDLL(path)
        except OSError:
            continue
        lib.pardiso.restype = None
        lib.MKL_Set_Num_Threads_Local.restype = ctypes.c_int
        lib.MKL_Set_Num_Threads_Local.argtypes = [ctypes.c_int]
        ptr = ctypes.c_void_p
        lib.mkl_sparse_d_create_csr.argtypes = [ptr, ctypes.c_int, ctypes.c_int, ctypes.c_int] + [ptr] * 4
        lib.mkl_sparse_set_mv_hint.argtypes = [ptr, ctypes.c_int, _Descr, ctypes.c_int]
        lib.mkl_sparse_optimize.argtypes = [ptr]
        lib.mkl_sparse_destroy.argtypes = [ptr]
        lib.mkl_sparse_d_mv.argtypes = [ctypes.c_int, ctypes.c_double, ptr, _Descr, ptr, ctypes.c_double, ptr]
        return lib
    raise ImportError("MKL Pardiso not found: pip install mkl (or set PYPARDISO_MKL_RT to libmkl_rt)")


def mkl_available() -> bool:
    """Whether MKL's Pardiso can be loaded here."""
    try:
        _mkl()
    except ImportError:
        return False
    return True


class PardisoCholesky:
    """Symbolic factorisation of one sparsity pattern, numeric factorisations of its values,
    on ``threads`` MKL threads (0: MKL's default, all cores); ``single``: factor and solve
    in single precision (half the memory, about twice the speed; the caller refines)."""

    def __init__(self, pattern: sp.csr_matrix, threads: int = 1, single: bool = False):
        pattern = sp.csr_matrix(pattern)
        if not pattern.has_sorted_indices:
            raise ValueError("the pattern needs sorted indices")
        self.n = pattern.shape[0]
        self.nnz = pattern.nnz
        self._ia = pattern.indptr.astype(np.int32)
        self._ja = pattern.indices.astype(np.int32)
        self._lib = _mkl()
        self.threads = int(threads)
        self._pt = np.zeros(64, dtype=np.int64)
        self._iparm = np.zeros(64, dtype=np.int32)
        self._iparm[0] = 1    # our own settings below, the rest Pardiso's defaults
        self._iparm[1] = 2    # METIS nested dissection ordering
        self._iparm[7] = 0    # no iterative refinement inside Pardiso (the caller refines)
        self._iparm[9] = 13   # pivot perturbation 1e-13 (unused for SPD)
        self._iparm[17] = -1  # report nnz(L)
        self._iparm[18] = -1  # report the factorisation's floating-point operations
        self._iparm[34] = 1   # zero-based indices
        self.single = bool(single)
        self._iparm[27] = int(self.single)  # single-precision arrays and arithmetic
        self._dtype = np.float32 if self.single else np.float64
        self._data = np.zeros(self.nnz, dtype=self._dtype)
        self._perm = np.zeros(0, dtype=np.int32)
        self._call(11, np.zeros(self.n))  # analysis

    @property
    def factor_nnz(self) -> int:
        """Non-zeros of the Cholesky factor (after the analysis)."""
        return int(self._iparm[17])

    @property
    def factor_mflop(self) -> int:
        """Millions of floating-point operations of one numeric factorisation (after it)."""
        return int(self._iparm[18])

    def _call(self, phase: int, b: np.ndarray) -> np.ndarray:
        b = np.asfortranarray(b, dtype=self._dtype)
        x = np.zeros_like(b)
        err = ctypes.c_int32(0)
        i32 = ctypes.POINTER(ctypes.c_int32)
        f64 = ctypes.c_void_p
        one = ctypes.c_int32(1)
        before = self._lib.MKL_Set_Num_Threads_Local(self.threads)
        self._lib.pardiso(self._pt.ctypes.data_as(ctypes.POINTER(ctypes.c_int64)), ctypes.byref(one),
                      ctypes.byref(one), ctypes.byref(ctypes.c_int32(_SPD)),
                      ctypes.byref(ctypes.c_int32(phase)), ctypes.byref(ctypes.c_int32(self.n)),
                      self._data.ctypes.data_as(f64), self._ia.ctypes.data_as(i32),
                      self._ja.ctypes.data_as(i32), self._perm.ctypes.data_as(i32),
                      ctypes.byref(ctypes.c_int32(1 if b.ndim == 1 else b.shape[1])),
                      self._iparm.ctypes.data_as(i32), ctypes.byref(ctypes.c_int32(0)),
                      b.ctypes.data_as(f64), x.ctypes.data_as(f64), ctypes.byref(err))
        self._lib.MKL_Set_Num_Threads_Local(before)
        if err.value != 0:
            raise PardisoError(f"Pardiso phase {phase} returned error {err.value}")
        return x

    def factor(self, values: np.ndarray) -> None:
        """Numeric factorisation of the pattern with these values (PardisoError if not SPD)."""
        self._data[:] = values
        self._call(22, np.zeros(self.n))

    def solve(self, rhs: np.ndarray) -> np.ndarray:
        """The solution of (the last factored matrix) x = rhs (float64)."""
        if rhs.ndim == 2 and rhs.shape[1] < 4:
            # fewer than 4 right-hand sides: one by one (on the 591-sphere problem's factor,
            # 2 threads: 2 together 1.01 ms, one by one 0.65 ms; 4 together 1.22, 1.32)
            return np.stack([self.solve(col) for col in rhs.T], axis=1)
        return np.ascontiguousarray(self._call(33, rhs), dtype=np.float64)

    def __del__(self):
        try:
            self._call(-1, np.zeros(self.n))  # release Pardiso's memory
        except Exception:
            pass


class SparseProduct:
    """A @ x for one CSR matrix A (float64) by MKL's inspector-executor sparse BLAS on
    ``threads`` MKL threads (0: MKL's default), analysed for ``calls`` products. On the
    591-sphere problem's G (92,000 non-zeros), 2 threads: 50 us against scipy's 112 us,
    the same numbers to the last bit (rows summed in order)."""

    def __init__(self, A: sp.csr_matrix, threads: int = 0, calls: int = 1000):
        A = sp.csr_matrix(A)
        self.shape = A.shape
        self.threads = int(threads)
        # MKL keeps pointers to these arrays: they live as long as the handle
        self._indptr = np.ascontiguousarray(A.indptr, dtype=np.int32)
        self._indices = np.ascontiguousarray(A.indices, dtype=np.int32)
        self._data = np.ascontiguousarray(A.data, dtype=np.float64)
        lib = self._lib = _mkl()
        self._handle = ctypes.c_void_p()
        self._descr = _Descr(_GENERAL, _FILL_LOWER, _DIAG_NON_UNIT)
        self._check("create", lib.mkl_sparse_d_create_csr(
            ctypes.byref(self._handle), _INDEX_BASE_ZERO, A.shape[0], A.shape[1], self._indptr[:-1].ctypes.data,
            self._indptr[1:].ctypes.data, self._indices.ctypes.data, self._data.ctypes.data))
        self._check("hint", lib.mkl_sparse_set_mv_hint(self._handle, _NON_TRANSPOSE, self._descr, calls))
        self._check("optimize", lib.mkl_sparse_optimize(self._handle))

    @staticmethod
    def _check(step: str, status: int) -> None:
        if status != 0:
            raise RuntimeError(f"MKL sparse BLAS: {step} returned status {status}")

    def __matmul__(self, x: np.ndarray) -> np.ndarray:
        if x.ndim != 1 or len(x) != self.shape[1]:
            raise ValueError(f"SparseProduct of shape {self.shape} takes a vector of {self.shape[1]}, not {x.shape}")
        x = np.ascontiguousarray(x, dtype=np.float64)
        out = np.empty(self.shape[0])
        before = self._lib.MKL_Set_Num_Threads_Local(self.threads)
        status = self._lib.mkl_sparse_d_mv(_NON_TRANSPOSE, 1.0, self._handle, self._descr, x.ctypes.data, 0.0,
                                           out.ctypes.data)
        self._lib.MKL_Set_Num_Threads_Local(before)
        self._check("product", status)
        return out

    def __del__(self):
        try:
            self._lib.mkl_sparse_destroy(self._handle)
        except Exception:
            pass
