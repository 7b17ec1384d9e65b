"""results/README.md: every table and figure in the paper's order, with the settings that made it,
what each metric means and over what it is averaged, checks against the paper, and timings."""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd

from ..analysis.regression_fit import report_lines as regression_report_lines
from .published import write_comparison
from .published_markdown import (comparison_markdown, differences_markdown, section_frame, summary_markdown,
                                 verdict_counts)
from ..sweep.spec import Scenario, find_scenarios

#: meanings of report columns that are not registered metrics (those come from the registry)
EXTRA_MEANINGS: dict[str, str] = {"solve_time_s": "solver wall time of the point"}
AVERAGING = ("Per-contact errors average over the true contacts that took part in the inference "
             "(deleted contacts excluded, virtual contacts excluded and reported separately), normalised by "
             "<|f_GT|> over the same contacts. Cells show mean ± sd (ddof = 1) over replicates; replicates "
             "differ only in the random draws of the perturbation chain.")


def _meaning(metric: str) -> str:
    """What a metric measures and over what (its registered description, spec section 7)."""
    from ..inference.metrics import metric_facts

    try:
        return metric_facts(metric).description
    except KeyError:
        return EXTRA_MEANINGS.get(metric, "")


def _settings(s: Scenario) -> list[str]:
    lines = [f"- dataset: `{s.dataset}`" if s.dataset else ""]
    if s.sweep:
        lines.append("- sweep (crossed): " + "; ".join(f"`{k}` = {v}" for k, v in s.sweep.items()))
    for axis, cases in s.cases.items():
        lines.append(f"- cases `{axis}`: " + "; ".join(
            f"**{c['label']}**" + (f" ({', '.join(f'{k}={v}' for k, v in c.items() if k != 'label')})"
                                   if len(c) > 1 else "") for c in cases))
    chain = " → ".join(f"{st['step']}({', '.join(f'{k}={v}' for k, v in st.items() if k != 'step')})"
                       for st in s.chain) or "none"
    lines.append(f"- perturbation chain: {chain}")
    inf = ", ".join(f"{k}={v}" for k, v in s.settings.items()) or "defaults"
    lines.append(f"- inference: {inf} (defaults: method 3, j = 2, lambda = 1, sum of unsquared norms, "
                 "exact second-order cone, solver auto: the structured interior point ipm where it applies, "
                 "Clarabel otherwise)")
    lines.append(f"- replicates: {s.replicates}, seed: {s.seed}")
    return [x for x in lines if x]


def _load(folder: Path, name: str) -> Any:
    path = folder / name
    if not path.is_file():
        return None
    return json.loads(path.read_text()) if name.endswith(".json") else path.read_text()


def _published_lines(s: Scenario, comparison: pd.DataFrame | None) -> list[str]:
    """The section's published numbers beside the regenerated ones (paper tables: counts only,
    the table above carries them)."""
    if comparison is None:
        return []
    rows = section_frame(s, comparison)
    if rows.empty:
        return []
    out = [f"Published beside regenerated ({verdict_counts(rows)}; rule and every number in "
           "`published_comparison.csv`):", ""]
    if (s.outputs.get("table") or {}).get("published"):
        out[0] = (f"Published values are in the \"paper\" columns above ({verdict_counts(rows)}; rule and every "
                  "number in `published_comparison.csv`).")
        return out
    return out + [comparison_markdown(rows), ""]


