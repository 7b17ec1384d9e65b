"""Run LIGGGHTS on a rendered deck, accept or retry, and cache the ground-truth datasets.

``run_dem(cfg)`` renders the deck into ``<cache>/<key>/attempt<k>/``, runs ``liggghts``
(under ``mpirun`` for ``n_procs > 1``) with a timeout, reporting the stages done to a
``progress`` callback, assembles each stage into a Dataset, measures equilibrium on it and, when it is not met, relaxes longer
(tighter rest criteria) and then retries with another seed. The accepted datasets are
saved under ``<cache>/<key>/stage<k>/``; asking again for the same key costs nothing.
"""

from __future__ import annotations

import json
import logging
import os
import shutil
import subprocess
import tempfile
import time
from collections import deque
from dataclasses import dataclass, field
from functools import lru_cache
from pathlib import Path

from ..files import atomic_write_text
from ..data.dataset import Dataset
from ..mechanics.equilibrium import equilibrium_report
from ..errors import UserError
from ..io.liggghts_log import read_markers, read_thermo
from ..provenance import provenance
from ..workers import Progress
from .assemble import assemble_stage, atom_force_mismatch
from .config import DemConfig
from .deck import DECK_NAME, WALLS, render, servo_walls, template_hash
from .history import write_thermo

log = logging.getLogger(__name__)

LIGGGHTS = os.environ.get("HARNESS_LIGGGHTS", "liggghts")
INSTALL_HINT = ("install it with: apt-get update && apt-get install -y --no-install-recommends liggghts "
                "(Debian's LIGGGHTS 3.8.0), or set HARNESS_LIGGGHTS to the binary")
DEFAULT_CACHE = Path(os.environ.get("HARNESS_DEM_CACHE", Path.cwd() / "runs"))
#: an attempt's thermo table (loading history), beside the stage datasets it made (harness.dem.history)
THERMO_FILE = "thermo_attempt{attempt}.parquet"
GLOBAL_TOL = 1e-6
PARTICLE_TOL = 1e-5


class DemRunError(UserError):
    """LIGGGHTS failed, timed out, lost atoms, or never reached equilibrium."""


@dataclass
class DemResult:
    """Accepted stage datasets of one run, and how they were obtained."""

    config: DemConfig
    folder: Path
    datasets: list[Dataset]
    cached: bool
    attempts: list[dict] = field(default_factory=list)
    #: stage index -> why it was never accepted (left out of datasets)
    missing: dict[int, str] = field(default_factory=dict)


@lru_cache(maxsize=1)
def liggghts_version() -> str:
    """The version line LIGGGHTS prints, e.g. 'LIGGGHTS-PUBLIC 3.8.0, compiled ...'."""
    if shutil.which(LIGGGHTS) is None:
        raise DemRunError(f"the LIGGGHTS binary {LIGGGHTS!r} was not found; {INSTALL_HINT}")
    out = subprocess.run([LIGGGHTS, "-h"], capture_output=True, text=True, timeout=30, stdin=subprocess.DEVNULL,
                         cwd=tempfile.gettempdir())  # it writes log.liggghts where it runs
    first = (out.stdout or out.stderr).splitlines()[:1]
    return first[0].removeprefix("LIGGGHTS (Version ").rstrip(")") if first else "unknown"


def liggghts_available() -> bool:
    try:
        liggghts_version()
        return True
    except DemRunError:
        return False


def stage_name(cfg: DemConfig, pressure_pa: float, variant: str | None = None) -> str:
    """``<geometry>[_<variant>]_E<E>GPa_P<P>MPa``: the name of a run's stage dataset (as shipped)."""
    parts = [cfg.geometry] + ([variant] if variant else [])
    return "_".join(parts) + f"_E{cfg.youngs_modulus_pa / 1e9:g}GPa_P{pressure_pa / 1e6:g}MPa"


def run_key(cfg: DemConfig) -> str:
    return cfg.key(template_hash(), liggghts_version())


def load_cached(cfg: DemConfig, cache_dir: Path = DEFAULT_CACHE) -> DemResult | None:
    folder = cache_dir / run_key(cfg)
    done = folder / "result.json"
    if not done.is_file():
        return None
    info = json.loads(done.read_text())
    datasets = [Dataset.load(folder / f"stage{k}") for k in info["accepted_stages"]]
    missing = {int(k): v for k, v in info["missing_stages"].items()}
    return DemResult(cfg, folder, datasets, cached=True, attempts=info["attempts"], missing=missing)


