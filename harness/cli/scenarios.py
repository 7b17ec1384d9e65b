"""``harness run`` / ``harness report`` / ``harness compare``: regenerate, document and check results."""

from __future__ import annotations

import argparse
import difflib
import json
import os
import sys
from pathlib import Path
from typing import TYPE_CHECKING

from ..errors import EXIT_INCOMPLETE, EXIT_OK, UserError
from ..workers import DEFAULT_TIME_LIMIT_S
from .flags import real, whole, writable_folder
from .progress import Bar
from ..paths import DEFAULT_RESULTS, DEFAULT_SCENARIOS

if TYPE_CHECKING:  # the sweep is imported when a command runs: `harness --help` stays fast
    from ..sweep.spec import Scenario


def _results_dir(args) -> Path:
    return Path(args.results_dir or os.environ.get("HARNESS_RESULTS_DIR") or DEFAULT_RESULTS)


def _common(p: argparse.ArgumentParser) -> None:
    p.add_argument("--results-dir", type=Path, default=None,
                   help="where results/<scenario>/ go (default: $HARNESS_RESULTS_DIR or <repo>/results)")
    p.add_argument("--scenarios-dir", type=Path, default=DEFAULT_SCENARIOS, help="folder of scenario files")


def _run_options(p: argparse.ArgumentParser) -> None:
    p.add_argument("--jobs", "-j", type=whole(1), default=os.cpu_count() or 1, help="points at once (default: all CPUs)")
    p.add_argument("--executor", choices=("process", "serial", "dask"), default="process",
                   help="where points run: a local process pool (default), this process, or a Dask cluster")
    p.add_argument("--scheduler", help="dask scheduler address (default: a local cluster of --jobs workers)")
    p.add_argument("--cache-dir", type=Path, default=None,
                   help="point cache (default: $HARNESS_CACHE_DIR or <repo>/.cache/points)")
    p.add_argument("--no-cache", action="store_true", help="recompute every point and store nothing")
    p.add_argument("--time-limit", type=real(above=0), default=DEFAULT_TIME_LIMIT_S, metavar="S",
                   help=f"the longest one point may run, s; past it the point fails (default {DEFAULT_TIME_LIMIT_S:g})")
    p.add_argument("--no-progress", action="store_true", help="no progress bar")
    p.add_argument("--set", dest="overrides", action="append", default=[], metavar="KEY=VALUE",
                   help="override a setting of every named scenario, e.g. --set inference.tol=1e-4 (repeatable; "
                   "keys: seed, replicates, inference.<field>, sweep.<axis>; a wrong key lists the allowed ones)")


