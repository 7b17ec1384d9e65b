"""``harness bench`` (score methods on a suite, or check one against a baseline) and
``harness methods`` (list every registered method and solver)."""

from __future__ import annotations

import argparse
import json
import os
import sys
from pathlib import Path

from ..errors import EXIT_INCOMPLETE, EXIT_OK
from ..workers import DEFAULT_TIME_LIMIT_S
from .flags import real, whole, writable_folder
from .progress import Bar


def register(sub: argparse._SubParsersAction) -> None:
    b = sub.add_parser(
        "bench", help="score inference methods on a benchmark suite (and check against a baseline)",
        description="Run every --method on a suite (scenarios/suites/<name>.toml: datasets x error sources x "
        "replicates) through the cached, parallel point runner and write results/bench/<suite>/: scorecard "
        "(csv, md, json), a heat map and an error-vs-time figure. With --baseline, exit 1 when a cell moved "
        "beyond its replicate spread (or the solver-invariance floor: 1e-4 for fractions, 0.05 deg), naming "
        "what moved.")
    b.add_argument("--suite", default="smoke", help="suite name in scenarios/suites/ or a path (default: smoke)")
    b.add_argument("--method", dest="methods", action="append", default=[], metavar="NAME[(k=v, ...)]",
                   help="a registered method (harness methods), 'file.py:function' or 'module:function', with "
                   "optional settings, e.g. 'method3(lam=100)' (repeatable; default: the suite's reference)")
    b.add_argument("--baseline", type=Path, help="a stored scorecard.json (or its folder) to compare with")
    b.add_argument("--save-baseline", type=Path, metavar="PATH", help="also write the scorecard JSON here")
    b.add_argument("--out", type=Path, help="output folder (default: results/bench/<suite>)")
    b.add_argument("--json", action="store_true", help="print the scorecard as JSON")
    b.add_argument("--jobs", "-j", type=whole(1), default=os.cpu_count() or 1, help="points at once (default: all CPUs)")
    b.add_argument("--executor", choices=("process", "serial", "dask"), default="process",
                   help="a local process pool (default), this process, or a Dask cluster")
    b.add_argument("--scheduler", help="dask scheduler address (default: a local cluster)")
    b.add_argument("--cache-dir", type=Path, help="point cache (default: $HARNESS_CACHE_DIR or <repo>/.cache/points)")
    b.add_argument("--no-cache", action="store_true",
                   help="compute every point in this run (needed for a same-run speed comparison)")
    b.add_argument("--no-progress", action="store_true", help="no progress bar")
    b.add_argument("--time-limit", type=real(above=0), default=DEFAULT_TIME_LIMIT_S, metavar="S",
                   help=f"the longest one point may run, s; past it the point fails (default {DEFAULT_TIME_LIMIT_S:g})")
    b.set_defaults(func=_bench)

    m = sub.add_parser("methods", help="list the registered inference methods and solver back-ends",
                       description="Every method and solver: built-in, from an installed plugin's entry points "
                       "(groups harness.inference.methods, harness.solvers) or loaded from a file; whether it imports.")
    m.add_argument("--json", action="store_true", help="print a JSON list")
    m.add_argument("--all", action="store_true", help="also perturbations, metrics and dataset readers")
    m.set_defaults(func=_methods)


def _methods(args) -> int:
    from ..registry import ALL

    kinds = list(ALL) if args.all else ["method", "solver"]
    rows = []
    for kind in kinds:
        reg = ALL[kind]
        rows += [e.describe() for e in reg.entries()] + [b.describe() for b in reg.broken()]
    if args.json:
        print(json.dumps(rows, indent=2, default=str))
        return 0
    for kind in kinds:
        print(f"{kind}s:")
        for r in (r for r in rows if r["kind"] == kind):
            state = "" if r["imports"] else f"  DOES NOT IMPORT: {r['error']}"
            print(f"  {r['name']:<24} {r['origin']:<28} {r['version']:<12} {r['description'][:70]}{state}")
            if details := _parameters_text(r):
                print(f"  {'':<24} {details}")
    return 0


def _parameters_text(row: dict) -> str:
    """The declared parameters of a perturbation (with bounds, * = required, whether it draws
    random numbers) or the unit and direction of a metric, as one line; '' for the others."""
    if row["kind"] == "perturbation" and "params" in row:
        bounds = row.get("bounds") or {}
        parts = [p + ("*" if p in row.get("required", ()) else "")
                 + (f" in [{bounds[p][0]:g}, {bounds[p][1]:g}]" if p in bounds else "") for p in row["params"]]
        return (f"parameters: {', '.join(parts) or 'none'}{', **any' if row.get('accepts_any') else ''}"
                f" ({'draws random numbers' if row.get('draws') else 'deterministic'}; * required)")
    if row["kind"] == "metric" and "unit" in row:
        return f"unit {row['unit']}, better: {row.get('direction', 'lower')}"
    return ""


