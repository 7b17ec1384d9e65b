"""Preparation protocols compared on the paper's six base states (Table IV) and on f_e, theta_e.

Each protocol is a set of DemConfig changes within the paper's description (Sec. III B).
A study runs every (protocol, geometry, seed) once through LIGGGHTS, keeps every dumped
stage whether or not it is at rest (a protocol that fails the acceptance is reported as
failing it, with its numbers), and caches each run under ``<cache>/<run key>/``.
"""

from __future__ import annotations

import functools
import json
import logging
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from ..data.conventions import von_mises
from ..data.dataset import Dataset
from ..paths import REFERENCE_DIR
from ..workers import Progress, execute
from ..mechanics.equilibrium import contacts_per_particle, equilibrium_report
from ..io.liggghts_dump import DumpFormatError
from ..io.liggghts_log import read_markers, read_thermo
from ..dem.config import GEOMETRIES, DemConfig
from ..dem.runner import GLOBAL_TOL, PARTICLE_TOL, DemRunError, assemble_run, run_attempt, run_key

log = logging.getLogger(__name__)

#: the paper's base states: E = 1 GPa, 591 spheres, 0.1, 0.5 and 1 MPa
BASE_PRESSURES_PA = (1e5, 5e5, 1e6)
STUDY_FILE = "study.json"


@dataclass(frozen=True)
class Protocol:
    """A preparation protocol: DemConfig changes from the default, and how it reads the paper."""

    name: str
    description: str
    changes: dict[str, Any] = field(default_factory=dict)
    #: each base pressure from its own fresh insertion instead of one packing loaded in stages
    direct: bool = False


PROTOCOLS = (
    Protocol("baseline", "today's default: loading in stages, weak viscous damping (1.5e-4 s) and spin "
             "zeroing until at rest, walls held while settling, dump"),
    Protocol("lubricated", "first stage compressed and relaxed with mu_pp = 0 (frictionless preparation), then "
             "mu_pp = 0.4 and relaxed again; later stages at mu_pp = 0.4", {"prep_friction_pp": 0.0}),
    Protocol("slow_walls", "servo wall speed limit 0.01 m/s instead of 0.1 m/s (10x slower approach and "
             "compression)", {"servo_vel_max_m_s": 0.01}),
    Protocol("contact_damping", "no fix viscous and no spin zeroing: only the contact damping of e = 0.1 "
             "dissipates; same rest criteria", {"damping_time_s": None}),
    Protocol("servo_snapshot", "contact damping only, dump 1,000 steps after the wall force (averaged over 10 "
             "steps) is within 1e-3 of the target, the servo still working: no rest criterion",
             {"damping_time_s": None, "snapshot": "servo", "force_tol": 1e-3, "settle_steps": 1000,
              "chunk_steps": 2000}),
    Protocol("direct", "0.5 and 1 MPa each compressed from its own fresh insertion (no loading in stages); "
             "0.1 MPa is the baseline's first stage, the same run", direct=True),
)
PROTOCOL_NAMES = tuple(p.name for p in PROTOCOLS)


def protocol(name: str) -> Protocol:
    from ..errors import UserError

    for p in PROTOCOLS:
        if p.name == name:
            return p
    raise UserError(f"unknown protocol {name!r}; known: {', '.join(PROTOCOL_NAMES)}")


def configs(proto: Protocol, geometry: str, seed: int) -> list[DemConfig]:
    """The LIGGGHTS runs of one protocol: one staged run, or one run per pressure above the first (direct)."""
    base = DemConfig(geometry=geometry, seed=seed, youngs_modulus_pa=1e9, **proto.changes)
    if proto.direct:
        return [base.with_(pressures_pa=(p,)) for p in BASE_PRESSURES_PA[1:]]
    return [base.with_(pressures_pa=BASE_PRESSURES_PA)]


def table_iv_row(ds: Dataset) -> dict[str, float]:
    """The Table IV figures of one packing (the definitions of harness.analysis.dem_statistics)."""
    f = np.linalg.norm(ds.force_n, axis=1)
    vm = von_mises(ds.stress_pa)
    counts = contacts_per_particle(ds)
    return {"std_normalised_force": float(np.std(f / f.mean())),
            "std_normalised_von_mises": float(np.std(vm / vm.mean())),
            "mean_coordination": float(counts.mean()), "n_rattlers": int(np.count_nonzero(counts < 2)),
            "n_contacts": ds.n_contacts}


