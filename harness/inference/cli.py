"""``harness infer``: infer the contact forces of one dataset folder and print a JSON report."""

from __future__ import annotations

import argparse
import json
import math
import sys
from pathlib import Path

import numpy as np
import pandas as pd

from ..dataset import Dataset
from ..errors import UserError
from .api import InferenceSettings, infer


def register(subparsers) -> None:
    p = subparsers.add_parser("infer", help="infer contact forces from particle stresses",
                              description=__doc__)
    p.add_argument("dataset", metavar="DATASET", help="dataset folder, or the name of a shipped dataset")
    p.add_argument("--method", type=int, choices=(1, 2, 3), default=3)
    p.add_argument("--norm", type=int, choices=(1, 2), default=2, help="norm j of Eq. 12")
    p.add_argument("--lambda", dest="lam", type=float, default=None,
                   help="weight of the equilibrium term (default 1; not for method 1)")
    p.add_argument("--objective", choices=("norm", "squared"), default="norm")
    p.add_argument("--cone", choices=("soc", "pyramid"), default="soc")
    p.add_argument("--facets", type=int, default=8, help="pyramid facets")
    p.add_argument("--solver", default="clarabel")
    p.add_argument("--tol", type=float, default=1e-8)
    p.add_argument("--stress-noise", type=float, default=0.0, metavar="SCALE",
                   help="add Gaussian stress noise (std E*1e-4 diag, E*5e-5 off-diag) x SCALE")
    p.add_argument("--seed", type=int, default=0, help="seed of the noise generator")
    p.add_argument("--json", action="store_true", help="print the report as JSON")
    p.add_argument("--out", type=Path, help="write the inferred forces to this CSV file")
    p.set_defaults(func=run)


def _clean(obj):
    if isinstance(obj, dict):
        return {k: _clean(v) for k, v in obj.items()}
    if isinstance(obj, (list, tuple)):
        return [_clean(v) for v in obj]
    if isinstance(obj, float) and not math.isfinite(obj):
        return None
    return obj


def run(args: argparse.Namespace) -> int:
    from ..dataset_cli import resolve_dataset
    from ..perturbations import add_stress_noise

    folder = Path(args.dataset)
    ds = Dataset.load(folder if folder.is_dir() else resolve_dataset(args.dataset))
    if args.stress_noise:
        if args.stress_noise < 0:
            raise UserError("--stress-noise must be >= 0")
        ds = add_stress_noise(ds, args.stress_noise, np.random.default_rng(args.seed))
    settings = InferenceSettings(method=args.method, norm=args.norm, lam=args.lam,
                                 objective=args.objective, cone=args.cone, facets=args.facets,
                                 solver=args.solver, tol=args.tol)
    result = infer(ds, settings, require_optimal=False)
    summary = result.summary()
    summary["dataset"] = str(args.dataset)
    summary["stress_noise"] = {"scale": args.stress_noise, "seed": args.seed}
    summary["underdetermined"] = summary["n_unknowns"] > summary["n_equations"]
    if summary["underdetermined"]:
        print(f"harness infer: warning: {summary['n_unknowns']} unknowns > {summary['n_equations']} equations: "
              "even exact stresses do not pin these forces (many force sets fit equally well)", file=sys.stderr)
    if args.out is not None:
        f = result.forces_n
        table = pd.DataFrame({"p": ds.particle_id[ds.contact_p],
                              "q": np.where(ds.is_wall_contact, -1,
                                            ds.particle_id[np.maximum(ds.contact_q, 0)]),
                              "fx": f[:, 0], "fy": f[:, 1], "fz": f[:, 2]})
        args.out.parent.mkdir(parents=True, exist_ok=True)
        table.to_csv(args.out, index=False)
    if args.json:
        json.dump(_clean(summary), sys.stdout, indent=2)
        print()
    else:
        keys = ("status", "f_e", "theta_e", "solve_seconds", "n_equations", "n_unknowns")
        for k in keys:
            if k in summary:
                print(f"{k}: {summary[k]}")
    if result.solution.status != "optimal":
        print(f"harness infer: solver status {result.solution.status}", file=sys.stderr)
        return 1
    return 0