def register(sub: argparse._SubParsersAction) -> None:
    run = sub.add_parser("run", help="run scenarios (tables and figures) into results/",
                         description="Expand each scenario's sweep into points, take finished points from the "
                         "cache, compute the others in parallel, and write results/<scenario>/.")
    run.add_argument("scenarios", nargs="*", help="scenario names (scenarios/<name>.toml) or paths")
    run.add_argument("--all", action="store_true", help="every scenario in --scenarios-dir")
    run.add_argument("--export-point", metavar="CASE",
                     help="run (or take from the cache) only the point of one scenario given by its labels, e.g. "
                          "'error=N, dataset_name=uniaxial_E1GPa_P0.1MPa, replicate=0' (replicate 0 unless given), "
                          "and write its force network for ParaView and OVITO into --export")
    run.add_argument("--export", type=Path, metavar="DIR", default=None,
                     help="folder of --export-point (default: export/<scenario>)")
    _common(run)
    _run_options(run)
    run.set_defaults(func=_run)

    rep = sub.add_parser("report", help="write results/README.md from the result folders",
                         description="Write results/README.md: every table and figure in the paper's order with "
                         "its settings, metric definitions, checks against the paper and timings.")
    _common(rep)
    rep.add_argument("--out", type=Path, default=None, help="default: <results-dir>/README.md")
    rep.set_defaults(func=_report)

    cmp_ = sub.add_parser(
        "compare", help="did it get worse? rank the metrics that moved from a baseline beyond their spread",
        description="Rerun the baseline's scenarios now (or read --fresh) and compare every cell with the "
        "baseline: what got worse (errors: lower is better), what got better, by how much, ranked; with --set, "
        "also the solve time of the changed settings over the unchanged ones, both timed in this run. "
        "Exit 0: nothing got worse; 1: something got worse, went missing or got slower; 2: nothing was "
        "compared (e.g. a mistyped --only name). The direction and the absolute floors are in "
        "harness/report/compare.py.")
    cmp_.add_argument("--baseline", type=Path, default=DEFAULT_RESULTS,
                      help="results folder to compare against (default: the committed results/)")
    cmp_.add_argument("--fresh", type=Path, default=None,
                      help="a results folder to compare; default: run the baseline's scenarios now into a "
                      "temporary folder (removed afterwards)")
    cmp_.add_argument("--only", nargs="+", metavar="SCENARIO", help="only these scenarios")
    cmp_.add_argument("--metrics", nargs="+", metavar="METRIC",
                      help="only these metrics (names or globs, e.g. f_e 'theta_e*' 'sigma_e_*')")
    cmp_.add_argument("--k", type=real(0), default=1.0, help="a move must exceed k replicate sd (default 1)")
    cmp_.add_argument("--rtol", type=real(0), default=1e-3,
                      help="... plus this fraction of the larger mean (default 1e-3), plus the metric's absolute floor")
    cmp_.add_argument("--top", type=whole(0), default=10, help="largest moves listed (default 10; 0: all)")
    cmp_.add_argument("--time-tol", type=real(0), default=0.5,
                      help="with --set: slower when the median same-run solve-time ratio exceeds 1 + this (default 0.5)")
    cmp_.add_argument("--no-timing", action="store_true",
                      help="with --set: do not rerun the unchanged settings for the same-run timing (uses the cache)")
    cmp_.add_argument("--scenarios-dir", type=Path, default=DEFAULT_SCENARIOS, help="folder of scenario files")
    _run_options(cmp_)
    cmp_.set_defaults(func=_compare)


def resolve_scenarios(names: list[str], all_: bool, folder: Path) -> list[Scenario]:
    from ..sweep.spec import find_scenarios, load_scenario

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
                raise UserError(f"no scenario {n!r} in {folder}" + _close(n, [p.stem for p in folder.glob("*.toml")]))
        elif not path.is_file():
            raise UserError(f"{path}: no such scenario file")
        out.append(load_scenario(path))
    return out


def _close(name: str, known: list[str]) -> str:
    """' (did you mean ...?); known: ...' for an unknown name."""
    close = difflib.get_close_matches(name, known, n=3, cutoff=0.5)
    return (f" (did you mean {', '.join(close)}?)" if close else "") + f"; known: {', '.join(sorted(known))}"


def with_overrides(scenarios: list[Scenario], args) -> list[Scenario]:
    """The scenarios with the --set overrides applied (validated against each)."""
    from ..sweep.overrides import apply_overrides, parse_assignment

    assignments = [parse_assignment(a) for a in args.overrides]
    return [apply_overrides(s, assignments) if s.kind == "sweep" else s for s in scenarios]


