"""``harness infer``: infer the contact forces of one dataset folder and print a JSON report."""

from __future__ import annotations

import argparse
import json
import os
import sys
from pathlib import Path
from typing import TYPE_CHECKING

from ..errors import EXIT_INCOMPLETE, UserError
from .flags import real, whole

if TYPE_CHECKING:  # imported when the command runs: `harness --help` stays fast
    import numpy as np
    import pandas as pd

    from ..data.dataset import Dataset


def register(subparsers) -> None:
    p = subparsers.add_parser("infer", help="infer contact forces from particle stresses",
                              description=__doc__)
    p.add_argument("dataset", metavar="DATASET", help="dataset folder, or the name of a shipped dataset")
    p.add_argument("--method", type=int, choices=(1, 2, 3), default=3,
                   help="1: stresses only; 2: equilibrium as a weighted term; 3: the paper's (default)")
    p.add_argument("--norm", type=int, choices=(1, 2), default=2, help="norm j of Eq. 12")
    p.add_argument("--lambda", dest="lam", type=real(above=0), default=None,
                   help="weight of the equilibrium term (default 1; not for method 1); --json shows the value used")
    p.add_argument("--objective", choices=("norm", "squared"), default="norm",
                   help="norm: the literal sum of unsquared norms of Eq. 12 (default); squared: the Gaussian QP")
    p.add_argument("--cone", choices=("soc", "pyramid"), default="soc",
                   help="friction constraint: exact Coulomb cone (soc, default) or a pyramid of --facets facets")
    p.add_argument("--facets", type=whole(3), default=8, help="pyramid facets")
    p.add_argument("--solver", default="auto",
                   help="solver back-end: auto (default: the structured interior point ipm for methods 2 "
                        "and 3 with exact cones, Clarabel otherwise), ipm, clarabel, cvxpy, osqp (QPs)")
    p.add_argument("--tol", type=real(above=0, hi=0.1), default=1e-8, help="solver tolerance, gap and feasibility (default 1e-8)")
    p.add_argument("--stress-noise", type=real(0), default=0.0, metavar="SCALE",
                   help="add Gaussian stress noise (std E*1e-4 diag, E*5e-5 off-diag) x SCALE")
    p.add_argument("--seed", type=whole(0), default=0, help="seed of the noise generator")
    p.add_argument("--json", action="store_true", help="print the report as JSON")
    p.add_argument("--no-examine", action="store_true",
                   help="skip the examination of the optimum (whether it pins the forces, whether the true forces "
                        "attain it: docs/method.md 7a), whose least-norm second stage can take a minute on a packing "
                        "with more unknowns than equations; the solver's own point is reported")
    p.add_argument("--out", type=Path, help="write the inferred forces to this CSV file (contact, p, q, wall, fx, fy, fz in N)")
    p.add_argument("--export", type=Path, metavar="DIR",
                   help="write the force network for ParaView (particles.vtu, contacts.vtu) and OVITO "
                        "(particles.dump, contacts.dump) into DIR, with true-vs-inferred errors when known")
    p.set_defaults(func=run)


def forces_table(ds: Dataset, forces_n: np.ndarray) -> pd.DataFrame:
    """One row per contact: ``contact`` (row of contacts.parquet), ``p``, ``q`` (-1 for a wall),
    ``wall`` (its name, empty for a pair) and the force on p by q, ``fx fy fz`` (N)."""
    import numpy as np
    import pandas as pd

    p, q, walls = ds.contact_bodies()
    return pd.DataFrame({"contact": np.arange(ds.n_contacts), "p": p, "q": q, "wall": walls,
                         "fx": forces_n[:, 0], "fy": forces_n[:, 1], "fz": forces_n[:, 2]})


def _writable(path: Path) -> Path:
    """``path`` checked before the solve: not a folder, its folder made (an existing file is replaced)."""
    if path.is_dir():
        raise UserError(f"--out {path}: a folder; give a file name such as {path / 'forces.csv'}")
    try:
        path.parent.mkdir(parents=True, exist_ok=True)
    except OSError as err:
        raise UserError(f"--out {path}: cannot make its folder ({err.strerror})") from None
    if not os.access(path.parent, os.W_OK) or (path.exists() and not os.access(path, os.W_OK)):
        raise UserError(f"--out {path}: not writable")
    return path



def run(args: argparse.Namespace) -> int:
    import numpy as np

    from ..data.perturbations import add_stress_noise
    from ..data.sign_convention import SignConventionError, vanishing_forces_problem
    from ..files import jsonable
    from ..inference.api import InferenceSettings, infer
    from ..io.readers import read_dataset

    out = None if args.out is None else _writable(args.out)  # before the solve, not after it
    ds = read_dataset(args.dataset)
    if args.stress_noise:
        ds = add_stress_noise(ds, args.stress_noise, np.random.default_rng(args.seed))
    if args.lam is not None and args.method == 1:
        raise UserError("--lambda weighs the equilibrium term of methods 2 and 3; method 1 has none")
    settings = InferenceSettings(method=args.method, norm=args.norm, lam=args.lam,
                                 objective=args.objective, cone=args.cone, facets=args.facets,
                                 solver=args.solver, tol=args.tol)
    result = infer(ds, settings, require_optimal=False, examine=not args.no_examine)
    if result.solution.status == "optimal" and (sign := vanishing_forces_problem(ds.stress_pa, result.stress_pa)):
        raise SignConventionError(f"{args.dataset}: {sign}")
    summary = result.summary()
    summary["dataset"] = str(args.dataset)
    summary["stress_noise"] = {"scale": args.stress_noise, "seed": args.seed}
    summary["underdetermined"] = summary["n_unknowns"] > summary["n_equations"]
    if summary["underdetermined"]:
        print(f"harness infer: warning: {summary['n_unknowns']} unknowns > {summary['n_equations']} equations: "
              "even exact stresses do not pin these forces (many force sets fit equally well)", file=sys.stderr)
    if summary.get("identified") is False:
        spread = (summary.get("spread") or {}).get("f_e")
        print(f"harness infer: warning: the optimum does not pin the forces (the {result.settings.selection} point of "
              f"the optimal set is reported" + (f"; f_e moves by {spread:.3g} to the other one)" if spread is not None
                                                else ")"), file=sys.stderr)
    if args.out is not None:
        forces_table(ds, result.forces_n).to_csv(out, index=False)
        summary["forces_csv"] = str(args.out.resolve())
        print(f"harness infer: wrote {ds.n_contacts} contact forces (N, on p by q) to {args.out.resolve()}",
              file=sys.stderr)
    if args.export is not None:
        from ..report.export import export_evaluation, export_network

        paths = (export_network(args.export, ds, result.forces_n, result.stress_pa) if result.evaluation is None
                 else export_evaluation(args.export, result.evaluation))
        summary["export"] = {k: str(v.resolve()) for k, v in paths.items()}
        print(f"harness infer: wrote {', '.join(v.name for v in paths.values())} to {args.export.resolve()}",
              file=sys.stderr)
    if args.json:
        json.dump(jsonable(summary), sys.stdout, indent=2)
        print()
    else:
        keys = ("status", "f_e", "theta_e_deg", "zeroed_fraction", "identified", "identified_by", "certified",
                "solve_seconds", "n_equations", "n_unknowns")
        for k in keys:
            if k in summary:
                print(f"{k}: {summary[k]}")
    if result.solution.status != "optimal":
        print(f"harness infer: solver status {result.solution.status}", file=sys.stderr)
        return EXIT_INCOMPLETE
    return 0