def noise_errors(ds: Dataset, seeds: list[int], scale: float = 1.0) -> dict[str, Any]:
    """Mean and std over ``seeds`` of f_e and theta_e (deg) under stress noise x ``scale`` (method 3,
    the defaults of ``harness infer``), over the optimal solves only (a solve that is not optimal
    gives no number: ``n_optimal`` of ``noise_seeds``); ``pinned``: the optimum pins the forces
    of every one of them (False if one is not, None if untested); ``spread_f_e``: the largest
    f_e spread over an optimal set that does not pin them (0 when every one does)."""
    from ..inference import InferenceSettings, infer
    from ..data.perturbations import add_stress_noise

    fe, te, pinned, spread = [], [], [], [0.0]
    for s in seeds:
        noisy = add_stress_noise(ds, scale, np.random.default_rng(s))
        res = infer(noisy, InferenceSettings(), truth=ds, require_optimal=False)
        if not res.solution.ok:
            continue
        fe.append(res.force_errors["all"].f_e)
        te.append(res.force_errors["all"].theta_e)
        pinned.append(None if res.optimal_set is None else res.optimal_set.identified)
        if res.spread is not None and np.isfinite(res.spread.get("f_e", np.nan)):
            spread.append(res.spread["f_e"])
    stats = {"f_e": float(np.mean(fe)), "f_e_sd": float(np.std(fe)), "theta_e_deg": float(np.mean(te)),
             "theta_e_sd": float(np.std(te))} if fe else dict.fromkeys(("f_e", "f_e_sd", "theta_e_deg", "theta_e_sd"))
    return {**stats, "n_optimal": len(fe), "noise_seeds": list(seeds),
            "pinned": None if not pinned or None in pinned else all(pinned), "spread_f_e": float(max(spread))}


@functools.lru_cache(maxsize=1)
def study_code_hash() -> str:
    """The code hash of results/dem_protocols (harness.provenance) of the code this process has
    loaded: taken once, after importing what the measurements import lazily, so a study that
    runs for hours while the checkout is edited labels its cache entries with the code that
    measured them (a changed checkout then measures them again)."""
    from .. import inference  # noqa: F401  (loaded now: the measurements use it)
    from ..data import perturbations  # noqa: F401
    from ..provenance import code_hash

    return code_hash("dem_protocols")


