"""``harness run`` / ``harness report`` / ``harness compare``: regenerate, document and check results."""

from __future__ import annotations

import argparse
import json
import os
import sys
from pathlib import Path

from ..errors import UserError
from .cache import PointCache, cache_dir
from .regenerate import DEFAULT_RESULTS, DEFAULT_SCENARIOS, run_scenarios
from .spec import Scenario, find_scenarios, load_scenario


def _results_dir(args) -> Path:
    return Path(args.results_dir or os.environ.get("HARNESS_RESULTS_DIR") or DEFAULT_RESULTS)


def _common(p: argparse.ArgumentParser) -> None:
    p.add_argument("--results-dir", type=Path, default=None,
                   help="where results/<scenario>/ go (default: $HARNESS_RESULTS_DIR or <repo>/results)")
    p.add_argument("--scenarios-dir", type=Path, default=DEFAULT_SCENARIOS, help="folder of scenario files")


def _run_options(p: argparse.ArgumentParser) -> None:
    p.add_argument("--jobs", "-j", type=int, default=os.cpu_count() or 1, help="points at once (default: all CPUs)")
    p.add_argument("--executor", choices=("process", "serial", "dask"), default="process")
    p.add_argument("--scheduler", help="dask scheduler address (default: a local cluster of --jobs workers)")
    p.add_argument("--cache-dir", type=Path, default=None,
                   help="point cache (default: $HARNESS_CACHE_DIR or <repo>/.cache/points)")
    p.add_argument("--no-cache", action="store_true", help="recompute every point and store nothing")
    p.add_argument("--no-progress", action="store_true", help="no progress bar")


def register(sub: argparse._SubParsersAction) -> None:
    run = sub.add_parser("run", help="run scenarios (tables and figures) into results/",
                         description="Expand each scenario's sweep into points, take finished points from the "
                         "cache, compute the others in parallel, and write results/<scenario>/.")
    run.add_argument("scenarios", nargs="*", help="scenario names (scenarios/<name>.toml) or paths")
    run.add_argument("--all", action="store_true", help="every scenario in --scenarios-dir")
    _common(run)
    _run_options(run)
    run.set_defaults(func=_run)

    rep = sub.add_parser("report", help="write results/README.md from the result folders",
                         description="Write results/README.md: every table and figure in the paper's order with "
                         "its settings, metric definitions, checks against the paper and timings.")
    _common(rep)
    rep.add_argument("--out", type=Path, default=None, help="default: <results-dir>/README.md")
    rep.set_defaults(func=_report)

    cmp_ = sub.add_parser("compare", help="flag metrics that drifted from a baseline beyond their spread",
                          description="Compare fresh results with a baseline results folder; exit 1 on drift.")
    cmp_.add_argument("--baseline", type=Path, default=DEFAULT_RESULTS)
    cmp_.add_argument("--fresh", type=Path, default=None,
                      help="a results folder to compare; default: run the baseline's scenarios now into a temp folder")
    cmp_.add_argument("--only", nargs="*", help="only these scenarios")
    cmp_.add_argument("--k", type=float, default=1.0, help="drift threshold in replicate sd (default 1)")
    cmp_.add_argument("--rtol", type=float, default=1e-3, help="relative tolerance floor for spread-free metrics")
    cmp_.add_argument("--scenarios-dir", type=Path, default=DEFAULT_SCENARIOS)
    _run_options(cmp_)
    cmp_.set_defaults(func=_compare)


def resolve_scenarios(names: list[str], all_: bool, folder: Path) -> list[Scenario]:
    if all_:
        found = find_scenarios(folder)
        if not found:
            raise UserError(f"no scenario files (*.toml) in {folder}")
        return found
    if not names:
        raise UserError("name at least one scenario, or pass --all")
    out = []
    for n in names:
        path = Path(n)
        if not path.suffix:
            path = folder / f"{n}.toml"
            if not path.is_file():
                known = ", ".join(p.stem for p in sorted(folder.glob("*.toml"))[:12])
                raise UserError(f"no scenario {n!r} in {folder} (known: {known} ...)")
        out.append(load_scenario(path))
    return out


