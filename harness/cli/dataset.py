"""``harness dataset``: list, inspect and build the ground-truth datasets."""

from __future__ import annotations

import argparse
import json
from pathlib import Path
from typing import TYPE_CHECKING

from ..paths import SHIPPED

from .flags import whole
from .progress import Bar
if TYPE_CHECKING:
    from ..data.dataset import Dataset


def dataset_info(ds: Dataset) -> dict:
    """The figures ``harness dataset info --json`` prints."""
    from ..mechanics.equilibrium import COORDINATION_DEFINITION, equilibrium_report
    from ..mechanics.operators import build_operators

    rep = equilibrium_report(ds) if ds.force_n is not None else None
    ops = build_operators(ds)
    loading = ds.meta.get("loading", {})
    return {
        "name": ds.meta.get("name"),
        "n_particles": ds.n_particles,
        "n_contacts": ds.n_contacts,
        "n_wall_contacts": int(ds.is_wall_contact.sum()),
        "n_rattlers": rep.n_rattlers if rep else None,
        "coordination": rep.coordination if rep else None,
        "coordination_definition": COORDINATION_DEFINITION,
        "equilibrium_residual": rep.equilibrium_residual if rep else None,
        "equilibrium_residual_definition": "|K_eq f_GT| / |K_st f_GT| (method-3 operators)",
        "max_force_residual": rep.max_force_residual if rep else None,
        "max_force_residual_definition": "max over particles with >= 2 contacts of |sum f| / <|f|>",
        "mean_force_n": rep.mean_force_n if rep else None,
        "geometry": loading.get("geometry"),
        "pressure_pa": loading.get("pressure_pa"),
        "youngs_modulus_pa": ds.meta.get("materials", {}).get("youngs_modulus_pa"),
        "n_equations": ops.n_equations,
        "n_unknowns": ops.n_unknowns,
        "n_unknowns_definition": "3 N_c force components (harness infer reduces a frictionless contact to its "
                                 "normal force, so it reports fewer)",
    }


def shipped_datasets(root: Path = SHIPPED) -> list[dict]:
    """The datasets under ``root`` (name, path, geometry, pressure, E, N), sorted by geometry, then
    numerically by N, size ratio, E and P (not as text, where E100 would come before E10)."""
    out = []
    for sidecar in sorted(root.glob("*/dataset.json")):
        meta = json.loads(sidecar.read_text())
        out.append({
            "name": sidecar.parent.name,
            "path": str(sidecar.parent),
            "geometry": meta["loading"]["geometry"],
            "pressure_pa": meta["loading"]["pressure_pa"],
            "youngs_modulus_pa": meta["materials"]["youngs_modulus_pa"],
            "n_particles": meta["provenance"]["dem_config"]["n_particles"],
            "size_ratio": meta["provenance"]["dem_config"]["size_ratio"],
            "equilibrium_residual": meta.get("equilibrium", {}).get("equilibrium_residual"),
        })
    return sorted(out, key=lambda r: (r["geometry"], r["n_particles"], r["size_ratio"], r["youngs_modulus_pa"],
                                      r["pressure_pa"], r["name"]))


def register(sub: argparse._SubParsersAction) -> None:
    ds = sub.add_parser("dataset", help="list, inspect and build ground-truth datasets",
                        description="List, inspect and build the ground-truth datasets.")
    dsub = ds.add_subparsers(dest="dataset_command", metavar="ACTION")
    lst = dsub.add_parser("list", help="the shipped datasets", description="List the shipped datasets.")
    lst.add_argument("--json", action="store_true", help="print a JSON list of objects")
    lst.add_argument("--root", type=Path, default=SHIPPED, help="folder of datasets (default: the shipped ones)")
    lst.set_defaults(func=_list)
    info = dsub.add_parser("info", help="counts, coordination and equilibrium of one dataset",
                           description="Print counts, coordination and equilibrium figures of a dataset.")
    info.add_argument("path", help="dataset folder or shipped dataset name")
    info.add_argument("--json", action="store_true", help="print a JSON object")
    info.set_defaults(func=_info)
    build = dsub.add_parser("build", help="run LIGGGHTS for the shipped datasets (cached)",
                            description="Run (or take from the cache) every LIGGGHTS run listed in "
                            "liggghts_inputs/datasets.toml and write its stages to datasets/.")
    build.add_argument("--out", type=Path, default=SHIPPED, help="datasets folder (default: the shipped datasets/)")
    build.add_argument("--jobs", type=whole(1), default=2, help="LIGGGHTS runs at once")
    build.add_argument("--only", help="only runs whose dataset names contain this text (no match: an error)")
    build.add_argument("--cache", type=Path, default=None,
                       help="LIGGGHTS run cache (default: $HARNESS_DEM_CACHE or ./runs)")
    build.add_argument("--rebuild", action="store_true", help="re-run runs whose datasets are already there")
    build.add_argument("--executor", choices=("process", "serial", "dask"), default="process",
                       help="how runs are spread (the scenario runner's executors; dask: --scheduler or a local "
                            "cluster of --jobs workers)")
    build.add_argument("--scheduler", metavar="ADDRESS", help="dask scheduler, e.g. tcp://HOST:8786 (workers must "
                       "see --out and --cache)")
    build.add_argument("--np", type=whole(1), default=1, dest="n_procs", help="MPI ranks of each LIGGGHTS run")
    build.set_defaults(func=_build)
    ds.set_defaults(func=lambda args: ds.print_help() or 2)


def _list(args: argparse.Namespace) -> int:
    rows = shipped_datasets(args.root)
    if args.json:
        print(json.dumps(rows, indent=2))
        return 0
    from ..dem.batch import LEFT_OUT_FILE, read_left_out

    if not rows:
        print(f"no datasets under {args.root}")
    for r in rows:
        print(f"{r['name']:<40} {r['geometry']:<9} P={r['pressure_pa'] / 1e6:<5g}MPa "
              f"E={r['youngs_modulus_pa'] / 1e9:<4g}GPa N={r['n_particles']:<5} "
              f"|K_eq f|/|K_st f|={r['equilibrium_residual']:.1e}")
    left_out = read_left_out(args.root)
    if left_out:
        print(f"\nleft out ({args.root / LEFT_OUT_FILE}):")
        for name, entry in left_out.items():
            print(f"  {name}: {entry['reason'].splitlines()[0]}")
    elif rows:
        print(f"\nleft out: none (no {LEFT_OUT_FILE} in {args.root}; it is written only when a listed run "
              "is never brought to rest)")
    return 0


def _info(args: argparse.Namespace) -> int:
    from ..io.readers import read_dataset

    info = dataset_info(read_dataset(args.path))
    if args.json:
        print(json.dumps(info, indent=2))
    else:
        for k, v in info.items():
            print(f"{k:<32} {v}")
    return 0


def _build(args: argparse.Namespace) -> int:
    from ..dem.batch import build_datasets
    from ..dem.runner import DEFAULT_CACHE

    with Bar(desc="DEM runs") as bar:
        results = build_datasets(args.out, cache_dir=args.cache or DEFAULT_CACHE, jobs=args.jobs, only=args.only,
                                 rebuild=args.rebuild, executor=args.executor, scheduler=args.scheduler,
                                 n_procs=args.n_procs, progress=bar)
    failed = {k: v for k, v in results.items() if v and v[0].startswith("FAILED")}
    if not results:
        print(f"nothing to build: every matching run is already in {args.out} (--rebuild re-runs them)")
    for label, names in results.items():
        print(f"{label}: {', '.join(names)}")
    return 1 if failed else 0