def _bench(args) -> int:
    from ..errors import UserError
    from ..files import atomic_folder, json_default
    from ..provenance import provenance
    from ..registry import METHODS
    from ..sweep.cache import PointCache, cache_dir
    from ..report.regenerate import DEFAULT_RESULTS
    from ..sweep.runner import run_points
    from ..bench import scorecard as sc
    from ..bench.suite import load_suite, parse_method, points, suite_scenario

    suite = load_suite(args.suite)
    methods = [parse_method(t) for t in (args.methods or [suite.reference])]
    if suite.reference not in {m.label for m in methods}:
        methods.append(parse_method(suite.reference))  # speed is a ratio to it, in the same run
    for m in methods:
        METHODS.get(m.name)  # an unknown or broken method is named before anything runs
    labels = [m.label for m in methods]
    if len(set(labels)) < len(labels):
        twice = sorted({x for x in labels if labels.count(x) > 1})
        raise UserError(f"--method: two methods are labelled {', '.join(twice)} (same file name in two folders, "
                        "or the same method twice); rename a file or give different settings")
    scenario = suite_scenario(suite, methods)
    pts = points(scenario)
    out = args.out or DEFAULT_RESULTS / "bench" / suite.name
    writable_folder(out.parent, "--out")  # before computing anything
    cache = PointCache(None if args.no_cache else cache_dir(args.cache_dir))
    heading = f"bench {suite.name} v{suite.version}: {len(methods)} method(s), "
    with Bar(not args.no_progress, unit="pt", heading=heading) as bar:
        summary = run_points(pts, cache, executor=args.executor, jobs=args.jobs, scheduler=args.scheduler,
                             on_plan=bar.plan, on_done=bar.done, time_limit_s=args.time_limit)
    tidy = sc.tidy_points(summary.records)
    card = sc.scorecard(tidy, suite.reference)
    card.update(suite={"name": suite.name, "version": suite.version, "title": suite.title, "file": str(suite.path)},
                methods={m.label: {"name": m.name, "settings": m.settings, "origin": METHODS.get(m.name).origin,
                                   "version": METHODS.get(m.name).version} for m in methods},
                time_from_this_run=bool(len(tidy)) and not bool(tidy["cached"].any()),
                provenance=provenance())
    with atomic_folder(out) as tmp:
        tidy.to_csv(tmp / "points.csv", index=False)
        (tmp / "scorecard.json").write_text(json.dumps(card, indent=2, default=json_default) + "\n")
        (tmp / "scorecard.md").write_text(sc.markdown(card, suite.title))
        _scorecard_csv(card).to_csv(tmp / "scorecard.csv", index=False)
        sc.figures(card, tmp)
    if args.save_baseline:
        from ..files import atomic_write_text
        atomic_write_text(args.save_baseline, json.dumps(card, indent=2, default=json_default) + "\n")
    code = 0
    if args.baseline:
        base = sc.load_scorecard(args.baseline)
        same_run = bool(card["time_from_this_run"] and base.get("time_from_this_run"))
        moves, notes = sc.compare(card, base, check_time=same_run)
        if not same_run:
            notes.append("speed not compared: points came from the cache here or in the baseline, so the time "
                         "ratios mix runs (use --no-cache on both for a same-run speed check)")
        for n in notes:
            print(f"note: {n}", file=sys.stderr)
        worse = [m for m in moves if m.worse]
        for m in moves:
            print(m.line(), file=sys.stderr)
        better = sum(m.verdict == "better" for m in moves)
        print(f"bench vs {args.baseline}: {len(worse)} worse, {better} better, "
              f"{len(moves) - len(worse) - better} changed (no direction) cell(s)", file=sys.stderr)
        code = 1 if worse else 0
    if args.json:
        print(json.dumps(card, indent=2, default=json_default))
    else:
        print(f"wrote {out}/ (scorecard.md, scorecard.csv, scorecard.json, heatmap.png, error_vs_time.png)")
        for label, t in card["totals"].items():
            print(f"  {label:<30} f_e {t['f_e']:.4g}  theta_e {t['theta_e_deg']:.3g} deg  zeroed "
                  f"{t['zeroed_fraction']:.3g}  failed {t['failed']}/{t['n_points']}  time x{t['time_ratio_to_reference']:.3g}")
    incomplete = [m for m, t in card["totals"].items() if t["failed"]]
    for m in incomplete:
        t = card["totals"][m]
        print(f"bench: {m}: {t['failed']} of {t['n_points']} point(s) failed or not optimal", file=sys.stderr)
    return code or (EXIT_INCOMPLETE if incomplete else EXIT_OK)


def _scorecard_csv(card):
    import pandas as pd

    rows = [{"method": m, "error": e, **{k: v for k, v in c.items() if k != "failures"}}
            for m, cells in card["cells"].items() for e, c in cells.items()]
    return pd.DataFrame(rows)