def run_one(cfg: DemConfig, cache_dir: Path, *, n_procs: int = 1, timeout_s: float = 7200.0,
            noise_seeds: list[int] = (0, 1, 2), stopped_only: bool = False) -> dict[str, Any]:
    """One LIGGGHTS run of a protocol (cached): per stage, Table IV, equilibrium, cost, f_e and theta_e.

    A run that LIGGGHTS did not finish (an error, the timeout, or stopped by hand) keeps the
    stages it dumped, with the reason in ``stopped``. ``stopped_only``: run no LIGGGHTS, and
    report such a run's folder as it is (or raise DemRunError when there is none). A cached
    run measured by other harness code (its ``code_hash`` is not the current one of
    results/dem_protocols) is measured again from its dumps, without LIGGGHTS."""
    folder = cache_dir / run_key(cfg)
    done = folder / STUDY_FILE
    made_from = study_code_hash()
    cached = json.loads(done.read_text()) if done.is_file() else None
    if cached is not None and cached.get("code_hash") == made_from:
        return cached
    started = time.time()
    run_dir = folder / "attempt0"
    stopped = None
    if cached is not None:  # the same LIGGGHTS run, its dumps measured again
        stopped = cached["stopped"]
        if stopped is None:
            datasets, reports, reasons = assemble_run(run_dir, cfg)
    elif stopped_only:
        if not (run_dir / "screen.log").is_file():
            raise DemRunError(f"{run_dir}: no run to report")
        stopped = "stopped before the end (the study was reported with what it had dumped)"
    else:
        try:
            datasets, reports, reasons = run_attempt(cfg, run_dir, n_procs=n_procs, timeout_s=timeout_s)
        except DemRunError as err:
            stopped = str(err).splitlines()[0]
    if stopped is not None:
        datasets, reports, reasons = assemble_run(run_dir, cfg)
        last = _settled_unmarked(run_dir, cfg, len(datasets))
        if last is not None:
            datasets, reports, reasons = datasets + [last[0]], reports + [last[1]], reasons + [last[2]]
    try:
        total_steps = int(read_thermo(run_dir / "screen.log")["Step"].max())
    except DumpFormatError:  # a stopped run's log can end inside a thermo line
        if stopped is None:
            raise
        total_steps = max((int(ds.meta["loading"]["dump_timestep"]) for ds in datasets), default=0)
    markers = read_markers(run_dir / "screen.log")
    stages = []
    previous_step = 0
    for k, (ds, rep, reason) in enumerate(zip(datasets, reports, reasons)):
        step = int(ds.meta["loading"]["dump_timestep"])
        ds.save(folder / f"stage{k}")
        row = {"stage": k, "pressure_pa": cfg.pressures_pa[k], "accepted": reason is None, "reason": reason,
               "relaxed_in_deck": rep["relaxed_in_deck"], "equilibrium_residual": rep["equilibrium_residual"],
               "max_force_residual": rep["max_force_residual"], "dump_step": step,
               "stage_steps": step - previous_step, **table_iv_row(ds)}
        if cfg.pressures_pa[k] == BASE_PRESSURES_PA[0] and noise_seeds:
            row.update(noise_errors(ds, list(noise_seeds)))
        stages.append(row)
        previous_step = step
    wall = cached["wall_seconds"] if cached is not None else round(time.time() - started, 1)
    result = {"config": cfg.to_dict(), "run_key": run_key(cfg), "folder": str(folder), "stopped": stopped,
              "code_hash": made_from, "wall_seconds": wall, "total_steps": total_steps,
              "global_tol": GLOBAL_TOL, "particle_tol": PARTICLE_TOL,
              "not_dumped": [f"stage {k}" for k in range(len(datasets), len(cfg.pressures_pa))],
              "markers": [" ".join(m) for m in markers if m[0] != "INSERTED"],
              "provenance": datasets[0].meta["provenance"] if datasets else {}, "stages": stages}
    if not stopped_only:  # a folder reported as it is may still be running: cache only finished runs
        done.write_text(json.dumps(result, indent=1, default=float) + "\n")
    return result


def _settled_unmarked(run_dir: Path, cfg: DemConfig, k: int) -> tuple[Dataset, dict, str | None] | None:
    """Stage ``k`` of a stopped run whose settling run wrote both of its dump frames but whose
    DUMPED line (with the wall positions) was never printed: assembled with the wall levels read
    from the points of its wall contacts (which lie on the wall planes); None when incomplete."""
    from ..io.liggghts_dump import read_last_frame
    from ..dem.assemble import assemble_stage
    from ..dem.deck import WALLS, servo_walls, wall

    stage = run_dir / f"stage{k}"
    if k >= len(cfg.pressures_pa) or not (stage / "walls.dump").is_file() or \
            (stage / "walls.dump").read_text().count("ITEM: TIMESTEP") < 2:
        return None
    frame = read_last_frame(stage / "walls.dump")
    mesh = frame.column("c_wgl[7]").astype(int)
    points = frame.columns_of("c_wgl[1]", "c_wgl[2]", "c_wgl[3]")
    walls = {n: float(np.median(points[mesh == WALLS.index(n), wall(n).axis])) for n in servo_walls(cfg.geometry)}
    meta = {"materials": {"youngs_modulus_pa": cfg.youngs_modulus_pa}, "provenance": {"dem_config": cfg.to_dict()},
            "loading": {"geometry": cfg.geometry, "pressure_pa": cfg.pressures_pa[k], "stage": k,
                        "wall_positions_m": walls, "wall_positions_from": "wall contact points (no DUMPED line)"}}
    ds = assemble_stage(stage, cfg, walls, meta)
    report = {**equilibrium_report(ds).to_dict(), "relaxed_in_deck": None}
    ok = report["equilibrium_residual"] <= GLOBAL_TOL and report["max_force_residual"] <= PARTICLE_TOL
    reason = None if ok else f"stage {k} not at rest: |K_eq f|/|K_st f| = {report['equilibrium_residual']:.2e}"
    return ds.replace(meta={**ds.meta, "equilibrium": report}), report, reason


