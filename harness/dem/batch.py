"""Build the shipped ground-truth datasets listed in liggghts_inputs/datasets.toml."""

from __future__ import annotations

import difflib
import json
import logging
from pathlib import Path

from ..files import atomic_write_bytes, atomic_write_text
from ..errors import UserError
from ..workers import Progress, execute
from ..files import read_toml
from .config import DemConfig
from .deck import TEMPLATE_DIR
from .history import THERMO_DIR
from .runner import DEFAULT_CACHE, THERMO_FILE, run_dem, stage_name

log = logging.getLogger(__name__)

DATASET_SPEC = TEMPLATE_DIR / "datasets.toml"
#: datasets of the list that no attempt brought to rest, with the reason (in the datasets folder)
LEFT_OUT_FILE = "LEFT_OUT.json"
DEFAULTS = DemConfig().physical_dict()


dataset_name = stage_name  # a shipped dataset is named as its run names the stage


def load_spec(path: Path = DATASET_SPEC) -> list[tuple[str | None, DemConfig]]:
    runs = read_toml(path, "dataset list").get("run")
    if not runs:
        raise UserError(f"{path}: no [[run]] list")
    out = []
    for k, run in enumerate(runs):
        run = dict(run)
        variant = run.pop("variant", None)
        out.append((variant, DemConfig.from_dict(run, source=f"{path} [[run]] #{k + 1}")))
    return out


def already_built(variant: str | None, cfg: DemConfig, out_dir: Path) -> bool:
    """All datasets of this run are in out_dir, made from the same physical system.

    Only the PHYSICAL_FIELDS of the config are compared (the numerical ones say how the
    packing was brought to rest, which its acceptance certifies), and not the deck
    templates: a shipped dataset keeps the full config and template hash that made it in
    its provenance, and ``--rebuild`` re-runs it with today's numerics and decks.
    """
    wanted = cfg.physical_dict()
    for p in cfg.pressures_pa:
        sidecar = out_dir / dataset_name(cfg, p, variant) / "dataset.json"
        if not sidecar.is_file():
            return False
        made_from = json.loads(sidecar.read_text()).get("provenance", {}).get("dem_config", {})
        # a field added since is at its default in a dataset made before it existed
        if {k: made_from.get(k, DEFAULTS.get(k)) for k in wanted} != wanted:
            return False
    return True


def read_left_out(out_dir: Path) -> dict[str, dict]:
    """{dataset name: {"reason", "config"}} of the listed datasets that were left out."""
    path = out_dir / LEFT_OUT_FILE
    return json.loads(path.read_text()) if path.is_file() else {}


def _record(out_dir: Path, built: list[str], left_out: dict[str, str], cfg: DemConfig) -> None:
    record = read_left_out(out_dir)
    for name in built:
        record.pop(name, None)
    for name, why in left_out.items():
        record[name] = {"reason": why, "config": cfg.to_dict()}
    path = out_dir / LEFT_OUT_FILE
    if record:
        atomic_write_text(path, json.dumps(dict(sorted(record.items())), indent=1) + "\n")
    elif path.exists():
        path.unlink()


def run_name(cfg: DemConfig, variant: str | None = None) -> str:
    """``<geometry>[_<variant>]_E<E>GPa_P<first>[-<last>]MPa``: names a run's shared thermo table."""
    first, last = cfg.pressures_pa[0] / 1e6, cfg.pressures_pa[-1] / 1e6
    span = f"{first:g}" if first == last else f"{first:g}-{last:g}"
    return dataset_name(cfg, cfg.pressures_pa[0], variant).rsplit("_P", 1)[0] + f"_P{span}MPa"


