"""Which listed runs `harness dataset build` skips."""

import json

import pytest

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

    from harness.cli.dataset import _list
    from harness.dem import batch

    cfg = DemConfig(pressures_pa=(1e5, 1e6))
    fake = SimpleNamespace(datasets=[], missing={1: "stage 1 (1e6 Pa) not at rest: worst particle 3e-4"})
    monkeypatch.setattr(batch, "run_dem", lambda *a, **k: fake)
    spec = tmp_path / "datasets.toml"
    spec.write_text("[[run]]\npressures_pa = [1e5, 1e6]\n")
    out = batch.build_datasets(tmp_path, spec=spec, cache_dir=tmp_path / "runs", executor="serial")
    assert out == {"uniaxial_E1GPa_P1MPa": [
        "LEFT OUT uniaxial_E1GPa_P1MPa: stage 1 (1e6 Pa) not at rest: worst particle 3e-4"]}
    record = batch.read_left_out(tmp_path)
    assert record["uniaxial_E1GPa_P1MPa"]["config"]["pressures_pa"] == [1e5, 1e6]
    _list(SimpleNamespace(root=tmp_path, json=False))
    assert "uniaxial_E1GPa_P1MPa: stage 1 (1e6 Pa) not at rest" in capsys.readouterr().out
    batch._record(tmp_path, ["uniaxial_E1GPa_P1MPa"], {}, cfg)  # built later: the entry goes
    assert not (tmp_path / batch.LEFT_OUT_FILE).exists()


STAND_IN = """#!/bin/sh
# a stand-in for LIGGGHTS: it knows its version, and fails every deck
if [ "$1" = "-h" ]; then echo "LIGGGHTS (Version LIGGGHTS-PUBLIC 3.8.0, stand-in)"; exit 0; fi
echo "ERROR: stand-in LIGGGHTS runs no deck"; exit 1
"""


def _cache_run(cache_dir, cfg, shipped_name):
    """A finished run of ``cfg`` in the runner's cache, made of a shipped dataset (no LIGGGHTS)."""
    import shutil

    from harness.data.dataset import Dataset
    from harness.cli.dataset import SHIPPED
    from harness.dem.history import thermo_of, write_thermo
    from harness.dem.runner import THERMO_FILE, run_key

    folder = cache_dir / run_key(cfg)
    ds = Dataset.load(SHIPPED / shipped_name)
    write_thermo(thermo_of(SHIPPED / shipped_name), folder / THERMO_FILE.format(attempt=0))
    loading = {**ds.meta["loading"], "attempt": 0, "thermo": "../" + THERMO_FILE.format(attempt=0)}
    ds.replace(meta={**ds.meta, "loading": loading}).save(folder / "stage0")
    (folder / "result.json").write_text(json.dumps({"attempts": [], "accepted_stages": [0], "missing_stages": {}}))
    shutil.rmtree(folder / "attempt0", ignore_errors=True)


@pytest.mark.parametrize("executor", ["process", "dask"])
def test_build_goes_through_the_executors(tmp_path, monkeypatch, executor):
    """Two cached runs are written out by the pool's workers; a run the (stand-in) LIGGGHTS fails is
    recorded as left out, and the others are not lost."""
    if executor == "dask":
        pytest.importorskip("dask.distributed")
    from harness.dem import batch, runner

    binary = tmp_path / "liggghts"
    binary.write_text(STAND_IN)
    binary.chmod(0o755)
    monkeypatch.setenv("HARNESS_LIGGGHTS", str(binary))  # the workers are fresh processes: they read it
    monkeypatch.setattr(runner, "LIGGGHTS", str(binary))
    runner.liggghts_version.cache_clear()
    try:
        spec = tmp_path / "datasets.toml"
        spec.write_text("[[run]]\npressures_pa = [1e5]\n[[run]]\ngeometry = 'triaxial'\npressures_pa = [1e5]\n"
                        "[[run]]\ngeometry = 'triaxial'\npressures_pa = [5e5]\n")
        cache, out = tmp_path / "runs", tmp_path / "datasets"
        _cache_run(cache, DemConfig(pressures_pa=(1e5,)), "uniaxial_E1GPa_P0.1MPa")
        _cache_run(cache, DemConfig(geometry="triaxial", pressures_pa=(1e5,)), "triaxial_E1GPa_P0.1MPa")
        reports = []
        results = batch.build_datasets(out, spec=spec, cache_dir=cache, jobs=2, executor=executor, n_procs=1,
                                       progress=lambda done, total, note: reports.append((done, total)))
    finally:
        runner.liggghts_version.cache_clear()
    assert results["uniaxial_E1GPa_P0.1MPa"] == ["uniaxial_E1GPa_P0.1MPa"]
    assert results["triaxial_E1GPa_P0.1MPa"] == ["triaxial_E1GPa_P0.1MPa"]
    assert results["triaxial_E1GPa_P0.5MPa"][0].startswith("FAILED: DemRunError: ERROR: stand-in LIGGGHTS")
    assert reports == [(1, 3), (2, 3), (3, 3)]
    from harness.data.dataset import Dataset
    from harness.dem.history import thermo_of

    built = Dataset.load(out / "triaxial_E1GPa_P0.1MPa")
    assert built.meta["name"] == "triaxial_E1GPa_P0.1MPa" and len(thermo_of(out / "triaxial_E1GPa_P0.1MPa")) > 10
    assert (out / "thermo" / "triaxial_E1GPa_P0.1MPa.parquet").is_file()
    assert list(batch.read_left_out(out)) == ["triaxial_E1GPa_P0.5MPa"]


def test_build_refuses_zero_ranks(tmp_path):
    from harness.dem import batch
    from harness.errors import UserError

    with pytest.raises(UserError, match="--np must be at least 1"):
        batch.build_datasets(tmp_path, n_procs=0)