def _task(task: tuple) -> dict[str, Any]:
    """Executor entry point: (protocol, geometry, seed, run index, cache dir, MPI ranks[, stopped only])."""
    name, geometry, seed, index, cache, n_procs, *rest = task
    cfg = configs(protocol(name), geometry, seed)[index]
    try:
        return {"ok": True, "protocol": name, "geometry": geometry, "seed": seed,
                **run_one(cfg, Path(cache), n_procs=n_procs, stopped_only=bool(rest and rest[0]))}
    except Exception as err:  # noqa: BLE001 -- one failing run is a finding, not the end of the study
        log.warning("%s %s seed %d: %s", name, geometry, seed, err)
        return {"ok": False, "protocol": name, "geometry": geometry, "seed": seed,
                "error": f"{type(err).__name__}: {err}"}


def _cached(task: tuple) -> str | None:
    """"done" (a finished study run), "stopped" (a run folder LIGGGHTS left unfinished) or None."""
    name, geometry, seed, index, cache = task[:5]
    folder = Path(cache) / run_key(configs(protocol(name), geometry, seed)[index])
    if (folder / STUDY_FILE).is_file():
        return "done"
    return "stopped" if (folder / "attempt0" / "screen.log").is_file() else None


def study_tasks(names: list[str], geometries: list[str], seeds: list[int], cache_dir: Path,
                n_procs: int = 1) -> list[tuple]:
    return [(n, g, s, i, str(cache_dir), n_procs) for n in names for s in seeds for g in geometries
            for i in range(len(configs(protocol(n), g, s)))]


# ---- the study: runs, the shipped baseline, the write-up ----------------------------------

PUBLISHED = REFERENCE_DIR / "published_values.toml"
TABLE_IV = ("std_normalised_force", "std_normalised_von_mises", "mean_coordination")


def paper_table_iv() -> dict[tuple[str, float], list[float]]:
    """{(geometry, pressure Pa): [std f, std vM, coordination]} of the paper's Table IV."""
    from ..files import read_toml

    table = read_toml(PUBLISHED, "published values")["table_IV"]
    return {(g, p): table[f"{g}_{p / 1e6:.1f}".replace(".", "p") + "MPa"]
            for g in ("uniaxial", "triaxial") for p in BASE_PRESSURES_PA}


def shipped_baseline(root: Path, geometry: str, noise_seeds: list[int]) -> dict[str, Any]:
    """The baseline from the shipped datasets: the default config, seed 1, and the same deck.

    (Their run was made with earlier templates whose E = 1 GPa deck has the same dynamics:
    results/dem_protocols/conclusion.md says how they differ. The shipped stages 0.1, 0.5
    and 1 MPa are the first three of a five-stage run.)"""
    stages, previous_step = [], 0
    for k, p in enumerate(BASE_PRESSURES_PA):
        folder = root / f"{geometry}_E1GPa_P{p / 1e6:g}MPa"
        ds = Dataset.load(folder)
        eq, step = ds.meta["equilibrium"], int(ds.meta["loading"]["dump_timestep"])
        row = {"stage": k, "pressure_pa": p, "accepted": True, "reason": None,
               "relaxed_in_deck": eq["relaxed_in_deck"], "equilibrium_residual": eq["equilibrium_residual"],
               "max_force_residual": eq["max_force_residual"], "dump_step": step,
               "stage_steps": step - previous_step, "dataset": str(folder), **table_iv_row(ds)}
        if k == 0 and noise_seeds:
            row.update(noise_errors(ds, noise_seeds))
        stages.append(row)
        previous_step = step
    meta = ds.meta
    return {"ok": True, "protocol": "baseline", "geometry": geometry, "seed": meta["provenance"]["seed"],
            "config": meta["provenance"]["dem_config"], "provenance": meta["provenance"],
            "source": "shipped datasets", "stages": stages}