def run_dem(cfg: DemConfig, *, cache_dir: Path = DEFAULT_CACHE, n_procs: int = 1, timeout_s: float = 3600.0,
            max_attempts: int = 3, progress: Progress | None = None) -> DemResult:
    """Accepted ground-truth datasets (one per pressure stage) of ``cfg``, cached.

    Each stage is accepted on its own: attempts go on (relax longer, then new seeds)
    while a stage is missing; stages never accepted are left out with the reason.
    """
    cached = load_cached(cfg, cache_dir)
    if cached is not None:
        return cached
    folder = cache_dir / run_key(cfg)
    attempts: list[dict] = []
    accepted: dict[int, Path] = {}
    reasons: dict[int, str] = {}
    # attempt plan: as asked; relax longer (twice the steps, criteria 100x / 10x tighter); new seeds.
    # Tighter criteria alone replay the same trajectory when a stage ran out of steps.
    plan = [cfg, cfg.with_(max_stage_steps=2 * cfg.max_stage_steps, ke_tol=cfg.ke_tol / 100,
                           force_tol=cfg.force_tol / 10)]
    plan += [cfg.with_(seed=cfg.seed + k) for k in range(1, max(1, max_attempts - 1))]
    for k, attempt_cfg in enumerate(plan[:max_attempts]):
        run_dir = folder / f"attempt{k}"
        started = time.time()
        datasets, reports, stage_reasons = run_attempt(attempt_cfg, run_dir, n_procs=n_procs, timeout_s=timeout_s,
                                                       progress=progress)
        attempts.append({"attempt": k, "seed": attempt_cfg.seed, "ke_tol": attempt_cfg.ke_tol,
                         "force_tol": attempt_cfg.force_tol, "wall_seconds": round(time.time() - started, 1),
                         "accepted_stages": [s for s, r in enumerate(stage_reasons) if r is None and s not in accepted],
                         "reasons": stage_reasons, "equilibrium": reports})
        new = attempts[-1]["accepted_stages"]
        if new:  # one thermo table per attempt, up to the last stage it contributes
            last_step = max(datasets[s].meta["loading"]["dump_timestep"] for s in new)
            thermo = read_thermo(run_dir / "screen.log")
            write_thermo(thermo[thermo["Step"] <= last_step], folder / THERMO_FILE.format(attempt=k))
        for s, (ds, reason) in enumerate(zip(datasets, stage_reasons)):
            if s in accepted:
                continue
            if reason is not None:
                reasons[s] = f"attempt {k} (seed {attempt_cfg.seed}): {reason}"
                continue
            loading = {**ds.meta["loading"], "attempt": k, "thermo": "../" + THERMO_FILE.format(attempt=k)}
            accepted[s] = ds.replace(meta={**ds.meta, "loading": loading, "attempts": attempts}).save(folder / f"stage{s}")
            reasons.pop(s, None)
        for s in range(len(datasets), len(cfg.pressures_pa)):
            if s not in accepted:
                reasons[s] = f"attempt {k} (seed {attempt_cfg.seed}): " + (
                    stage_reasons[-1] if len(stage_reasons) > len(datasets) else "the stage wrote no dump")
        if len(accepted) == len(cfg.pressures_pa):
            break
        log.warning("attempt %d: stages %s not accepted", k, sorted(reasons))
    if not accepted:
        raise DemRunError(f"no stage reached equilibrium ({len(attempts)} attempts); see {folder}:\n"
                          + "\n".join(f"  stage {s}: {r}" for s, r in sorted(reasons.items())))
    missing = {s: r for s, r in reasons.items() if s not in accepted}
    atomic_write_text(folder / "result.json", json.dumps(  # written last and whole: marks the run done
        {"config": cfg.to_dict(), "attempts": attempts, "accepted_stages": sorted(accepted),
         "missing_stages": {str(s): r for s, r in sorted(missing.items())}}, indent=2))
    result = load_cached(cfg, cache_dir)
    assert result is not None
    result.cached = False
    return result


def run_attempt(cfg: DemConfig, run_dir: Path, *, n_procs: int = 1, timeout_s: float = 3600.0,
                progress: Progress | None = None) -> tuple[list[Dataset], list[dict], list[str | None]]:
    """One attempt in a fresh ``run_dir``, no retry: every dumped stage's dataset, its
    equilibrium figures, and why it is not accepted (None = accepted)."""
    if run_dir.exists():
        shutil.rmtree(run_dir)
    render(cfg, run_dir)
    _run_liggghts(run_dir, cfg, n_procs=n_procs, timeout_s=timeout_s, progress=progress)
    return assemble_run(run_dir, cfg)


def _command(n_procs: int) -> list[str]:
    if n_procs <= 1:
        return [LIGGGHTS, "-in", DECK_NAME]
    mpirun = shutil.which("mpirun")
    if mpirun is None:
        raise DemRunError("mpirun not found (it comes with Debian's liggghts package: openmpi-bin)")
    return [mpirun, "--allow-run-as-root", "--oversubscribe", "-np", str(n_procs), LIGGGHTS, "-in", DECK_NAME]


