"""The protocol study's bookkeeping and write-up (no LIGGGHTS: the baseline is the shipped datasets)."""

import pandas as pd
import pytest

from harness.cli.dataset import SHIPPED
from harness.analysis.dem_protocols import PROTOCOLS, collect, configs, protocol, run_study, shipped_baseline, write_report


def test_protocols_are_config_fields_and_direct_skips_the_shared_first_stage():
    for p in PROTOCOLS:
        for cfg in configs(p, "triaxial", 3):
            assert cfg.seed == 3 and cfg.youngs_modulus_pa == 1e9 and cfg.n_particles == 591
    assert [c.pressures_pa for c in configs(protocol("direct"), "uniaxial", 1)] == [(5e5,), (1e6,)]
    assert configs(protocol("lubricated"), "uniaxial", 1)[0].prep_friction_pp == 0.0


def test_write_up_puts_the_paper_beside_every_state(tmp_path):
    runs = run_study(["baseline", "servo_snapshot"], ["triaxial"], [1], cache_dir=tmp_path / "runs", shipped=SHIPPED,
                     noise_seeds=[], cached_only=True)
    assert runs[0]["source"] == "shipped datasets" and not runs[1]["ok"] and "not run" in runs[1]["error"]
    frame = collect(runs)
    assert list(frame["pressure_mpa"]) == [0.1, 0.5, 1.0]
    assert list(frame["paper_std_normalised_force"]) == [0.35, 0.27, 0.22]
    assert frame["accepted"].all() and (frame["stage_steps"] > 0).all()
    out = write_report(frame, runs, tmp_path / "out", "harness dem protocols --cached-only")
    text = (out / "README.md").read_text()
    assert "| baseline | triaxial | 1 | 1 | yes: " in text and "(0.22)" in text and "servo_snapshot triaxial" in text
    assert pd.read_csv(out / "protocols.csv").shape[0] == 3


def test_shipped_baseline_is_the_default_config():
    run = shipped_baseline(SHIPPED, "uniaxial", [])
    from harness.dem.config import DemConfig

    default = DemConfig(pressures_pa=run["config"]["pressures_pa"]).to_dict()
    assert {k: v for k, v in run["config"].items() if k in default} == {k: default[k] for k in run["config"]}


@pytest.mark.liggghts
def test_a_cached_run_measured_by_other_code_is_measured_again_from_its_dumps(tmp_path):
    """The study's cache keeps LIGGGHTS runs; what the harness measured on them carries the code
    hash of results/dem_protocols, and a run measured at another hash is measured again."""
    import json
    import shutil

    from harness.analysis.dem_protocols import STUDY_FILE, run_one
    from harness.dem.config import DemConfig
    from harness.dem.runner import run_key
    from harness.provenance import code_hash

    from .datafiles import SMALL_CONFIG, SMALL_RUN, small_dataset

    cfg = DemConfig(**SMALL_CONFIG)
    folder = tmp_path / run_key(cfg)
    shutil.copytree(SMALL_RUN, folder / "attempt0")
    old = {"code_hash": "0123456789abcdef", "stopped": None, "wall_seconds": 42.0, "stages": [{"n_contacts": -1}]}
    (folder / STUDY_FILE).write_text(json.dumps(old))
    result = run_one(cfg, tmp_path, noise_seeds=[])
    assert result["code_hash"] == code_hash("dem_protocols") and result["wall_seconds"] == 42.0
    assert [s["n_contacts"] for s in result["stages"]] == [small_dataset().n_contacts]
    assert json.loads((folder / STUDY_FILE).read_text())["code_hash"] == result["code_hash"]
    (folder / "attempt0" / "screen.log").unlink()  # a fresh entry is read, not measured
    assert run_one(cfg, tmp_path, noise_seeds=[])["stages"] == result["stages"]


def test_noise_errors_count_only_optimal_solves(monkeypatch):
    """A noise draw whose solve is not optimal gives no f_e: the mean is over the others, and
    the report says how many were optimal."""
    import dataclasses

    import numpy as np

    import harness.inference as inference
    from harness.analysis.dem_protocols import noise_errors

    from .datafiles import small_dataset

    ds = small_dataset()
    real, calls = inference.infer, []

    def infer(*args, **kwargs):
        res = real(*args, **kwargs)
        calls.append(res.force_errors["all"].f_e)
        if len(calls) == 2:  # the second draw's solve stops short of the optimum
            return dataclasses.replace(res, solution=dataclasses.replace(res.solution, status="max_iter"))
        return res

    monkeypatch.setattr(inference, "infer", infer)
    out = noise_errors(ds, [0, 1, 2])
    assert out["n_optimal"] == 2 and out["noise_seeds"] == [0, 1, 2]
    assert out["f_e"] == pytest.approx(np.mean([calls[0], calls[2]]))
    assert out["pinned"] in (True, False)
    runs = [{"ok": True, "protocol": "baseline", "geometry": "uniaxial", "seed": 1,
             "stages": [{"pressure_pa": 1e5, "accepted": True, "stage_steps": 1, **out}]}]
    monkeypatch.setattr("harness.analysis.dem_protocols.paper_table_iv",
                        lambda: {("uniaxial", 1e5): [0.61, 0.41, 4.91]})
    frame = collect(runs)
    assert frame["n_optimal"].tolist() == [2]


def test_cli_exits_3_when_a_run_is_not_done(tmp_path, capsys):
    """`harness dem protocols` writes its report with what there is, names every run it lacks
    on stderr and exits 3 (results incomplete); 0 when every run is there."""
    from harness.cli.main import main

    common = ["dem", "protocols", "--geometries", "triaxial", "--seeds", "1", "--noise-seeds", "0",
              "--cached-only", "--cache", str(tmp_path / "runs")]
    assert main(common + ["--protocols", "baseline", "--out", str(tmp_path / "a")]) == 0
    assert main(common + ["--protocols", "baseline", "servo_snapshot", "--out", str(tmp_path / "b")]) == 3
    err = capsys.readouterr().err
    assert "not done: servo_snapshot triaxial seed 1" in err and "baseline" not in err
    assert "| baseline | triaxial | 0.1 | 1 | yes: " in (tmp_path / "b" / "README.md").read_text()
