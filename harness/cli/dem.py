"""``harness dem run``: run LIGGGHTS for a config and keep the accepted datasets."""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path
from typing import TYPE_CHECKING, Iterator

from .flags import real, whole
from .progress import Bar
from ..dem.config import GEOMETRIES

if TYPE_CHECKING:
    from ..dem.config import DemConfig


class _ProtocolNames:
    """The preparation protocols' names, read from harness.analysis.dem_protocols (pandas, scipy)
    only when ``dem protocols`` parses or prints its help: `harness --help` stays fast."""

    def _names(self) -> tuple[str, ...]:
        from ..analysis.dem_protocols import PROTOCOL_NAMES

        return PROTOCOL_NAMES

    def __iter__(self) -> Iterator[str]:
        return iter(self._names())

    def __contains__(self, name: object) -> bool:
        return name in self._names()


def register(sub: argparse._SubParsersAction) -> None:
    dem = sub.add_parser("dem", help="run LIGGGHTS compressions (ground truth)",
                         description="Run LIGGGHTS compressions that produce ground-truth datasets.")
    dsub = dem.add_subparsers(dest="dem_command", metavar="ACTION")
    run = dsub.add_parser(
        "run", help="render the deck, run LIGGGHTS, accept or retry, cache the datasets",
        description="Render the compression deck from a config, run LIGGGHTS, check static equilibrium on "
        "the dumps (relax longer, then retry with another seed when it is not met) and cache the accepted "
        "datasets under a key hashed from the config, the templates and the LIGGGHTS version.")
    run.add_argument("--config", type=Path, help="TOML file of DemConfig fields (a [dem] table or top level)")
    run.add_argument("--geometry", choices=GEOMETRIES,
                     help="uniaxial (one servo wall) or triaxial (three); default: the config's (uniaxial)")
    run.add_argument("--pressure", type=real(above=0), nargs="+", metavar="PA", help="target pressure(s), Pa, in stages")
    run.add_argument("--n-particles", type=whole(1), metavar="N", help="number of spheres (default 591, the paper's)")
    run.add_argument("--youngs-modulus", type=real(above=0), metavar="PA", help="Young's modulus E, Pa (default 1e9)")
    run.add_argument("--size-ratio", type=real(above=0), help="bidisperse radius ratio (1 = monodisperse)")
    run.add_argument("--box-edge", type=real(above=0), metavar="M", help="edge of the initial cubic box, m (default 0.01)")
    run.add_argument("--seed", type=whole(0), help="seed of the particle insertion (a retry adds 1)")
    run.add_argument("--np", type=whole(1), default=1, dest="n_procs", help="MPI ranks (mpirun -np N)")
    run.add_argument("--timeout", type=real(above=0), default=3600.0, metavar="S", help="per LIGGGHTS attempt")
    run.add_argument("--attempts", type=whole(1), default=3, help="relax-longer and reseeded retries in all")
    run.add_argument("--cache", type=Path, default=None,
                     help="run cache folder: a run lands in <cache>/<key>/, its datasets in stage<k>/ "
                     "(default: $HARNESS_DEM_CACHE or ./runs)")
    run.add_argument("--save", type=Path, nargs="*", metavar="DIR",
                     help="also copy each stage's dataset to these folders (one per pressure)")
    run.add_argument("--json", action="store_true", help="print a JSON summary")
    run.add_argument("--no-progress", action="store_true",
                     help="no progress bar (none either when stderr is not a terminal, e.g. a log file)")
    run.set_defaults(func=_run)
    prot = dsub.add_parser(
        "protocols", help="compare preparation protocols on Table IV and f_e/theta_e (issue 13)",
        description="Run LIGGGHTS for every (protocol, geometry, seed) at 0.1, 0.5 and 1 MPa (E = 1 GPa, 591 "
        "spheres; cached), measure the Table IV figures, equilibrium and cost of each state and f_e, theta_e "
        "under stress noise x1 at 0.1 MPa, and write the comparison with the paper to --out. The baseline at "
        "seed 1 is read from the shipped datasets (the default config, a deck with the same dynamics).")
    prot.add_argument("--protocols", nargs="+", choices=_ProtocolNames(), default=None, metavar="PROTOCOL",
                      help="preparation protocols to compare, of %(choices)s (default: all)")
    prot.add_argument("--geometries", nargs="+", choices=GEOMETRIES, default=list(GEOMETRIES),
                      help="geometries (default: both)")
    prot.add_argument("--seeds", nargs="+", type=whole(0), default=[1], help="DEM seeds")
    prot.add_argument("--noise-seeds", nargs="+", type=whole(0), default=[0, 1, 2], help="stress-noise seeds")
    prot.add_argument("--jobs", type=whole(1), default=2, help="LIGGGHTS runs at once")
    prot.add_argument("--executor", choices=("process", "serial", "dask"), default="process",
                      help="where the runs go: a local process pool (default), this process, or a Dask cluster")
    prot.add_argument("--scheduler", metavar="ADDRESS", help="dask scheduler address")
    prot.add_argument("--np", type=whole(1), default=1, dest="n_procs", help="MPI ranks of each LIGGGHTS run")
    prot.add_argument("--cache", type=Path, default=None, help="run cache (default ./runs)")
    prot.add_argument("--cached-only", action="store_true", help="start no LIGGGHTS run; report what is cached")
    prot.add_argument("--out", type=Path, default=Path("results/dem_protocols"),
                      help="folder of the comparison (default results/dem_protocols)")
    prot.set_defaults(func=_protocols)
    dem.set_defaults(func=lambda args: dem.print_help() or 2)