def _run_liggghts(run_dir: Path, cfg: DemConfig, *, n_procs: int, timeout_s: float,
                  progress: Progress | None) -> None:
    """Run the deck in ``run_dir``; raise DemRunError with the ERROR line and log tail."""
    liggghts_version()  # clear error when the binary is missing
    screen = run_dir / "screen.log"
    tail: deque[str] = deque(maxlen=25)
    report = _StageReport(len(cfg.pressures_pa), progress)
    started = time.time()
    error_line = None
    header: list[str] | None = None
    with open(screen, "w") as out:
        proc = subprocess.Popen(_command(n_procs), cwd=run_dir, stdout=subprocess.PIPE, stderr=subprocess.STDOUT,
                                stdin=subprocess.DEVNULL, text=True, errors="replace", bufsize=1)
        try:
            for line in proc.stdout:  # type: ignore[union-attr]
                out.write(line)
                tail.append(line.rstrip())
                fields = line.split()
                if line.startswith("ERROR"):
                    error_line = line.strip()
                elif fields[:1] == ["Step"]:
                    header = fields
                elif header and len(fields) == len(header) and fields[0].isdigit():
                    report.thermo(dict(zip(header, fields)))
                elif line.startswith("HARNESS STAGE") and fields[2].isdigit() and fields[3] in ("START", "DUMPED"):
                    report.stage(int(fields[2]), done=fields[3] == "DUMPED")
                if time.time() - started > timeout_s:
                    proc.kill()
                    raise DemRunError(f"LIGGGHTS timed out after {timeout_s:.0f} s in {run_dir}; last lines:\n"
                                      + "\n".join(tail))
            rc = proc.wait()
        finally:
            if proc.poll() is None:
                proc.kill()
    if error_line or rc != 0:
        what = error_line or f"LIGGGHTS exited with code {rc}"
        raise DemRunError(f"{what}\n  run folder: {run_dir}\n  log tail:\n    " + "\n    ".join(tail))


class _StageReport:
    """Reports the stages dumped of ``total``, noting the stage, step, kinetic energy and servo force error."""

    def __init__(self, total: int, progress: Progress | None):
        self.total, self.progress = total, progress
        self.current, self.dumped = -1, 0

    def stage(self, k: int, done: bool = False) -> None:
        """Stage k started, or (``done``) was dumped."""
        self.current = k
        self.dumped += bool(done)
        self._report("")

    def thermo(self, row: dict) -> None:
        self._report(f"stage {max(self.current, 0)} step {row.get('Step')} "
                     f"KE {float(row.get('KinEng', 'nan')):.2e} J ferr {float(row.get('ferr', 'nan')):.1e}")

    def _report(self, note: str) -> None:
        if self.progress is not None:
            self.progress(self.dumped, self.total, note)


def assemble_run(run_dir: Path, cfg: DemConfig) -> tuple[list[Dataset], list[dict], list[str | None]]:
    """Datasets, equilibrium figures and rejection reason (None = accepted) of every dumped stage."""
    markers = read_markers(run_dir / "screen.log")
    inserted = next((int(m[1]) for m in markers if m[0] == "INSERTED"), 0)
    if inserted != cfg.n_particles:
        return [], [], [f"insertion placed {inserted} of {cfg.n_particles} particles "
                         f"(box too small for a loose packing?)"]
    datasets, reports, reasons = [], [], []
    for k, pressure in enumerate(cfg.pressures_pa):
        stage = [m for m in markers if m[:2] == ["STAGE", str(k)]]
        relaxed = any(m[2] == "RELAXED" for m in stage)
        dumped = next((m for m in stage if m[2] == "DUMPED"), None)
        if dumped is None:
            return datasets, reports, reasons
        fields = dict(item.split("=", 1) for item in dumped[3:])
        walls = {name: float(v.split(",")[0]) for name, v in fields.items() if name in WALLS}
        meta = {
            "name": stage_name(cfg, pressure),
            "materials": {"youngs_modulus_pa": cfg.youngs_modulus_pa, "poisson_ratio": cfg.poisson_ratio,
                          "density_kg_m3": cfg.density_kg_m3, "restitution": cfg.restitution,
                          "friction_pp": cfg.friction_pp, "friction_pw": cfg.friction_pw},
            "loading": {"geometry": cfg.geometry, "pressure_pa": pressure, "stage": k,
                        "servo_walls": list(servo_walls(cfg.geometry)), "wall_positions_m": walls},
            "provenance": {**provenance(), "dem_config": cfg.to_dict(), "seed": cfg.seed,
                           "liggghts_version": liggghts_version(), "template_hash": template_hash(),
                           "run_folder": str(run_dir)},
        }
        ds = assemble_stage(run_dir / f"stage{k}", cfg, walls, meta)
        report = equilibrium_report(ds).to_dict()
        report["relaxed_in_deck"] = relaxed
        report["final_kinetic_energy_j"] = float(fields["ke"])
        report["servo_force_error"] = float(fields["ferr"])
        report["atom_force_mismatch"] = atom_force_mismatch(run_dir / f"stage{k}", ds)
        ds = ds.replace(meta={**ds.meta, "equilibrium": report})
        datasets.append(ds)
        reports.append(report)
        reason = None
        if not (report["equilibrium_residual"] <= GLOBAL_TOL and report["max_force_residual"] <= PARTICLE_TOL):
            reason = (f"stage {k} ({pressure:g} Pa) not at rest: |K_eq f|/|K_st f| = "
                      f"{report['equilibrium_residual']:.2e} (tol {GLOBAL_TOL:g}), worst particle force "
                      f"residual {report['max_force_residual']:.2e} (tol {PARTICLE_TOL:g})"
                      + ("" if relaxed else "; the deck's rest criterion was never met"))
        reasons.append(reason)
    return datasets, reports, reasons
