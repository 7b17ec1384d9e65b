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


def test_left_out_datasets_are_recorded_until_built(tmp_path, monkeypatch, capsys):
    from types import SimpleNamespace

    from harness.dataset_cli import _list
    from harness.dem import batch

    cfg = DemConfig(pressures_pa=(1e5, 1e6))
    fake = SimpleNamespace(datasets=[], missing={1: "stage 1 (1e6 Pa) not at rest: worst particle 3e-4"})
    monkeypatch.setattr(batch, "run_dem", lambda *a, **k: fake)
    out = batch._build_one(None, cfg, tmp_path, tmp_path / "runs")
    assert out == ["LEFT OUT uniaxial_E1GPa_P1MPa: stage 1 (1e6 Pa) not at rest: worst particle 3e-4"]
    record = batch.read_left_out(tmp_path)
    assert record["uniaxial_E1GPa_P1MPa"]["config"]["pressures_pa"] == [1e5, 1e6]
    _list(SimpleNamespace(root=tmp_path, json=False))
    assert "uniaxial_E1GPa_P1MPa: stage 1 (1e6 Pa) not at rest" in capsys.readouterr().out
    batch._record(tmp_path, ["uniaxial_E1GPa_P1MPa"], {}, cfg)  # built later: the entry goes
    assert not (tmp_path / batch.LEFT_OUT_FILE).exists()