def collect(runs: list[dict[str, Any]]) -> "pd.DataFrame":
    """One row per (protocol, geometry, seed, pressure); a direct protocol's 0.1 MPa is the baseline's."""
    import pandas as pd

    paper = paper_table_iv()
    rows = []
    for run in runs:
        if not run.get("ok"):
            continue
        for st in run["stages"]:
            p = st["pressure_pa"]
            ref = paper[(run["geometry"], p)]
            rows.append({"protocol": run["protocol"], "geometry": run["geometry"], "seed": run["seed"],
                         "pressure_mpa": p / 1e6, **{k: st.get(k) for k in (
                             "accepted", "equilibrium_residual", "max_force_residual", "relaxed_in_deck",
                             "std_normalised_force", "std_normalised_von_mises", "mean_coordination",
                             "n_rattlers", "n_contacts", "stage_steps", "dump_step", "f_e", "f_e_sd",
                             "theta_e_deg", "theta_e_sd", "n_optimal", "noise_seeds", "pinned", "spread_f_e")},
                         **{f"paper_{k}": v for k, v in zip(TABLE_IV, ref)},
                         "source": run.get("source", "LIGGGHTS run " + run.get("run_key", "")),
                         "liggghts_version": run.get("provenance", {}).get("liggghts_version"),
                         "git_commit": run.get("provenance", {}).get("git_commit")})
    frame = pd.DataFrame(rows)
    base = frame[(frame["protocol"] == "baseline") & (frame["pressure_mpa"] == BASE_PRESSURES_PA[0] / 1e6)]
    own = {(r["protocol"], r["geometry"], r["seed"]) for r in runs
           if r.get("ok") and r["stages"] and protocol(r["protocol"]).direct}
    for proto, geometry, seed in own:
        frame = pd.concat([frame, base[(base["geometry"] == geometry) & (base["seed"] == seed)].assign(
            protocol=proto, source="the baseline's first stage (same run)")])
    order = {p.name: k for k, p in enumerate(PROTOCOLS)}
    frame = frame.assign(_p=frame["protocol"].map(order), _g=frame["geometry"].map(GEOMETRIES.index))
    return frame.sort_values(["_p", "_g", "pressure_mpa", "seed"]).drop(columns=["_p", "_g"]).reset_index(drop=True)


def _fmt(value: Any, spec: str) -> str:
    return "-" if value is None or (isinstance(value, float) and np.isnan(value)) else format(value, spec)


def _noise_lines(frame: "pd.DataFrame", runs: list[dict[str, Any]]) -> list[str]:
    """The README's table of f_e and theta_e under stress noise (optimal solves only)."""
    noisy = frame[frame["n_optimal"].notna()]
    lines = ["", "## f_e and θ_e under stress noise x1, 0.1 MPa", "",
             "Method 3 with the defaults of `harness infer` (solver 'auto': the structured interior point), "
             "stress noise x1 (`harness infer DATASET --stress-noise 1 --seed S`); mean ± sd over the optimal "
             "solves of the noise seeds "
             f"{sorted({s for r in runs for st in r.get('stages', []) for s in st.get('noise_seeds', [])})} "
             "(optimal: how many were; pinned: whether the optimum pins the forces of each, else the "
             "largest spread of f_e over its optimal set).", "",
             "| protocol | geometry | seed | f_e | θ_e (deg) | optimal | pinned |", "|---|---|---|---|---|---|---|"]
    for _, r in noisy.iterrows():
        pinned = {True: "yes", False: f"NO (f_e moves by {r['spread_f_e']:.3f})", None: "untested"}[
            bool(r["pinned"]) if isinstance(r["pinned"], (bool, np.bool_)) else None]
        lines.append(f"| {r['protocol']} | {r['geometry']} | {r['seed']} | {_fmt(r['f_e'], '.3f')} ± "
                     f"{_fmt(r['f_e_sd'], '.3f')} | {_fmt(r['theta_e_deg'], '.2f')} ± {_fmt(r['theta_e_sd'], '.2f')} | "
                     f"{int(r['n_optimal'])} of {len(r['noise_seeds'])} | {pinned} |")
    return lines


def _failed_and_stopped(runs: list[dict[str, Any]]) -> tuple[list[dict[str, Any]], list[dict[str, Any]]]:
    """(runs not done, runs LIGGGHTS stopped before their last stage)."""
    return ([r for r in runs if not r.get("ok")],
            [r for r in runs if r.get("ok") and (r.get("stopped") or r.get("not_dumped"))])


