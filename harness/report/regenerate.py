"""Regenerate the result folders of a list of scenarios (all their points in one pooled run)."""

from __future__ import annotations

import datetime
import importlib
import json
import logging
import math
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path


from ..errors import UserError
from ..paths import DEFAULT_RESULTS, DEFAULT_SCENARIOS  # noqa: F401 -- the defaults of run_scenarios
from ..sweep.cache import PointCache
from .outputs import OPTIMAL, write_outputs
from ..sweep.runner import PointRecord, RunSummary, run_points
from ..sweep.spec import Scenario, expand
from ..workers import DEFAULT_TIME_LIMIT_S

log = logging.getLogger(__name__)



@dataclass
class Regeneration:
    summary: RunSummary | None
    written: list[str] = field(default_factory=list)
    skipped: dict[str, str] = field(default_factory=dict)
    #: scenario -> {dataset name: reason} for cells left out because their dataset is missing
    missing_cells: dict[str, dict[str, str]] = field(default_factory=dict)
    wall_s: float = 0.0

    def cells_without_optimal(self, *, known_answer: bool = False) -> dict[str, list[str]]:
        """scenario -> the cells (their labels) none of whose points is optimal (failed or not
        optimal): their means are empty (aggregate n = 0). ``known_answer`` False: only those
        where some point's exact answer is unknown too; True: only those where every point
        has one (certified and pinned: the method's answer is known without a solve, the
        solver's failure is a finding, not a missing result)."""
        cells: dict[tuple[str, str], tuple[bool, bool]] = {}
        for rec in self.summary.records if self.summary else []:
            cell = (rec.point.scenario, ", ".join(f"{k}={v}" for k, v in rec.point.labels.items()))
            good = rec.ok and rec.outcome.get("status") in OPTIMAL
            exact = rec.ok and math.isfinite(float(rec.outcome.get("metrics", {}).get("exact_f_e", math.nan)))
            any_good, all_exact = cells.get(cell, (False, True))
            cells[cell] = (any_good or good, all_exact and exact)
        out: dict[str, list[str]] = {}
        for (name, labels), (good, exact) in cells.items():
            if not good and exact == known_answer:
                out.setdefault(name, []).append(labels or "(the only cell)")
        return out


def run_dem_scenario(scenario: Scenario, out_dir: Path) -> str | None:
    """Call the lead's DEM-statistics entry point; return a reason when it is not available."""
    try:
        module = importlib.import_module("harness.analysis.dem_statistics")
    except ModuleNotFoundError as err:
        return f"harness.analysis.dem_statistics is not available yet ({err})"
    run = getattr(module, "run", None)
    if run is None:
        return "harness.analysis.dem_statistics has no run(name, out_dir) yet"
    out_dir.mkdir(parents=True, exist_ok=True)
    try:
        run(scenario.raw.get("dem_name", scenario.name), out_dir)
    except Exception as err:  # noqa: BLE001 -- one missing table must not stop the others
        log.debug("DEM statistics %s failed", scenario.name, exc_info=True)
        return f"failed: {type(err).__name__}: {err}"
    return None


def run_scenarios(scenarios: list[Scenario], results_dir: Path, cache: PointCache, *, executor: str = "process",
                  jobs: int = 1, scheduler: str | None = None, on_plan: Callable[[int, int], None] | None = None,
                  on_done: Callable[[PointRecord], None] | None = None,
                  time_limit_s: float | None = DEFAULT_TIME_LIMIT_S) -> Regeneration:
    """Run every inference point of ``scenarios`` together, then write each scenario's outputs."""
    t0 = time.perf_counter()
    started = datetime.datetime.now(datetime.timezone.utc).isoformat(timespec="seconds")
    out = Regeneration(summary=None)
    inference = [s for s in scenarios if s.kind == "sweep"]
    points_of: dict[str, list] = {}
    for s in inference:
        missing: dict[str, str] = {}
        try:
            points = expand(s, missing=missing)
        except UserError as err:
            out.skipped[s.name] = str(err)
            log.warning("skipping %s: %s", s.name, err)
            continue
        if missing:  # e.g. a dataset not built: the cells that have one still run
            out.missing_cells[s.name] = missing
            log.warning("%s: %d dataset(s) missing, their cells left out", s.name, len(missing))
        if points:
            points_of[s.name] = points
        else:
            out.skipped[s.name] = "no dataset of the scenario exists: " + "; ".join(sorted(missing))
    all_points = [p for pts in points_of.values() for p in pts]
    if all_points:
        out.summary = run_points(all_points, cache, executor=executor, jobs=jobs, scheduler=scheduler,
                                 on_plan=on_plan, on_done=on_done, time_limit_s=time_limit_s)
    by_name: dict[str, list[PointRecord]] = {}
    for rec in (out.summary.records if out.summary else []):
        by_name.setdefault(rec.point.scenario, []).append(rec)
    run_info = {"run": {"started_utc": started, "executor": executor, "jobs": jobs,
                        "run_wall_s": None if out.summary is None else out.summary.wall_s,
                        "points_in_run": len(all_points),
                        "points_computed": out.summary.n_computed if out.summary else 0,
                        "scenarios_in_run": [s.name for s in scenarios],
                        "missing_cells": out.missing_cells}}
    for s in scenarios:
        folder = results_dir / s.name
        if s.name in out.skipped:
            continue
        if s.kind == "dem":
            t = time.perf_counter()
            reason = run_dem_scenario(s, folder)
            if reason:
                out.skipped[s.name] = reason
                log.warning("skipping %s: %s", s.name, reason)
            else:
                (folder / "provenance.json").parent.mkdir(parents=True, exist_ok=True)
                _write_dem_provenance(s, folder, time.perf_counter() - t)
                out.written.append(s.name)
            continue
        try:
            write_outputs(s, by_name.get(s.name, []), out.summary, folder, run_info)
        except Exception as err:  # noqa: BLE001 -- the points are cached; the other scenarios go on
            # a folder that cannot be written (read-only, full) is one line; anything else a bug: its traceback
            log.warning("writing %s failed: %s", s.name, err, exc_info=not isinstance(err, OSError))
            out.skipped[s.name] = f"writing the outputs failed: {type(err).__name__}: {err}"
            continue
        out.written.append(s.name)
    out.wall_s = time.perf_counter() - t0
    return out


def _write_dem_provenance(s: Scenario, folder: Path, wall_s: float) -> None:
    from ..provenance import provenance

    path = folder / "provenance.json"
    existing = json.loads(path.read_text()) if path.is_file() else {}
    existing.update({"scenario": s.name, "title": s.title, "paper_ref": s.paper_ref, "config": s.raw,
                     "wall_s": wall_s, **{k: v for k, v in provenance().items() if k not in existing}})
    path.write_text(json.dumps(existing, indent=2, default=str) + "\n")