def config_from_args(args: argparse.Namespace) -> DemConfig:
    from ..dem.config import DemConfig

    cfg = DemConfig.from_toml(args.config) if args.config else DemConfig()
    changes = {"geometry": args.geometry, "n_particles": args.n_particles,
               "youngs_modulus_pa": args.youngs_modulus, "size_ratio": args.size_ratio,
               "box_edge_m": args.box_edge, "seed": args.seed,
               "pressures_pa": tuple(args.pressure) if args.pressure else None}
    return DemConfig.from_dict({**cfg.to_dict(), **{k: v for k, v in changes.items() if v is not None}})


def _run(args: argparse.Namespace) -> int:
    from ..errors import UserError
    from ..dem.runner import DEFAULT_CACHE, run_dem

    cfg = config_from_args(args)
    shown = not (args.json or args.no_progress) and sys.stderr.isatty()
    with Bar(shown, desc=f"DEM {cfg.geometry}", unit="stage", leave=False) as bar:
        result = run_dem(cfg, cache_dir=args.cache or DEFAULT_CACHE, n_procs=args.n_procs,
                         timeout_s=args.timeout, max_attempts=args.attempts, progress=bar)
    if args.save:
        if len(args.save) != len(result.datasets):
            raise UserError(f"--save got {len(args.save)} folders for {len(result.datasets)} stages")
        for ds, path in zip(result.datasets, args.save):
            ds.replace(meta={**ds.meta, "name": path.name}).save(path)
    summary = {
        "folder": str(result.folder), "cached": result.cached, "attempts": len(result.attempts),
        "stages": [{"pressure_pa": ds.meta["loading"]["pressure_pa"],
                    "dataset": str(result.folder / f"stage{ds.meta['loading']['stage']}"),
                    "n_particles": ds.n_particles,
                    "n_contacts": ds.n_contacts, **{k: ds.meta["equilibrium"][k] for k in
                                                    ("equilibrium_residual", "max_force_residual", "n_rattlers")}}
                   for ds in result.datasets],
    }
    if args.json:
        print(json.dumps(summary, indent=2))
    else:
        state = "cached" if result.cached else f"accepted after {len(result.attempts)} attempt(s)"
        print(f"{cfg.geometry} run {state}: {result.folder}")
        for st in summary["stages"]:
            print(f"  {st['pressure_pa']:.3g} Pa: {st['dataset']}\n"
                  f"    {st['n_particles']} particles, {st['n_contacts']} contacts, "
                  f"|K_eq f|/|K_st f| = {st['equilibrium_residual']:.2e}, rattlers {st['n_rattlers']}")
        for s, why in sorted(result.missing.items()):
            print(f"  stage {s} left out: {why}")
        print("each stage folder is a dataset: harness dataset info FOLDER, harness infer FOLDER")
    return 0


def _protocols(args: argparse.Namespace) -> int:
    import shlex
    import time

    from .dataset import SHIPPED
    from ..errors import EXIT_INCOMPLETE, EXIT_OK
    from ..analysis.dem_protocols import collect, incomplete, run_study, study_code_hash, write_report
    from ..dem.runner import DEFAULT_CACHE

    started, made_from = time.perf_counter(), study_code_hash()
    with Bar(desc="DEM protocol runs") as bar:
        runs = run_study(args.protocols or list(_ProtocolNames()), args.geometries, args.seeds,
                         cache_dir=args.cache or DEFAULT_CACHE, shipped=SHIPPED, jobs=args.jobs,
                         executor=args.executor, scheduler=args.scheduler, n_procs=args.n_procs,
                         noise_seeds=args.noise_seeds, cached_only=args.cached_only, progress=bar)
    frame = collect(runs)
    command = "harness " + " ".join(shlex.quote(a) for a in sys.argv[1:])
    out = write_report(frame, runs, args.out, command, code_hash=made_from, seconds=time.perf_counter() - started)
    print(f"{len(frame)} states from {sum(r.get('ok', False) for r in runs)} runs -> {out / 'README.md'}")
    lacking = incomplete(runs, frame)
    for line in lacking:
        print(f"  {line}", file=sys.stderr)
    return EXIT_INCOMPLETE if lacking else EXIT_OK
