"""``harness infer-measured``, ``harness export-measured`` and ``harness measured-validate``."""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

from ..errors import UserError
from .flags import real, whole
from .progress import Bar

INFER_HELP = """\
Infer the contact forces of a measured-data folder and estimate their errors without
ground truth (docs/measured_data.md describes the folder: particles, contacts, optional
walls tables as CSV or Parquet, and measured.toml with units and constants).

Writes into --out (default DIR/inferred): forces.csv, stresses.csv (every particle,
including those whose stress was missing), force_network.vtk (ParaView), estimate.json,
report.md with PNG figures. The estimates: A = stress-noise sd / |<tr sigma>|; the
regression f_e = a A, theta_e = b - c/(A + d) fitted on the DEM grid (the paper's form)
and the better-fitting form chosen on the same data; and a Monte-Carlo estimate (the
inferred forces taken as truth, seeded synthetic stress noise, inferred again) with
per-contact standard deviations of magnitude and direction. It then says which estimate
the DEM validation (harness measured-validate) found reliable at this A.
"""


def register(subparsers) -> None:
    p = subparsers.add_parser("infer-measured", help="infer forces of measured data, with error estimates",
                              description=INFER_HELP, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("folder", metavar="DIR", type=Path, help="measured-data folder")
    p.add_argument("--replicates", type=whole(0), default=20, metavar="N",
                   help="Monte-Carlo replicates (default 20; 0 skips the Monte-Carlo estimate)")
    p.add_argument("--seed", type=whole(0), default=0, metavar="S", help="seed of the Monte-Carlo noise (default 0)")
    p.add_argument("--out", type=Path, metavar="DIR", help="output folder (default DIR/inferred)")
    p.add_argument("--json", action="store_true",
                   help="print A, f_e_regression, theta_e_regression, f_e_montecarlo, theta_e_montecarlo, "
                        "f_e_regression_best, theta_e_regression_best, A_interval, recommendation, "
                        "n_particles, n_contacts, n_missing_stresses (and details) as JSON")
    p.add_argument("--no-progress", action="store_true", help="no progress bar")
    p.add_argument("--export", type=Path, metavar="DIR",
                   help="also write the force network for ParaView (particles.vtu, contacts.vtu) and OVITO "
                        "(particles.dump, contacts.dump) into DIR, lengths in the input's unit, with the "
                        "Monte-Carlo magnitude_sd_n and direction_sd_deg per contact")
    p.set_defaults(func=run_infer)

    e = subparsers.add_parser(
        "export-measured", help="write a ground-truth dataset in the measured-data format",
        description="Write a dataset (folder or shipped name) as a measured-data folder: forces removed, "
                    "optionally with stress noise and missing stresses added first (seeded).")
    e.add_argument("dataset", metavar="DATASET", help="dataset folder or shipped dataset name")
    e.add_argument("folder", metavar="DIR", type=Path, help="output folder")
    e.add_argument("--format", choices=("csv", "parquet"), default="csv", help="table format (default csv)")
    e.add_argument("--length-unit", default="m", help="length unit of the tables (default m)")
    e.add_argument("--stress-unit", default="Pa", help="stress unit of the tables and of E (default Pa)")
    e.add_argument("--stress-noise", type=real(0), default=0.0, metavar="SCALE",
                   help="add stress noise (sd E*1e-4 diagonal, E*5e-5 shear) x SCALE before writing")
    e.add_argument("--missing-stresses", type=real(0, hi=1), default=0.0, metavar="FRACTION",
                   help="blank the stresses of this fraction of particles")
    e.add_argument("--seed", type=whole(0), default=0, help="seed of the noise and of the missing stresses")
    e.set_defaults(func=run_export)

    v = subparsers.add_parser(
        "measured-validate", help="validate the error estimates on the shipped DEM datasets",
        description="Export shipped E x P datasets with noise as measured data, run the infer-measured "
                    "workflow, and compare its error estimates with the true errors; writes "
                    "results/measured_validation/ (table, figure, provenance, and recommendation.json: which "
                    "estimate to trust per band of A, which infer-measured prints) and rewrites the generated "
                    "summary in docs/measured_data.md. Uses the fit of results/fig17 (run `harness run fig17` "
                    "first) or, without it, its own cached fit.")
    v.add_argument("--replicates", type=whole(1), default=8, help="Monte-Carlo replicates per dataset (default 8)")
    v.add_argument("--refit", action="store_true",
                   help="recompute the regression on A from the shipped grid (else use the cached fit)")
    v.add_argument("--out", type=Path, default=None, help="output folder (default results/measured_validation)")
    v.add_argument("--sweep", metavar="DATASET", default=None,
                   help="validate on one dataset with the noise scaled so that A spans 1e-3..1e2 "
                        "(when the grid is not built); 'small80' is the 80-sphere packing of tests/data")
    v.add_argument("--workers", type=whole(1), default=None, help="processes (default: CPU count)")
    v.add_argument("--no-progress", action="store_true", help="no progress bar")
    v.set_defaults(func=run_validate)


def run_infer(args: argparse.Namespace) -> int:
    from tqdm import tqdm

    from ..files import jsonable
    from ..measured.outputs import write_outputs
    from ..measured.reader import read_measured
    from ..measured.workflow import run_measured

    if args.replicates < 0:
        raise UserError("--replicates must be >= 0")
    data = read_measured(args.folder)
    for w in data.warnings:
        print(f"warning: {w}", file=sys.stderr)
    bar = tqdm(total=args.replicates, desc="Monte-Carlo", unit="solve", file=sys.stderr,
               disable=args.no_progress or args.replicates == 0)
    try:
        res = run_measured(data, replicates=args.replicates, seed=args.seed, progress=bar.update)
    finally:
        bar.close()
    for w in res.warnings[len(data.warnings):]:
        print(f"warning: {w}", file=sys.stderr)
    out = args.out or (args.folder / "inferred")
    paths = write_outputs(res, out)
    if args.export is not None:
        from ..report.export import export_network

        mc = res.montecarlo
        extra = {} if mc is None else {"magnitude_sd_n": mc.magnitude_sd_n, "direction_sd_deg": mc.direction_sd_deg}
        exported = export_network(args.export, res.data.dataset, res.forces_n, res.inference.stress_pa,
                                  length_unit_m=res.data.config.length_unit_m, extra_contact_fields=extra)
        print(f"wrote {', '.join(v.name for v in exported.values())} to {args.export}", file=sys.stderr)
    summary = res.summary()
    if args.json:
        print(json.dumps(jsonable({**summary, "out": str(out)}), indent=2))
    else:
        def g(v):
            return "n/a" if v is None else f"{v:.3g}"
        print(f"{summary['n_particles']} particles, {summary['n_contacts']} contacts, "
              f"{summary['n_missing_stresses']} missing stresses; A = {g(summary['A'])} "
              f"(2 sigma: {g(summary['A_interval'][0])} to {g(summary['A_interval'][1])})")
        reg = res.regression
        best = {q: f", regression ({reg.chosen[q]}) {g(summary[f'{k}_regression_best'])}{u}"
                if reg is not None and reg.has_best else "" for q, k, u in (("f_e", "f_e", ""),
                                                                            ("theta_e_deg", "theta_e", " deg"))}
        print(f"f_e:     regression (paper, a A) {g(summary['f_e_regression'])}{best['f_e']}, "
              f"Monte-Carlo {g(summary['f_e_montecarlo'])}")
        print(f"theta_e: regression (paper) {g(summary['theta_e_regression'])} deg{best['theta_e_deg']}, "
              f"Monte-Carlo {g(summary['theta_e_montecarlo'])} deg")
        rec = summary["recommendation"]
        if rec is None:
            print("which to trust: no DEM validation covers this A (docs/measured_data.md, section 4)")
        else:
            print(f"which to trust (DEM validation, A in {rec['band']}):")
            for q in ("f_e", "theta_e"):
                if q in rec:
                    print(f"  {q}: {rec[q]['text']}")
        print(f"wrote {paths['report']} and {len(paths) - 1} other files in {out}")
    return 0


def run_export(args: argparse.Namespace) -> int:
    import numpy as np

    from ..data.perturbations import add_stress_noise, drop_stresses
    from ..io.readers import read_dataset, resolve_dataset
    from ..measured.export import export_measured

    path = resolve_dataset(args.dataset)
    ds = read_dataset(path)
    if args.stress_noise:
        if args.stress_noise < 0:
            raise UserError("--stress-noise must be >= 0")
        ds = add_stress_noise(ds, args.stress_noise, np.random.default_rng([args.seed, 0]))
    if args.missing_stresses:
        ds = drop_stresses(ds, args.missing_stresses, np.random.default_rng([args.seed, 1]))
    desc = (f"exported from {path.name} by harness export-measured: stress noise x {args.stress_noise:g}, "
            f"missing stresses {args.missing_stresses:g}, seed {args.seed}")
    out = export_measured(ds, args.folder, fmt=args.format, length_unit=args.length_unit,
                          stress_unit=args.stress_unit, description=desc)
    print(f"wrote {out}")
    return 0


def run_validate(args: argparse.Namespace) -> int:
    from ..measured.validation import run_validation

    with Bar(not args.no_progress, desc="measured validation") as bar:
        table = run_validation(out=args.out, replicates=args.replicates, refit=args.refit,
                               progress=bar, sweep_dataset=args.sweep, workers=args.workers)
    cols = [c for c in ("dataset", "A", "f_e_true", "f_e_reg_loo", "f_e_best_loo", "f_e_mc", "theta_e_true",
                        "theta_e_reg_loo", "theta_e_best_loo", "theta_e_mc", "coverage_2rmse") if c in table]
    print(table[cols].to_string(index=False, float_format=lambda v: f"{v:.3g}"))
    return 0
