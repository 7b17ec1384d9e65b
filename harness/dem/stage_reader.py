"""The "liggghts" dataset reader: a stage<k> folder of a ``harness dem run``, assembled from its dumps."""

from __future__ import annotations

import json
from pathlib import Path

from ..data.dataset import Dataset
from ..errors import UserError
from ..registry import READERS
from .config import DemConfig


def _is_liggghts_stage(path: Path) -> bool:
    path = Path(path)
    return (all((path / f).is_file() for f in ("atoms.dump", "pairs.dump", "walls.dump"))
            and (path.parent / "screen.log").is_file() and path.name.startswith("stage"))


@READERS.register("liggghts", detect=_is_liggghts_stage,
                  description="a stage<k> folder of LIGGGHTS dumps (atoms, pairs, walls) beside the run's screen.log, "
                              "with the run's DemConfig in config.json there or result.json one level up")
def read_liggghts_stage(path: str | Path) -> Dataset:
    """Assemble stage k of a LIGGGHTS run from its dumps, as ``harness dem run`` does (the
    servo wall positions come from the stage's DUMPED marker in screen.log)."""
    from .runner import assemble_run  # here: reading any dataset imports this module (a registered
    # reader), and the runner's imports (pandas among them) take ~0.3 s

    path = Path(path)
    run_dir = path.parent
    for cfg_file in (run_dir / "config.json", run_dir.parent / "result.json"):
        if cfg_file.is_file():
            raw = json.loads(cfg_file.read_text())
            cfg = DemConfig(**raw.get("config", raw))
            break
    else:
        raise UserError(f"{path}: no config.json in {run_dir} nor result.json in {run_dir.parent}: "
                        "the reader needs the run's DemConfig (harness dem run writes result.json)")
    try:
        k = int(path.name[len("stage"):])
    except ValueError:
        raise UserError(f"{path}: a stage folder is named stage<k>") from None
    datasets, _, reasons = assemble_run(run_dir, cfg)
    if k >= len(datasets):
        why = next((r for r in reasons if r), "the run wrote no dump for it")
        raise UserError(f"{path}: stage {k} cannot be assembled ({why})")
    return datasets[k]
