"""Same-run timing of our set-ups against the CVXPY peers on the benchmark problem.

    python -m tests.benchmarks.compare [--rounds 3] [--out results/inference_scaling/bench591.csv]

Rounds are interleaved (every set-up once per round), the minimum wall time per set-up
is kept, and every set-up's objective must be within 1e-7 relative of a tight reference
solve (../shared/spec/benchmarks.md). Prints a table with the ratio of the best CVXPY
peer's time to each set-up's, and writes it as CSV.
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

import pandas as pd

from harness.inference import build_problem, solve
from harness.provenance import code_hash

from .scaling import provenance, write_provenance
from .setups import benchmark_dataset, timed_setups

OUT = Path(__file__).parents[2] / "results" / "inference_scaling" / "bench591.csv"


def main(argv=None) -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--rounds", type=int, default=3)
    ap.add_argument("--out", type=Path, default=OUT)
    args = ap.parse_args(argv)
    started, made_from = time.perf_counter(), code_hash("inference_scaling")
    exact, noisy, ds_name = benchmark_dataset()
    reference = solve(build_problem(noisy), "clarabel", tol=1e-10, formulation="aux", linear_solver="qdldl",
                      max_iter=400).objective
    setups = timed_setups(exact, noisy)
    times: dict[str, list[float]] = {k: [] for k in setups}
    objectives: dict[str, float] = {}
    for _ in range(args.rounds):
        for name, call in setups.items():
            t0 = time.perf_counter()
            objectives[name] = call()
            times[name].append(time.perf_counter() - t0)
    best_cvxpy = min(min(t) for k, t in times.items() if k.startswith("cvxpy"))
    rows = [dict(setup=k, min_s=min(t), median_s=sorted(t)[len(t) // 2],
                 cvxpy_best_over_this=best_cvxpy / min(t),
                 objective_rel_diff=abs(objectives[k] - reference) / reference,
                 same_optimum=abs(objectives[k] - reference) <= 1e-7 * reference)
            for k, t in times.items()]
    df = pd.DataFrame(rows).sort_values("min_s")
    meta = provenance()
    df["dataset"] = ds_name
    df["n_particles"] = noisy.n_particles
    df["load_average_at_start"] = str(meta["load_average_at_start"])
    args.out.parent.mkdir(parents=True, exist_ok=True)
    df.to_csv(args.out, index=False)
    write_provenance(args.out, made_from, started, "tests.benchmarks.compare",
                     list(sys.argv[1:] if argv is None else argv))
    print(f"{ds_name}: {noisy.n_particles} particles, {noisy.n_contacts} contacts; "
          f"{args.rounds} interleaved rounds; load average {meta['load_average_at_start']}")
    print(df.drop(columns=["dataset", "n_particles", "load_average_at_start"]).to_markdown(
        index=False, floatfmt=".3g"))


if __name__ == "__main__":
    main()
