"""Scaling of the literal Eq. 12 solve with packing size; writes results/inference_scaling/.

    python -m tests.benchmarks.scaling [--sizes 600 2500 10000 20000] [--time-limit 600]

Synthetic jittered-lattice packings (tests/synthetic.py) with forces not balanced
(speed only: b = K_st f + stress noise at scale 1), method 3, norm form, exact cones.
Writes scaling.csv, scaling.png and, in provenance.json under outputs["scaling.csv"], the
versions, git commit, machine, command, seconds and the code hash of results/inference_scaling
(harness.provenance.RESULT_FOLDERS; the rows of an --append carry the hash they were made at).
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import resource
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pandas as pd

from harness.inference import build_problem, solve
from harness.data.perturbations import add_stress_noise
from harness.provenance import code_hash, record_entry, write_record

from ..synthetic import lattice_packing

OUT = Path(__file__).parents[2] / "results" / "inference_scaling"


def side_for(n: int) -> tuple[int, int, int]:
    k = round(n ** (1 / 3))
    return (k, k, max(1, round(n / k**2)))


def provenance() -> dict:
    import clarabel
    import numba
    import scipy

    from harness.inference.solvers.ipm_ import _mkl_version

    def git(*a):
        try:
            return subprocess.run(["git", *a], capture_output=True, text=True,
                                  cwd=OUT.parents[1]).stdout.strip()
        except OSError:
            return ""
    return {
        "git_commit": git("rev-parse", "HEAD"), "git_dirty": bool(git("status", "--porcelain", "--",
                                                                        "harness/inference")),
        "clarabel": clarabel.__version__, "mkl": _mkl_version(), "numpy": np.__version__, "scipy": scipy.__version__,
        "numba": numba.__version__,
        "python": platform.python_version(), "machine": platform.machine(),
        "processor": platform.processor(), "cpu_count": os.cpu_count(),
        "load_average_at_start": os.getloadavg(),
        "note": "shared 2-core machine; a concurrent DEM job may inflate timings",
    }


def write_provenance(out: Path, made_from: str, started: float, module: str, argv: list[str],
                     appended: pd.DataFrame | None = None) -> None:
    """Record ``out``'s making in provenance.json beside it (outputs[out.name]): provenance(),
    the command, its seconds since ``started`` (perf_counter) and the code hash it was made
    from. ``appended``: the whole table of a run that added rows to earlier ones, each row
    with the code_hash it was made at: the hash is recorded only when every row has it
    (else code_hash None and the hashes found), and the earlier runs' seconds and commands
    at the same hash are added."""
    entry = {**provenance(), "command": " ".join(["python -m", module, *argv]), "code_hash": made_from,
             "seconds": time.perf_counter() - started}
    if appended is not None:
        before = record_entry(out.parent / "provenance.json", out.name)
        if before.get("code_hash") == made_from:
            entry["seconds"] += before.get("seconds") or 0.0
            entry["command"] = "; ".join([before.get("command", "?"), entry["command"]])
        hashes = sorted(set(appended.get("code_hash", pd.Series(["none"])).fillna("none")))
        if hashes != [made_from]:
            entry.update(code_hash=None, code_hashes=hashes)
    write_record(out.parent / "provenance.json", entry, output=out.name)


#: set-ups: (back-end, options). "ipm" is the default back-end's choice for these problems.
CONFIGS = {
    "ipm": ("ipm", dict()),
    "ipm_mixed": ("ipm", dict(precision="mixed")),
    "faer1": ("clarabel", dict(linear_solver="faer")),
    "faer2": ("clarabel", dict(linear_solver="faer", max_threads=2)),
    "qdldl": ("clarabel", dict(linear_solver="qdldl")),
}


def one_row(n: int, config: str, time_limit: float) -> dict:
    """Generate, build and solve one size in this process; peak RSS of the process (MB).
    A 27-sphere solve first takes the one-time costs of a process (the ipm's compiled
    kernels loaded from numba's cache, imports), recorded as warmup_seconds."""
    solver, options = CONFIGS[config]
    t0 = time.perf_counter()
    tiny = add_stress_noise(lattice_packing((3, 3, 3), seed=1, mean_force_n=0.1, balanced=False), 1.0,
                            np.random.default_rng(0))
    solve(build_problem(tiny), solver, **options)
    warmup = time.perf_counter() - t0
    t0 = time.perf_counter()
    ds = lattice_packing(side_for(n), seed=1, mean_force_n=0.1, balanced=False)
    ds = add_stress_noise(ds, 1.0, np.random.default_rng(0))
    gen = time.perf_counter() - t0
    pb = build_problem(ds)
    sol = solve(pb, solver, time_limit=time_limit, **options)
    return dict(n_particles=ds.n_particles, n_contacts=ds.n_contacts, n_equations=pb.n_equations,
                n_unknowns=pb.n_unknowns, config=config, solver=sol.solver, status=sol.status,
                formulation=sol.formulation, load_average_1min=os.getloadavg()[0],
                iterations=sol.iterations, build_seconds=sol.build_seconds,
                solve_seconds=sol.solve_seconds, objective=sol.objective, generate_seconds=gen,
                warmup_seconds=warmup,
                peak_rss_mb=resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024,
                packing=f"jittered cubic lattice {side_for(n)}, tests/synthetic.py seed 1")


def fit_exponent(df: pd.DataFrame) -> float:
    """Least-squares slope of log(build + solve time) on log(particles), optimal rows."""
    ok = df[df["status"] == "optimal"]
    if len(ok) < 2:
        return float("nan")
    return float(np.polyfit(np.log(ok["n_particles"]), np.log(ok["build_seconds"] + ok["solve_seconds"]), 1)[0])


def main(argv=None) -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--sizes", type=int, nargs="+", default=[600, 2500, 10000, 20000])
    ap.add_argument("--time-limit", type=float, default=600.0)
    ap.add_argument("--configs", nargs="+", default=["ipm"], choices=sorted(CONFIGS))
    ap.add_argument("--append", action="store_true", help="add rows to an existing scaling.csv")
    ap.add_argument("--one", type=int, help=argparse.SUPPRESS)  # internal: one size, JSON out
    args = ap.parse_args(argv)
    if args.one:
        print(json.dumps(one_row(args.one, args.configs[0], args.time_limit)))
        return
    started, made_from = time.perf_counter(), code_hash("inference_scaling")
    OUT.mkdir(parents=True, exist_ok=True)
    csv = OUT / "scaling.csv"
    rows = pd.read_csv(csv).to_dict("records") if args.append and csv.is_file() else []
    for n in args.sizes:
        for name in args.configs:
            # one process per row, so that its peak memory is its own
            out = subprocess.run([sys.executable, "-m", "tests.benchmarks.scaling", "--one", str(n),
                                  "--configs", name, "--time-limit", str(args.time_limit)],
                                 capture_output=True, text=True, cwd=OUT.parents[1], check=True)
            rows.append({**json.loads(out.stdout.strip().splitlines()[-1]), "code_hash": made_from})
            print(rows[-1], flush=True)
            pd.DataFrame(rows).to_csv(csv, index=False)
    df = pd.DataFrame(rows)
    for name, g in df.groupby("config"):
        print(f"{name}: time ~ N^{fit_exponent(g):.2f}")
    plot(df)
    write_provenance(csv, made_from, started, "tests.benchmarks.scaling",
                     list(sys.argv[1:] if argv is None else argv), df if args.append else None)


def plot(df: pd.DataFrame) -> None:
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(5, 3.5))
    for name, g in df.groupby("config"):
        ok = g["status"] == "optimal"
        ax.loglog(g["n_particles"], g["solve_seconds"] + g["build_seconds"], "o-", label=name)
        ax.loglog(g.loc[~ok, "n_particles"], g.loc[~ok, "solve_seconds"], "rx", ms=10)
    ax.axhline(0.5, color="grey", ls=":", lw=1)
    ax.axhline(60, color="grey", ls=":", lw=1)
    ax.set_xlabel("particles")
    ax.set_ylabel("build + solve time (s)")
    ax.set_title("literal Eq. 12 (x: not optimal)", fontsize=9)
    ax.legend(fontsize=8)
    fig.tight_layout()
    fig.savefig(OUT / "scaling.png", dpi=120)


if __name__ == "__main__":
    main()
