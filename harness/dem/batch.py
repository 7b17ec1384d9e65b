"""Build the shipped ground-truth datasets listed in liggghts_inputs/datasets.toml."""

from __future__ import annotations

import json
import logging
import shutil
from concurrent.futures import ProcessPoolExecutor, as_completed
from pathlib import Path
from ..atomic import atomic_write_text

from ..errors import UserError
from ..toml_files import read_toml
from .config import DemConfig
from .deck import TEMPLATE_DIR
from .runner import DEFAULT_CACHE, THERMO_FILE, run_dem

log = logging.getLogger(__name__)

DATASET_SPEC = TEMPLATE_DIR / "datasets.toml"
#: datasets of the list that no attempt brought to rest, with the reason (in the datasets folder)
LEFT_OUT_FILE = "LEFT_OUT.json"


def dataset_name(cfg: DemConfig, pressure_pa: float, variant: str | None = None) -> str:
    parts = [cfg.geometry] + ([variant] if variant else [])
    return "_".join(parts) + f"_E{cfg.youngs_modulus_pa / 1e9:g}GPa_P{pressure_pa / 1e6:g}MPa"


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
        if {k: made_from.get(k) for k in wanted} != wanted:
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


def _build_one(variant: str | None, cfg: DemConfig, out_dir: Path, cache_dir: Path) -> list[str]:
    result = run_dem(cfg, cache_dir=cache_dir, progress=False)
    names = []
    for ds in result.datasets:
        name = dataset_name(cfg, ds.meta["loading"]["pressure_pa"], variant)
        target = out_dir / name
        if target.exists():
            shutil.rmtree(target)
        ds.replace(meta={**ds.meta, "name": name}).save(target)
        shutil.copy(result.folder / f"stage{ds.meta['loading']['stage']}" / THERMO_FILE, target / THERMO_FILE)
        names.append(name)
    left_out = {dataset_name(cfg, cfg.pressures_pa[s], variant): why for s, why in result.missing.items()}
    _record(out_dir, names, left_out, cfg)
    return names + [f"LEFT OUT {name}: {why}" for name, why in left_out.items()]


def build_datasets(out_dir: Path, *, spec: Path = DATASET_SPEC, cache_dir: Path = DEFAULT_CACHE,
                   jobs: int = 2, only: str | None = None, rebuild: bool = False,
                   progress: bool = True) -> dict[str, list[str]]:
    """Run (or fetch from the cache) every listed run; save its stages under out_dir.

    Returns {run label: dataset names or ['FAILED: reason']}; a failing run is recorded,
    not fatal, so one stubborn packing never costs the others.
    """
    from tqdm.auto import tqdm

    todo = [(v, c) for v, c in load_spec(spec)
            if (only is None or only in dataset_name(c, c.pressures_pa[0], v)) and (rebuild or not already_built(v, c, out_dir))]
    results: dict[str, list[str]] = {}
    with ProcessPoolExecutor(max_workers=jobs) as pool:
        todo_by_label = {dataset_name(c, c.pressures_pa[-1], v): (v, c) for v, c in todo}
        futures = {pool.submit(_build_one, v, c, out_dir, cache_dir): label for label, (v, c) in todo_by_label.items()}
        for fut in tqdm(as_completed(futures), total=len(futures), desc="DEM runs", disable=not progress):
            label = futures[fut]
            try:
                results[label] = fut.result()
            except Exception as err:  # noqa: BLE001 -- one broken run must not cost the others
                log.warning("%s failed: %s", label, err)
                results[label] = [f"FAILED: {type(err).__name__}: {err}"]
                variant, cfg = todo_by_label[label]
                _record(out_dir, [], {dataset_name(cfg, p, variant): f"{type(err).__name__}: {err}"
                                      for p in cfg.pressures_pa}, cfg)
    return results