def _build_one(variant: str | None, cfg: DemConfig, out_dir: Path, cache_dir: Path,
               n_procs: int = 1) -> tuple[list[str], dict[str, str]]:
    """Run (or take from the cache) one listed run; write its accepted stages and its thermo table."""
    result = run_dem(cfg, cache_dir=cache_dir, n_procs=n_procs)
    names = []
    (out_dir / THERMO_DIR).mkdir(parents=True, exist_ok=True)
    attempts = sorted({ds.meta["loading"]["attempt"] for ds in result.datasets})
    for k in attempts:  # one thermo table per run (per attempt, when stages come from several)
        suffix = "" if len(attempts) == 1 else f".attempt{k}"
        atomic_write_bytes(out_dir / THERMO_DIR / f"{run_name(cfg, variant)}{suffix}.parquet",
                           (result.folder / THERMO_FILE.format(attempt=k)).read_bytes())
    for ds in result.datasets:
        name = dataset_name(cfg, ds.meta["loading"]["pressure_pa"], variant)
        target = out_dir / name
        suffix = "" if len(attempts) == 1 else f".attempt{ds.meta['loading']['attempt']}"
        loading = {**ds.meta["loading"], "thermo": f"../{THERMO_DIR}/{run_name(cfg, variant)}{suffix}.parquet"}
        ds.replace(meta={**ds.meta, "name": name, "loading": loading}).save(target, lean=True)
        names.append(name)
    left_out = {dataset_name(cfg, cfg.pressures_pa[s], variant): why for s, why in result.missing.items()}
    return names, left_out


def build_task(task: tuple[str | None, DemConfig, str, str, int]) -> dict:
    """Executor entry point: (variant, config, out dir, cache dir, MPI ranks) -> names and left-out
    datasets, or the error (the caller records both in LEFT_OUT.json, in one process)."""
    variant, cfg, out_dir, cache_dir, n_procs = task
    try:
        names, left_out = _build_one(variant, cfg, Path(out_dir), Path(cache_dir), n_procs)
    except Exception as err:  # noqa: BLE001 -- reported for this run; the others go on
        return {"ok": False, "error": f"{type(err).__name__}: {err}"}
    return {"ok": True, "names": names, "left_out": left_out}


def build_datasets(out_dir: Path, *, spec: Path = DATASET_SPEC, cache_dir: Path = DEFAULT_CACHE,
                   jobs: int = 2, only: str | None = None, rebuild: bool = False,
                   progress: Progress | None = None, executor: str = "process", scheduler: str | None = None,
                   n_procs: int = 1) -> dict[str, list[str]]:
    """Run (or fetch from the cache) every listed run; save its stages under out_dir.

    The runs go through the scenario runner's executors (``process``: ``jobs`` at once on
    this machine; ``dask``: a local cluster of ``jobs`` workers, or the cluster at
    ``scheduler``, whose workers must see ``out_dir`` and ``cache_dir``), each LIGGGHTS run
    with ``n_procs`` MPI ranks. Returns {run label: dataset names or ['FAILED: reason']};
    a failing run is recorded in LEFT_OUT.json, not fatal, so one stubborn packing never
    costs the others. ``progress(done, total, note)`` after each run.
    """
    runs = load_spec(spec)
    matching = [(v, c) for v, c in runs
                if only is None or any(only in dataset_name(c, p, v) for p in c.pressures_pa)]
    if not matching:
        names = [dataset_name(c, p, v) for v, c in runs for p in c.pressures_pa]
        close = difflib.get_close_matches(only, names, n=3, cutoff=0.5)
        raise UserError(f"--only {only!r}: no dataset of {spec} has it in its name"
                        + (f" (did you mean {', '.join(close)}?)" if close else "")
                        + f"; its runs: {', '.join(dataset_name(c, c.pressures_pa[-1], v) for v, c in runs)}")
    if jobs < 1 or n_procs < 1:
        raise UserError(f"--jobs and --np must be at least 1 (got {jobs} and {n_procs})")
    todo = [(v, c) for v, c in matching if rebuild or not already_built(v, c, out_dir)]
    results: dict[str, list[str]] = {}
    if not todo:
        return results
    tasks = [(v, c, str(out_dir), str(cache_dir), n_procs) for v, c in todo]
    labels = [dataset_name(c, c.pressures_pa[-1], v) for v, c in todo]
    for done, (i, outcome) in enumerate(execute(build_task, tasks, executor=executor, jobs=jobs, scheduler=scheduler), 1):
        variant, cfg = todo[i]
        if outcome["ok"]:
            _record(out_dir, outcome["names"], outcome["left_out"], cfg)
            results[labels[i]] = outcome["names"] + [f"LEFT OUT {n}: {why}" for n, why in outcome["left_out"].items()]
        else:  # one broken run must not cost the others
            log.warning("%s failed: %s", labels[i], outcome["error"])
            results[labels[i]] = [f"FAILED: {outcome['error']}"]
            _record(out_dir, [], {dataset_name(cfg, p, variant): outcome["error"] for p in cfg.pressures_pa}, cfg)
        if progress is not None:
            progress(done, len(tasks), labels[i])
    return results