def scenario_section(s: Scenario, folder: Path, comparison: pd.DataFrame | None = None) -> str:
    ref = f"{s.paper_ref}: " if s.paper_ref else ""
    out = [f"## {ref}{s.title}", "", f"Scenario file `scenarios/{s.path.name}`, results in `{s.name}/`.", ""]
    if s.description:
        out += [s.description, ""]
    out += _settings(s) + [""]
    prov = _load(folder, "provenance.json")
    if prov is None:
        return "\n".join(out + ["*Not regenerated yet* (`harness run " + s.name + "`).", ""])
    if s.kind == "dem":
        md = sorted(folder.glob("*.md"))
        for m in md:
            out += [m.read_text(), ""]
        for png in sorted(folder.glob("*.png")):
            out += [f"![{png.stem}]({s.name}/{png.name})", ""]
        return "\n".join(out + _published_lines(s, comparison))
    table = _load(folder, "table.md") or _load(folder, "aggregate.md")
    if table:
        if (s.outputs.get("table") or {}).get("layout") == "per_metric":
            out += ["f_e and the other fractions in percent, theta_e in degrees, as in the paper; a cell is "
                    "mean ± sd over the replicates whose solve was optimal and whose forces are not all zero; "
                    "`(k of n status excluded)` names the points left out (`k of n f ≡ 0`: a degenerate "
                    "optimum with every inferred force zero, counted, never averaged with the others), "
                    "`— (...)` a cell with none left, `(f ≡ 0)` a cell whose every optimum is degenerate (a "
                    "result, not a failure), `(n = k)` a metric defined on k of the averaged replicates only.", ""]
        out += [table, ""]
    out += _published_lines(s, comparison)
    shown = s.outputs.get("metrics") or ["f_e", "theta_e_deg"]
    if s.outputs.get("table", {}).get("metrics"):
        shown = s.outputs["table"]["metrics"]
    if "theta_e_deg" in shown and "zeroed_fraction" not in shown:
        shown = [*shown, "zeroed_fraction"]
    out += ["Metrics: " + "; ".join(f"`{m}`: {_meaning(m)}" for m in shown if _meaning(m)) + ".",
            AVERAGING, f"Full numbers: `{s.name}/aggregate.csv` (all metrics), `{s.name}/tidy.csv` (every point).", ""]
    if (folder / "figure.png").is_file():
        out += [f"![{s.paper_ref or s.name}]({s.name}/figure.png)", ""]
    extras = prov.get("extras", {})
    if "regression" in extras:
        out += regression_report_lines(extras["regression"])
    gauss = {k: v for k, v in extras.items() if k.endswith("_gaussian_sd")}
    for k, v in gauss.items():
        out.append(f"- zero-mean Gaussian fit of `{k[:-12]}`: sd = " + ", ".join(f"{g}: {x:.3g}" for g, x in v.items()))
    if gauss:
        out.append("")
    checks = _load(folder, "checks.json") or []
    for c in checks:
        verdict = ("agrees" if c["holds"] else "**CONTRADICTS**") if c["holds"] is not None else "not tested"
        out.append(f"- Paper (per spec): {c.get('paper', c['metric'] + ' ' + c['trend'])} — regenerated: "
                   f"{verdict} ({c['detail']}).")
    if checks:
        out.append("")
    run = prov.get("run", {})
    out.append(f"Points: {prov['n_points']} ({prov['n_from_cache']} from cache, {prov['n_failed']} failed); "
               f"compute time {prov['compute_s_total']:.1f} s; git {prov.get('git_commit', '?')[:12]}; "
               f"solvers {', '.join(prov.get('solvers', []))}; executor {run.get('executor')} × {run.get('jobs')}.")
    statuses = {k: v for k, v in prov.get("solver_status_counts", {}).items() if k != "optimal"}
    if statuses:
        out.append("- Solver status other than optimal (left out of every mean and fit, see `status` in "
                   "tidy.csv): " + ", ".join(f"{k}: {v}" for k, v in statuses.items()))
    for f in prov.get("failures", [])[:10]:
        out.append(f"- FAILED {f['point']}: {f['error']}")
    missing = sorted(run.get("missing_cells", {}).get(s.name, {}))
    if missing:
        out.append(f"- Left out, dataset not shipped ({len(missing)}): " + ", ".join(f"`{m}`" for m in missing))
    out.append("")
    return "\n".join(out)