class _Progress:
    """tqdm bar over the points to compute (ETA included); silent when disabled."""

    def __init__(self, enabled: bool):
        self.enabled, self.bar = enabled, None

    def plan(self, n_cached: int, n_todo: int) -> None:
        print(f"{n_cached} point(s) from cache, {n_todo} to compute", file=sys.stderr)
        if self.enabled and n_todo:
            from tqdm import tqdm
            self.bar = tqdm(total=n_todo, unit="pt", dynamic_ncols=True, file=sys.stderr)

    def done(self, rec) -> None:
        if not rec.ok:
            msg = f"FAILED {rec.point.describe()}: {rec.outcome.get('error')}"
            (self.bar.write(msg, file=sys.stderr) if self.bar else print(msg, file=sys.stderr))
        if self.bar:
            self.bar.update(1)

    def close(self) -> None:
        if self.bar:
            self.bar.close()


def execute_run(scenarios: list[Scenario], results_dir: Path, args) -> tuple[int, object]:
    cache = PointCache(None if args.no_cache else cache_dir(args.cache_dir))
    progress = _Progress(not args.no_progress)
    try:
        regen = run_scenarios(scenarios, results_dir, cache, executor=args.executor, jobs=args.jobs,
                              scheduler=args.scheduler, on_plan=progress.plan, on_done=progress.done)
    finally:
        progress.close()
    for name, reason in regen.skipped.items():
        print(f"skipped {name}: {reason}", file=sys.stderr)
    summary = regen.summary
    n_fail = len(summary.failures) if summary else 0
    print(f"wrote {len(regen.written)} scenario(s) to {results_dir} in {regen.wall_s:.1f} s"
          + (f"; {summary.n_computed} point(s) computed, {summary.n_cached} from cache" if summary else "")
          + (f"; {n_fail} FAILED" if n_fail else ""), file=sys.stderr)
    if summary:
        for rec in summary.failures:
            print(f"  failed: {rec.point.describe()}\n    {rec.outcome.get('error')}", file=sys.stderr)
    return (1 if n_fail or regen.skipped else 0), regen


def _run(args) -> int:
    scenarios = resolve_scenarios(args.scenarios, args.all, args.scenarios_dir)
    results_dir = _results_dir(args)
    code, regen = execute_run(scenarios, results_dir, args)
    if args.all:
        _write_run_all(results_dir, regen, args)
    return code


def _write_run_all(results_dir: Path, regen, args) -> None:
    """results/run_all.json: the wall time and counts of the last full regeneration."""
    from ..provenance import provenance

    s = regen.summary
    record = {"wall_s": regen.wall_s, "jobs": args.jobs, "executor": args.executor,
              "points_computed": s.n_computed if s else 0, "points_from_cache": s.n_cached if s else 0,
              "failed": len(s.failures) if s else 0, "scenarios": regen.written, "skipped": regen.skipped,
              "cpus": os.cpu_count(), **provenance()}
    results_dir.mkdir(parents=True, exist_ok=True)
    (results_dir / "run_all.json").write_text(json.dumps(record, indent=2, default=str) + "\n")


def regenerate_all(jobs: int = 2, results_dir: Path | None = None, scenarios_dir: Path = DEFAULT_SCENARIOS) -> int:
    """Run every scenario into results/, then write results/README.md (for ``harness regenerate``)."""
    from .report import write_report

    args = argparse.Namespace(jobs=jobs, executor="process", scheduler=None, cache_dir=None, no_cache=False,
                              no_progress=False)
    results_dir = Path(results_dir or os.environ.get("HARNESS_RESULTS_DIR") or DEFAULT_RESULTS)
    code, regen = execute_run(resolve_scenarios([], True, scenarios_dir), results_dir, args)
    _write_run_all(results_dir, regen, args)
    print(f"wrote {write_report(results_dir, scenarios_dir, results_dir / 'README.md')}")
    return code


def _report(args) -> int:
    from .report import write_report

    results_dir = _results_dir(args)
    out = write_report(results_dir, args.scenarios_dir, args.out or results_dir / "README.md")
    print(f"wrote {out}")
    return 0


def _compare(args) -> int:
    import tempfile

    from .compare import compare_results, format_drift

    baseline = args.baseline
    if not baseline.is_dir():
        raise UserError(f"{baseline}: no such baseline results folder")
    names = args.only or sorted(p.parent.name for p in baseline.glob("*/aggregate.csv"))
    if args.fresh is None:
        fresh = Path(tempfile.mkdtemp(prefix="harness-fresh-"))
        scenarios = [load_scenario(args.scenarios_dir / f"{n}.toml") for n in names
                     if (args.scenarios_dir / f"{n}.toml").is_file()]
        execute_run(scenarios, fresh, args)
    else:
        fresh = args.fresh
    drifts, missing = compare_results(baseline, fresh, names, k=args.k, rtol=args.rtol)
    print(format_drift(drifts, missing, baseline, fresh))
    return 1 if drifts or missing else 0