def execute_run(scenarios: list[Scenario], results_dir: Path, args, *, cache_folder: Path | None = None,
                where: str | None = None) -> tuple[int, object]:
    """Run the scenarios into results_dir with a progress bar. ``cache_folder``: use this point cache
    instead of the user's (an empty one computes, and so times, every point in this run);
    ``where``: how the message names results_dir (default: its path)."""
    from ..report.regenerate import run_scenarios
    from ..sweep.cache import PointCache, cache_dir

    writable_folder(results_dir, "--results-dir")  # before computing anything
    folder = cache_folder or (None if args.no_cache else cache_dir(args.cache_dir))
    cache = PointCache(folder)
    with Bar(not args.no_progress, unit="pt") as progress:
        regen = run_scenarios(scenarios, results_dir, cache, executor=args.executor, jobs=args.jobs,
                              scheduler=args.scheduler, on_plan=progress.plan, on_done=progress.done,
                              time_limit_s=args.time_limit)
    for name, reason in regen.skipped.items():
        print(f"skipped {name}: {reason}", file=sys.stderr)
    summary = regen.summary
    n_fail = len(summary.failures) if summary else 0
    print(f"wrote {len(regen.written)} scenario(s) to {where or results_dir} in {regen.wall_s:.1f} s"
          + (f"; {summary.n_computed} point(s) computed, {summary.n_cached} from cache" if summary else "")
          + (f"; {n_fail} FAILED" if n_fail else ""), file=sys.stderr)
    if summary:
        for rec in summary.failures:
            print(f"  failed: {rec.point.describe()}\n    {rec.outcome.get('error')}", file=sys.stderr)
    empty = regen.cells_without_optimal()
    for name, cells in empty.items():
        print(f"{name}: {len(cells)} cell(s) without an optimal point (no mean): {'; '.join(cells[:5])}"
              + (" ..." if len(cells) > 5 else ""), file=sys.stderr)
    for name, cells in regen.cells_without_optimal(known_answer=True).items():
        print(f"{name}: {len(cells)} cell(s) without an optimal point whose exact answer is known (the true "
              f"forces attain a pinned optimum; aggregate exact_f_e): {'; '.join(cells[:3])}"
              + (" ..." if len(cells) > 3 else ""), file=sys.stderr)
    if not regen.written:
        why = "; ".join(f"{k}: {v}" for k, v in regen.skipped.items()) or "no points"
        raise UserError(f"no scenario produced results ({why})")
    return (EXIT_INCOMPLETE if n_fail or regen.skipped or empty else EXIT_OK), regen


def _run(args) -> int:
    scenarios = with_overrides(resolve_scenarios(args.scenarios, args.all, args.scenarios_dir), args)
    if args.export_point is not None:
        return _export_point(scenarios, args)
    if args.overrides and not (args.results_dir or os.environ.get("HARNESS_RESULTS_DIR")):
        raise UserError("--set changes the settings: pass --results-dir DIR so that results/ keeps the results "
                        "of the scenario files as written")
    results_dir = _results_dir(args)
    code, regen = execute_run(scenarios, results_dir, args)
    if args.all:
        _write_run_all(results_dir, regen, args)
    return code


def _export_point(scenarios: list[Scenario], args) -> int:
    """harness run NAME --export-point CASE: one point, its force network into --export."""
    from ..report.export import export_point
    from ..sweep.cache import PointCache, cache_dir
    from ..sweep.point_result import decode_array
    from ..sweep.runner import run_points
    from ..sweep.spec import expand

    if len(scenarios) != 1:
        raise UserError(f"--export-point: name one scenario, not {len(scenarios)}")
    scenario = scenarios[0]
    if scenario.kind != "sweep" or scenario.evaluator != "inference":
        raise UserError(f"--export-point: {scenario.name} has no inferred forces to export "
                        f"(evaluator {scenario.evaluator!r})")
    point = select_point(expand(scenario), args.export_point, scenario.name)
    cache = PointCache(None if args.no_cache else cache_dir(args.cache_dir))
    (record,) = run_points([point], cache, executor="serial").records
    if not record.ok or "forces" not in record.outcome:
        raise UserError(f"--export-point: {point.describe()} failed: {record.outcome.get('error')}")
    out = args.export or Path("export") / scenario.name
    paths = export_point(out, point, decode_array(record.outcome["forces"]))
    print(f"{point.describe()} ({'from the cache' if record.cached else 'computed'}, {record.outcome['status']}):"
          f" wrote {', '.join(p.name for p in paths.values())} to {out}")
    return 0