def write_report(results_dir: Path, scenarios_dir: Path, out: Path) -> Path:
    """Write the report; returns its path."""
    scenarios = find_scenarios(scenarios_dir)
    _, comparison = write_comparison(results_dir, scenarios_dir)
    head = ["# Regenerated results", "",
            "Generated by `harness report` from the folders below; regenerate everything with "
            "`harness run --all` (points are cached in `.cache/points/`). Paper: K. Lee and R. C. Hurley, "
            "Phys. Rev. E 105, 064902 (2022). Where a regenerated trend disagrees with what the spec says "
            "the paper found, the section says **CONTRADICTS**.", ""]
    run_all = _load(results_dir, "run_all.json")
    if run_all:
        head += [f"Last `harness run --all`: {run_all['wall_s']:.0f} s wall time on {run_all.get('cpus')} CPU(s), "
                 f"executor {run_all['executor']} × {run_all['jobs']} ({run_all['points_computed']} points computed, "
                 f"{run_all['points_from_cache']} from cache, {run_all['failed']} failed), git "
                 f"{run_all.get('git_commit', '?')[:12]}.", ""]
        if run_all.get("skipped"):
            head += ["Skipped: " + "; ".join(f"{k} ({v})" for k, v in run_all["skipped"].items()), ""]
    head += summary_markdown(comparison, results_dir)
    cold, left_out = 0.0, {}
    for s in scenarios:
        p = _load(results_dir / s.name, "provenance.json")
        if p and "compute_s_total" in p:
            cold += p["compute_s_total"]
        if p and s.kind != "dem":
            n = sum(v for k, v in p.get("solver_status_counts", {}).items() if k not in ("optimal", "ok"))
            if n:
                left_out[s.name] = n
    head += [f"**Points not optimal** (left out of every mean and fit, shown in their cells; each cell and its "
             f"reason in [the last section](#points-not-optimal)): "
             f"{sum(left_out.values())}" + (" — " + ", ".join(f"{k}: {v}" for k, v in left_out.items())
                                            if left_out else "") + ".", ""]
    head += [f"Summed point compute time over all scenarios (cold cache, one core, shared points counted in "
             f"each scenario): {cold:.0f} s.", "", "## Contents", ""]
    head += [f"- [{s.paper_ref or s.name}: {s.title}](#{_anchor(s)})" for s in scenarios] + [""]
    body = [scenario_section(s, results_dir / s.name, comparison) for s in scenarios]
    body += [published_differences_section(results_dir, comparison), not_optimal_section(scenarios, results_dir),
             time_section(scenarios, results_dir)]
    body += force_networks_section(results_dir)
    out.parent.mkdir(parents=True, exist_ok=True)
    out.write_text("\n".join(head + body))
    return out


def force_networks_section(results_dir: Path) -> list[str]:
    """The pictures of results/force_networks/ (harness force-networks), when they exist."""
    record = _load(results_dir / "force_networks", "provenance.json")
    if not record:
        return []
    cfg = record["config"]
    out = ["## Where the errors are: force networks", "",
           f"Each contact of a base packing as a line, coloured by the error of its inferred force magnitude "
           f"||f| - |f_GT|| / <|f_GT|> (one colour scale, up to {cfg['colour_max']:.3g}) and as wide as its "
           f"true force; method 3 under the paper's stress noise x {cfg['noise_scale']:g}, seed {cfg['seed']} "
           f"(`harness force-networks`; `harness infer NAME --stress-noise {cfg['noise_scale']:g} --seed "
           f"{cfg['seed']} --export DIR` writes the same network for ParaView and OVITO).", ""]
    for name in cfg["datasets"]:
        s = record["solves"][name]
        out += [f"![{name}: f_e {s['f_e']:.3f}, theta_e {s['theta_e_deg']:.1f} deg](force_networks/{name}.png)", ""]
    return out


