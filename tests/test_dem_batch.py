"""Which listed runs `harness dataset build` skips."""

import json

from harness.dem.batch import already_built, dataset_name
from harness.dem.config import DemConfig


def _ship(out_dir, cfg, made_from):
    for p in cfg.pressures_pa:
        folder = out_dir / dataset_name(cfg, p)
        folder.mkdir(parents=True)
        (folder / "dataset.json").write_text(json.dumps({"provenance": {"dem_config": made_from.to_dict()}}))


def test_numerics_alone_do_not_force_a_rebuild(tmp_path):
    cfg = DemConfig(pressures_pa=(1e5, 1e6))
    _ship(tmp_path, cfg, cfg.with_(servo_step_overlap=0.2, max_stage_steps=10**6))
    assert already_built(None, cfg, tmp_path)


def test_another_physical_system_is_rebuilt(tmp_path):
    cfg = DemConfig(pressures_pa=(1e5, 1e6))
    _ship(tmp_path, cfg, cfg.with_(friction_pp=0.5))
    assert not already_built(None, cfg, tmp_path)
    assert not already_built(None, cfg.with_(pressures_pa=(1e5, 1e6, 1e7)), tmp_path)  # a stage is missing
