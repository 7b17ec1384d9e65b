"""``harness regenerate``: the main job, every table and figure into results/, then the report."""

from __future__ import annotations

import argparse
import re
import time
from pathlib import Path

from .flags import whole
from ..paths import DEFAULT_RESULTS, SHIPPED
from .progress import Bar

#: result folders this command does not make: (folder, the command that does, the file that
#: records the git commit it was made at)
LEFT_OUT = (
    ("measured_validation", "harness measured-validate", "validation_provenance.json"),
    ("dem_protocols", "harness dem protocols (runs LIGGGHTS; --cached-only reports the cached runs)", "runs.json"),
    ("inference_scaling", "python -m tests.benchmarks.scaling / .compare / .sweep_reuse (its README.md "
     "names the arguments)", "provenance.json"),
)


def left_out_lines(results: Path = DEFAULT_RESULTS) -> list[str]:
    """One line per folder of LEFT_OUT: the command that makes it and the git commit(s) it
    records (the folder's code may be older than this checkout's)."""
    out = []
    for folder, command, record in LEFT_OUT:
        path = results / folder / record
        commits = sorted(set(re.findall(r'"git_commit": "([0-9a-f]{7,40})', path.read_text()))) if path.is_file() else []
        made = f"made at git {', '.join(c[:12] for c in commits)}" if commits else "no recorded commit"
        out.append(f"  results/{folder}/: not regenerated here ({made}); made by {command}")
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
    print("\n".join(["Left as they are:", *left_out_lines()]))
    return code