def time_section(scenarios: list[Scenario], results_dir: Path) -> str:
    """Where the time goes: point compute time (``elapsed_s`` of tidy.csv, every attempt of
    the fallback chain included) per scenario and per method, norm and last attempt."""
    frames = []
    for s in scenarios:
        path = results_dir / s.name / "tidy.csv"
        if s.kind != "dem" and path.is_file():
            tidy = pd.read_csv(path, low_memory=False)
            if "elapsed_s" in tidy:
                frames.append(tidy.assign(scenario=s.name))
    if not frames:
        return ""
    tidy = pd.concat(frames, ignore_index=True)
    out = ["## Where the time goes", "",
           "Point compute time in seconds (one core each; points shared by several scenarios count in each).", ""]
    keys = [k for k in ("inference_method_name", "inference_norm", "solve_attempt") if k in tidy]
    for by, title in ((["scenario"], "scenario"), (keys, "method, norm j, attempt that ended the chain")):
        if not by:
            continue
        g = tidy.groupby(by, dropna=False)["elapsed_s"].agg(["count", "sum", "median"]).sort_values("sum",
                                                                                                ascending=False)
        out += [f"| {title} | points | total s | median s |", "|---|---:|---:|---:|"]
        out += [f"| {', '.join(map(str, k if isinstance(k, tuple) else (k,)))} | {int(r['count'])} | "
                f"{r['sum']:.0f} | {r['median']:.2f} |" for k, r in g.iterrows()] + [""]
    return "\n".join(out)


def not_optimal_section(scenarios: list[Scenario], results_dir: Path) -> str:
    """Every cell with points whose solve was not optimal, with the status and its reason."""
    out = ["## Points not optimal", "",
           "Each was tried with every attempt of the fallback chain (`harness/inference/attempts.py`: the "
           "caller's set-up, wider equilibration, block scaling, both, the aux formulation with QDLDL), or until "
           "the chain stopped because the objective's rounding error exceeds the tolerance of any gap at a feasible "
           "point's objective (`unsolvable` there: no optimum can be certified in double precision), and is "
           "left out of its cell's mean; `tidy.csv` has every point with its `status`.", ""]
    rows = []
    for s in scenarios:
        path = results_dir / s.name / "tidy.csv"
        if s.kind == "dem" or not path.is_file():
            continue
        tidy = pd.read_csv(path)
        bad = tidy[~tidy["status"].isin(["optimal", "ok"])]
        if bad.empty:
            continue
        axes = [a for a in s.axes if a in bad.columns]
        for key, g in bad.groupby(axes + ["status"], sort=False, dropna=False):
            key = key if isinstance(key, tuple) else (key,)
            cell = ", ".join(f"{a} = {v}" for a, v in zip(axes, key[:-1])) or "all"
            total = len(tidy[np.logical_and.reduce([tidy[a] == v for a, v in zip(axes, key[:-1])])]) if axes else len(tidy)
            rows.append(f"- `{s.name}` ({cell}): {len(g)} of {total} `{key[-1]}` — {_not_optimal_reason(g)}")
    return "\n".join(out + (rows or ["None."]) + [""])


def _not_optimal_reason(points: pd.DataFrame) -> str:
    chain = " ".join(points.get("chain", pd.Series(dtype=str)).astype(str))
    method = " ".join(points.get("inference_method_name", pd.Series(dtype=str)).astype(str))
    if "origin_shift" in chain and "method2" in method:
        return ("method 2 after the 1 km origin shift: its rows are ~1e6 apart, and no attempt reaches the optimum "
                "in double precision (with exact stresses the objective at f_GT is 6e-8 N m, every attempt ends "
                "between 1e-6 and 1.6e-5); an ill-conditioned method, not a failure of this solver alone")
    return "no attempt of the fallback chain reached an optimum"


def published_differences_section(results_dir: Path, comparison: pd.DataFrame) -> str:
    """The write-up of the experiments on the published numbers we do not match."""
    return differences_markdown(results_dir, comparison)


def _anchor(s: Scenario) -> str:
    text = f"{s.paper_ref}: {s.title}" if s.paper_ref else s.title
    return "".join(c for c in text.lower().replace(" ", "-") if c.isalnum() or c in "-_")