def incomplete(runs: list[dict[str, Any]], frame: "pd.DataFrame") -> list[str]:
    """One line per run the study lacks (not done, or stopped before its last stage) and per
    state whose noise draws had no optimal solve: empty when the study is complete."""
    failed, stopped = _failed_and_stopped(runs)
    lines = [f"not done: {r.get('protocol')} {r.get('geometry')} seed {r.get('seed')}: "
             f"{r['error'].splitlines()[0]}" for r in failed]
    lines += [f"stopped: {r['protocol']} {r['geometry']} seed {r['seed']}: "
              f"{r.get('stopped') or 'stopped by hand after its last dumped stage'}" for r in stopped]
    if "n_optimal" in frame:
        lines += [f"no optimal solve under noise: {row['protocol']} {row['geometry']} seed {row['seed']}"
                  for _, row in frame[frame["n_optimal"] == 0].iterrows()]
    return lines


def _unfinished_lines(runs: list[dict[str, Any]]) -> list[str]:
    """The README's lists of runs LIGGGHTS stopped (with their dumped stages) and runs not done."""
    lines: list[str] = []
    failed, stopped = _failed_and_stopped(runs)
    if stopped:
        lines += ["", "## Runs LIGGGHTS did not finish (their dumped stages are above)", ""]
        lines += [f"- {r['protocol']} {r['geometry']} seed {r['seed']}: {len(r['stages'])} of "
                  f"{len(r['config']['pressures_pa'])} stages dumped; "
                  f"{r.get('stopped') or 'stopped by hand after its last dumped stage'}" for r in stopped]
    if failed:
        lines += ["", "## Runs that did not finish", ""]
        by_reason: dict[str, list[str]] = {}
        for r in failed:
            what = f"{r.get('protocol')} {r.get('geometry')} seed {r.get('seed')}"
            what += f" ({', '.join(f'{p:g}' for p in r['pressures_mpa'])} MPa)" if r.get("pressures_mpa") else ""
            by_reason.setdefault(r["error"].splitlines()[0], []).append(what)
        lines += [f"- {reason}: {'; '.join(whats)}" for reason, whats in by_reason.items()]
    return lines


