"""What a sweep gains from the ipm keeping its operators and symbolic factorisation
between solves of one packing (noise draws: same matrices, other stresses).

    python -m tests.benchmarks.sweep_reuse [--draws 8] [--rounds 3] [--out results/inference_scaling/sweep_reuse.csv]

Each round solves the same draws cold (nothing kept) and warm (kept from the previous
draw), interleaved; the minimum per set-up over the rounds is kept. The largest
difference between warm and cold forces is reported (0 on one Pardiso thread; on two,
the last digits of a factorisation can vary from run to run under load).
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

import numpy as np
import pandas as pd

from harness.inference import build_problem, solve
from harness.inference.solvers import ipm_
from harness.data.perturbations import add_stress_noise
from harness.provenance import code_hash

from .scaling import provenance, write_provenance
from .setups import benchmark_dataset

OUT = Path(__file__).parents[2] / "results" / "inference_scaling" / "sweep_reuse.csv"


def main(argv=None) -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--draws", type=int, default=8)
    ap.add_argument("--rounds", type=int, default=3)
    ap.add_argument("--out", type=Path, default=OUT)
    args = ap.parse_args(argv)
    started, made_from = time.perf_counter(), code_hash("inference_scaling")
    exact, _, name = benchmark_dataset()
    problems = [build_problem(add_stress_noise(exact, 1.0, np.random.default_rng(k))) for k in range(args.draws)]
    best = {"cold": np.inf, "warm": np.inf}
    forces = {}
    for _ in range(args.rounds):
        for mode in ("cold", "warm"):
            cache = ipm_.ReuseCache() if mode == "warm" else None
            t0 = time.perf_counter()
            for k, pb in enumerate(problems):
                forces[mode, k] = solve(pb, "ipm", cache=cache).require_optimal().forces_n
            best[mode] = min(best[mode], time.perf_counter() - t0)
    difference = max(float(np.abs(forces["cold", k] - forces["warm", k]).max() / np.abs(forces["cold", k]).mean())
                     for k in range(args.draws))
    meta = provenance()
    row = dict(dataset=name, n_particles=exact.n_particles, draws=args.draws, rounds=args.rounds,
               cold_s_per_solve=best["cold"] / args.draws, warm_s_per_solve=best["warm"] / args.draws,
               gain=1 - best["warm"] / best["cold"], max_force_difference_over_mean=difference,
               git_commit=meta["git_commit"], load_average_at_start=str(meta["load_average_at_start"]))
    args.out.parent.mkdir(parents=True, exist_ok=True)
    pd.DataFrame([row]).to_csv(args.out, index=False)
    write_provenance(args.out, made_from, started, "tests.benchmarks.sweep_reuse",
                     list(sys.argv[1:] if argv is None else argv))
    print(pd.DataFrame([row]).T.to_string(header=False))


if __name__ == "__main__":
    main()