def select_point(points: list, case: str, name: str):
    """The one point whose labels match ``case``: 'axis=value, axis=value' (a value may be the
    label's start up to a ':' or ',', e.g. error=N for 'N: stress noise'; replicate=N, default 0)."""
    import re

    axes = {k: list(dict.fromkeys(str(p.labels[k]) for p in points)) for k in (points[0].labels if points else {})}
    listing = "; ".join(f"{k} = {' | '.join(v)}" for k, v in axes.items())
    keys = "|".join(re.escape(k) for k in [*axes, "replicate"])
    wanted = {}
    for part in re.split(rf"[,;]\s*(?=(?:{keys})\s*=)", case.strip()):
        key, eq, value = part.partition("=")
        if not eq or key.strip() not in [*axes, "replicate"]:
            raise UserError(f"--export-point {case!r}: give axis=value pairs separated by commas; {name}'s axes: "
                            f"{listing}")
        wanted[key.strip()] = value.strip()
    replicate = wanted.pop("replicate", "0")

    def label_of(axis: str, text: str) -> str:
        exact = [v for v in axes[axis] if v == text or _same_number(v, text)]
        start = [v for v in axes[axis] if v.startswith(text) and v[len(text):len(text) + 1] in (":", ",", " ")]
        found = exact or start
        if len(found) != 1:
            raise UserError(f"--export-point: {axis} = {text!r} is {'ambiguous' if found else 'not a label'} in "
                            f"{name}; {axis} = {' | '.join(axes[axis])}")
        return found[0]

    chosen = {k: label_of(k, v) for k, v in wanted.items()}
    hits = [p for p in points if str(p.replicate) == replicate and all(str(p.labels[k]) == v for k, v in chosen.items())]
    if len(hits) != 1:
        open_axes = [k for k in axes if k not in chosen and len(axes[k]) > 1]
        why = "no point matches" if not hits else f"{len(hits)} points match (give {', '.join(open_axes)})"
        raise UserError(f"--export-point {case!r}: {why} in {name}; axes: {listing}; replicates 0.."
                        f"{max(p.replicate for p in points)}")
    return hits[0]


def _same_number(label: str, text: str) -> bool:
    try:
        return float(label) == float(text)
    except ValueError:
        return False


def _write_run_all(results_dir: Path, regen, args) -> None:
    """results/run_all.json: the wall time and counts of the last full regeneration."""
    from ..files import atomic_write_text
    from ..provenance import provenance

    s = regen.summary
    record = {"wall_s": regen.wall_s, "jobs": args.jobs, "executor": args.executor,
              "points_computed": s.n_computed if s else 0, "points_from_cache": s.n_cached if s else 0,
              "failed": len(s.failures) if s else 0, "scenarios": regen.written, "skipped": regen.skipped,
              "cpus": os.cpu_count(), **provenance()}
    try:
        atomic_write_text(results_dir / "run_all.json", json.dumps(record, indent=2, default=str) + "\n")
    except OSError as err:
        print(f"warning: {results_dir / 'run_all.json'}: not written ({err.strerror or err})", file=sys.stderr)


def regenerate_all(jobs: int = 2, results_dir: Path | None = None, scenarios_dir: Path = DEFAULT_SCENARIOS) -> int:
    """Run every scenario into results/, then write results/README.md (for ``harness regenerate``)."""
    from ..report.readme import write_report

    args = argparse.Namespace(jobs=jobs, executor="process", scheduler=None, cache_dir=None, no_cache=False,
                              no_progress=False, time_limit=DEFAULT_TIME_LIMIT_S)
    results_dir = Path(results_dir or os.environ.get("HARNESS_RESULTS_DIR") or DEFAULT_RESULTS)
    code, regen = execute_run(resolve_scenarios([], True, scenarios_dir), results_dir, args)
    _write_run_all(results_dir, regen, args)
    from ..report.force_networks import write_force_networks

    print(f"wrote {len(write_force_networks(results_dir / 'force_networks')['files'])} force-network figures")
    print(f"wrote {write_report(results_dir, scenarios_dir, results_dir / 'README.md')}")
    return code