def write_report(frame: "pd.DataFrame", runs: list[dict[str, Any]], out_dir: Path, command: str,
                 code_hash: str | None = None, seconds: float | None = None) -> Path:
    """results/dem_protocols/: protocols.csv (one row per state), runs.json (configs, provenance,
    markers), README.md (the tables beside the paper's Table IV) and provenance.json (the
    command, its wall ``seconds``, the LIGGGHTS seconds of the runs it reports and the
    ``code_hash`` of harness.provenance the study was made from)."""
    from ..provenance import provenance, write_record

    out_dir.mkdir(parents=True, exist_ok=True)
    frame.to_csv(out_dir / "protocols.csv", index=False)
    (out_dir / "runs.json").write_text(json.dumps(runs, indent=1, default=str) + "\n")
    prov = provenance()
    liggghts_s = sum(r.get("wall_seconds") or 0.0 for r in runs)
    write_record(out_dir / "provenance.json", {**prov, "command": command, "code_hash": code_hash,
                                               "seconds": seconds, "liggghts_seconds": liggghts_s})
    versions = sorted({v for v in frame["liggghts_version"].dropna()})
    lines = ["# DEM preparation protocols against the paper's Table IV (issue 13)", "",
             f"Generated by `{command}` ({prov['created_utc']}, git {prov['git_commit']}, LIGGGHTS "
             f"{', '.join(versions)}). E = 1 GPa, 591 spheres, the paper's set-up; one LIGGGHTS run per "
             "(protocol, geometry, seed), 1 MPI rank. `protocols.csv` has every number below and more; "
             "`runs.json` the full config, seed, provenance and deck markers of each run. A state is "
             "*at rest* when |K_eq f|/|K_st f| <= 1e-6 and the worst particle force residual <= 1e-5; "
             "states that fail are shown with their numbers.", "", "## Protocols", "",
             "| protocol | what it does | DemConfig changes |", "|---|---|---|"]
    shown = [p for p in PROTOCOLS if p.name in set(frame["protocol"])]
    for p in shown:
        changes = ", ".join(f"`{k} = {v!r}`" for k, v in p.changes.items()) or ("one run per pressure" if p.direct
                                                                                else "none (the default)")
        lines.append(f"| {p.name} | {p.description} | {changes} |")
    lines += ["", "## Table IV: ours (paper)", "",
              "| protocol | geometry | P (MPa) | seed | at rest: \\|K_eq f\\|/\\|K_st f\\| | std(f/<f>) | "
              "std(σvM/<σvM>) | coordination | stage steps |", "|---|---|---|---|---|---|---|---|---|"]
    for _, r in frame.iterrows():
        rest = f"{'yes' if r['accepted'] else 'NO'}: {_fmt(r['equilibrium_residual'], '.1e')}"
        lines.append(f"| {r['protocol']} | {r['geometry']} | {r['pressure_mpa']:g} | {r['seed']} | {rest} | "
                     f"{_fmt(r['std_normalised_force'], '.2f')} ({r['paper_std_normalised_force']:.2f}) | "
                     f"{_fmt(r['std_normalised_von_mises'], '.2f')} ({r['paper_std_normalised_von_mises']:.2f}) | "
                     f"{_fmt(r['mean_coordination'], '.2f')} ({r['paper_mean_coordination']:.2f}) | "
                     f"{_fmt(r['stage_steps'], ',.0f')} |")
    lines += ["", "Stage steps: LIGGGHTS steps from the previous stage's dump (from insertion for the first), "
              "the cost of the state. Coordination: contacts (pair and wall) per particle, all particles.", "",
              "## Distance to the paper", "",
              "Mean over the states a protocol has of |ours - paper|, per geometry.", "",
              "| protocol | geometry | states | std(f/<f>) | std(σvM/<σvM>) | coordination | all at rest |",
              "|---|---|---|---|---|---|---|"]
    for (name, geometry), g in frame.groupby(["protocol", "geometry"], sort=False):
        d = {k: float(np.mean(np.abs(g[k] - g[f"paper_{k}"]))) for k in TABLE_IV}
        lines.append(f"| {name} | {geometry} | {len(g)} | {d[TABLE_IV[0]]:.2f} | {d[TABLE_IV[1]]:.2f} | "
                     f"{d[TABLE_IV[2]]:.2f} | {'yes' if g['accepted'].all() else 'NO'} |")
    lines += _noise_lines(frame, runs) + _unfinished_lines(runs)
    if (out_dir / "conclusion.md").is_file():
        lines += ["", "## Conclusion", "", "See [conclusion.md](conclusion.md) (written from these numbers)."]
    (out_dir / "README.md").write_text("\n".join(lines) + "\n")
    return out_dir


def run_study(names: list[str], geometries: list[str], seeds: list[int], *, cache_dir: Path, shipped: Path,
              jobs: int = 2, executor: str = "process", scheduler: str | None = None, n_procs: int = 1,
              noise_seeds: list[int] = (0, 1, 2), cached_only: bool = False,
              progress: Progress | None = None) -> list[dict[str, Any]]:
    """Every run of the study (cached; the baseline at seed 1 comes from the shipped datasets).
    ``cached_only``: start no LIGGGHTS run; runs not in the cache are reported as not run.
    ``progress(done, total, note)`` after each run."""

    runs: list[dict[str, Any]] = []
    todo = [n for n in names if n != "baseline"]
    if "baseline" in names:
        runs += [shipped_baseline(shipped, g, list(noise_seeds)) for g in geometries if 1 in seeds]
        todo_seeds = [s for s in seeds if s != 1]
        tasks = study_tasks(["baseline"], geometries, todo_seeds, cache_dir, n_procs) if todo_seeds else []
    else:
        tasks = []
    tasks += study_tasks(todo, geometries, seeds, cache_dir, n_procs)
    if cached_only:
        for task in [t for t in tasks if not _cached(t)]:
            name, geometry, seed, index = task[:4]
            runs.append({"ok": False, "protocol": name, "geometry": geometry, "seed": seed,
                         "pressures_mpa": [p / 1e6 for p in configs(protocol(name), geometry, seed)[index].pressures_pa],
                         "error": "not run (no cached result; the study was reported with --cached-only)"})
        tasks = [(*t, _cached(t) == "stopped") for t in tasks if _cached(t)]
    for done, (_, result) in enumerate(execute(_task, tasks, executor=executor, jobs=jobs, scheduler=scheduler), 1):
        runs.append(result)
        if progress is not None:
            progress(done, len(tasks), "")
    return runs
