"""What one ipm iteration costs at a size too large to solve here: the normal equations'
symbolic factorisation (Pardiso's nnz(L) and flop count) and one timed numeric factorisation.

    python -m tests.benchmarks.analysis_only 100000 [--factor]

Prints one JSON row (particles, unknowns, nnz(L), Mflop per factorisation, seconds of the
analysis and of one factorisation, peak memory) for results/inference_scaling/.
"""

from __future__ import annotations

import argparse
import json
import os
import resource
import time

import numpy as np

from harness.inference import build_problem
from harness.inference.solvers.ipm_ import _Operators
from harness.inference.solvers.mkl import PardisoCholesky
from harness.data.perturbations import add_stress_noise

from ..synthetic import lattice_packing
from .scaling import side_for


def main(argv=None) -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("n", type=int, help="particles (a jittered lattice of about this many)")
    ap.add_argument("--factor", action="store_true", help="also time one numeric factorisation")
    args = ap.parse_args(argv)
    t0 = time.perf_counter()
    ds = lattice_packing(side_for(args.n), seed=1, mean_force_n=0.1, balanced=False)
    ds = add_stress_noise(ds, 1.0, np.random.default_rng(0))
    pb = build_problem(ds)
    t1 = time.perf_counter()
    ops = _Operators(pb)
    t2 = time.perf_counter()
    factor = PardisoCholesky(ops.pattern, threads=0)
    t3 = time.perf_counter()
    row = dict(n_particles=ds.n_particles, n_contacts=ds.n_contacts, n_unknowns=pb.n_unknowns,
               n_equations=pb.n_equations, generate_build_seconds=t1 - t0, operators_seconds=t2 - t1,
               analysis_seconds=t3 - t2, factor_nnz=factor.factor_nnz,
               packing=f"jittered cubic lattice {side_for(args.n)}, tests/synthetic.py seed 1",
               load_average_1min=os.getloadavg()[0])
    if args.factor:
        values = ops.p1 + ops.p2
        values[ops.diag_pos] += 1.0
        t4 = time.perf_counter()
        factor.factor(values)
        row.update(factor_seconds=time.perf_counter() - t4, factor_mflop=factor.factor_mflop)
    row["peak_rss_mb"] = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024
    print(json.dumps(row))


if __name__ == "__main__":
    main()