def _report(args) -> int:
    from ..report.readme import write_report

    results_dir = _results_dir(args)
    out = write_report(results_dir, args.scenarios_dir, args.out or results_dir / "README.md")
    print(f"wrote {out}")
    return 0


def _compare(args) -> int:
    import dataclasses
    import tempfile

    from ..report.compare import compare_results, format_comparison, timing_ratios
    from ..sweep.overrides import describe, parse_assignment
    from ..sweep.spec import load_scenario

    baseline = args.baseline
    if not baseline.is_dir():
        raise UserError(f"{baseline}: no such baseline results folder")
    in_baseline = sorted(p.parent.name for p in baseline.glob("*/aggregate.csv"))
    if not in_baseline:
        raise UserError(f"{baseline}: no <scenario>/aggregate.csv in the baseline: nothing to compare")
    for n in args.only or []:
        if n not in in_baseline:
            raise UserError(f"--only {n}: not in the baseline {baseline}" + _close(n, in_baseline))
    names = args.only or in_baseline
    if args.fresh is not None:
        if args.overrides:
            raise UserError("--set needs a fresh run: drop --fresh")
        if not args.fresh.is_dir():
            raise UserError(f"{args.fresh}: no such results folder")
        cmp = compare_results(baseline, args.fresh, names, metrics=args.metrics, k=args.k, rtol=args.rtol)
        print(format_comparison(cmp, baseline=str(baseline), fresh=str(args.fresh), top=args.top,
                                timing_note="solve time: not compared (the two folders were timed in different "
                                "runs; absolute times are not comparable)"))
        return 1 if cmp.regression else 0
    missing_files = [n for n in names if not (args.scenarios_dir / f"{n}.toml").is_file()]
    if missing_files and args.only:
        raise UserError(f"no scenario file for {', '.join(missing_files)} in {args.scenarios_dir}")
    scenarios = with_overrides([load_scenario(args.scenarios_dir / f"{n}.toml") for n in names
                                if n not in missing_files], args)
    assignments = [parse_assignment(a) for a in args.overrides]
    # the reference of the same-run timing: every override but the inference settings (same cells)
    same_cells = argparse.Namespace(overrides=[a for a in args.overrides if not a.startswith("inference.")])
    timed = any(k.startswith("inference.") for k, _ in assignments) and not args.no_timing
    suffix = ".reference"
    with tempfile.TemporaryDirectory(prefix="harness-fresh-") as tmp:
        fresh = Path(tmp)
        run_list = scenarios
        if timed:  # the unchanged settings in the same pool, so both are timed under the same load
            reference = with_overrides([load_scenario(s.path) for s in scenarios], same_cells)
            run_list = scenarios + [dataclasses.replace(s, name=s.name + suffix) for s in reference]
        # timed: an empty point cache of its own, so that every point is computed (and timed) now
        execute_run(run_list, fresh, args, cache_folder=fresh / ".points" if timed else None,
                    where="a temporary folder (removed after the comparison)")
        subset = any(a.startswith("sweep.") for a in args.overrides)  # fewer cells on purpose
        cmp = compare_results(baseline, fresh, [s.name for s in scenarios], metrics=args.metrics, k=args.k,
                              rtol=args.rtol, subset=subset)
        cmp.missing += [f"{n}: no scenario file in {args.scenarios_dir}" for n in missing_files]
        timings = timing_ratios(fresh, fresh, [s.name for s in scenarios], suffix) if timed else []
        note = ("solve time: not compared (the baseline was timed in another run; with --set inference.<key>, "
                "the changed settings are timed against the unchanged ones in one run)")
        what = f"a run now{' with --set ' + describe(assignments) if assignments else ''}"
        print(format_comparison(cmp, baseline=str(baseline), fresh=what, top=args.top, timings=timings,
                                timing_note=note, time_tol=args.time_tol))
    slower = any(t.median > 1 + args.time_tol for t in timings)
    return 1 if cmp.regression or slower else 0
