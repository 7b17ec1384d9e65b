"""``harness regenerate``: the main job, every table and figure into results/, then the report."""

from __future__ import annotations

import argparse
import time
from pathlib import Path

from .flags import whole
from ..paths import DEFAULT_RESULTS, REPO, SHIPPED
from ..provenance import RESULT_FOLDERS, ResultFolder, folder_state
from .progress import Bar


def _duration(seconds: float) -> str:
    return f"{seconds:.0f} s" if seconds < 120 else f"{seconds / 60:.0f} min"


def left_out_lines(results: Path = DEFAULT_RESULTS, folders: tuple[ResultFolder, ...] = RESULT_FOLDERS,
                   root: Path = REPO) -> list[str]:
    """Per folder of RESULT_FOLDERS (the ones this command does not make): whether each of its
    records is fresh (made from the folder's current code hash) or stale (another hash, or
    none recorded), how long it took last time (or the declared estimate) and the command
    that remakes it."""
    out = []
    for folder in folders:
        states = folder_state(folder, results, root)
        verdict = "fresh" if all(s.fresh for s in states) else "STALE"
        out.append(f"  results/{folder.name}/: {verdict} (code hash now {states[0].current}; "
                   f"about {_duration(folder.minutes * 60)} to remake all of it)")
        for s in states:
            made = "fresh" if s.fresh else (f"stale: made from {s.recorded}" if s.recorded else "stale: no code hash")
            took = f"{_duration(s.seconds)} last time" if s.seconds is not None else "time not recorded"
            out.append(f"    {s.what.removeprefix(f'results/{folder.name}/')}: {made}, {took}; {s.record.command}")
    return out


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("regenerate", help="regenerate every table and figure into results/ (the main job)",
                       description="Regenerate every table and figure into results/ from the shipped ground-truth "
                       "datasets, then write results/README.md. With --rebuild-datasets, first re-run LIGGGHTS for "
                       "the shipped datasets (cached; long).")
    p.add_argument("--rebuild-datasets", action="store_true", help="re-run LIGGGHTS for datasets/ first")
    p.add_argument("--jobs", type=whole(1), default=2, help="parallel workers")
    p.set_defaults(func=_regenerate)


def _regenerate(args: argparse.Namespace) -> int:
    from .dataset import shipped_datasets
    from ..dem.runner import liggghts_available, liggghts_version

    started = time.time()
    if liggghts_available():
        print(f"LIGGGHTS found ({liggghts_version()}).")
        if args.rebuild_datasets:
            from ..dem.batch import build_datasets

            with Bar(desc="DEM runs") as bar:
                build_datasets(SHIPPED, jobs=args.jobs, progress=bar)
        else:
            print("Using the shipped ground-truth datasets (re-run LIGGGHTS with --rebuild-datasets).")
    else:
        print("LIGGGHTS is not installed here: working from the shipped ground-truth datasets "
              "(they were produced by LIGGGHTS 3.8.0 with this harness; see datasets/*/dataset.json).")
    print(f"{len(shipped_datasets())} shipped datasets in {SHIPPED}.")
    from .scenarios import regenerate_all

    code = regenerate_all(jobs=args.jobs)
    print(f"regenerate: done in {time.time() - started:.0f} s; see results/README.md")
    print("\n".join(["Not made by this command (harness.provenance.RESULT_FOLDERS):", *left_out_lines()]))
    return code
