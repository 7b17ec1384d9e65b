"""``harness regenerate``: the main job, every table and figure into results/, then the report."""

from __future__ import annotations

import argparse
import time

from .flags import whole
from ..paths import SHIPPED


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

            build_datasets(SHIPPED, jobs=args.jobs)
        else:
            print("Using the shipped ground-truth datasets (re-run LIGGGHTS with --rebuild-datasets).")
    else:
        print("LIGGGHTS is not installed here: working from the shipped ground-truth datasets "
              "(they were produced by LIGGGHTS 3.8.0 with this harness; see datasets/*/dataset.json).")
    print(f"{len(shipped_datasets())} shipped datasets in {SHIPPED}.")
    from .scenarios import regenerate_all

    code = regenerate_all(jobs=args.jobs)
    print(f"regenerate: done in {time.time() - started:.0f} s; see results/README.md")
    return code
