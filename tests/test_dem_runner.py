"""Deck rendering, and end-to-end LIGGGHTS runs (skipped when the binary is absent)."""

import time

import pytest

from harness.dem.config import DemConfig
from harness.dem.deck import render, servo_walls
from harness.dem.runner import DemRunError, run_dem
from harness.errors import UserError

from .datafiles import SMALL_CONFIG


def test_deck_carries_every_parameter(tmp_path):
    cfg = DemConfig(geometry="triaxial", pressures_pa=(1e5, 5e5, 1e6), youngs_modulus_pa=1e10, poisson_ratio=0.25,
                    friction_pp=0.3, friction_pw=0.01, restitution=0.2, density_kg_m3=2600.0, size_ratio=1.4, seed=7)
    deck = render(cfg, tmp_path).read_text()
    assert "youngsModulus peratomtype 1.000000000000e+10 1.000000000000e+10" in deck
    assert "poissonsRatio peratomtype 0.25 0.25" in deck
    assert "coefficientFriction peratomtypepair 2 0.3 0.01 0.01 0.01" in deck
    assert "coefficientRestitution peratomtypepair 2 0.2 0.2 0.2 0.2" in deck
    assert f"timestep        {cfg.timestep_s():.12e}" in deck
    assert all(f"timestep {cfg.timestep_s(p):.12e}" in deck for p in cfg.pressures_pa)
    assert cfg.timestep_s(1e6) < cfg.timestep_s(1e5)
    assert f"radius constant {cfg.radius_m * 1.4:.12e}" in deck
    assert deck.count("mesh/surface/stress/servo") == 3 and servo_walls("triaxial") == ("xhi", "yhi", "zhi")
    assert all(f"HARNESS STAGE {k} START" in deck for k in range(3))
    assert all((tmp_path / f"{w}.stl").is_file() for w in ("xlo", "xhi", "ylo", "yhi", "zlo", "zhi"))
    assert "@{" not in deck.split("\n", 3)[3]


def test_rayleigh_timestep():
    cfg = DemConfig()
    assert cfg.rayleigh_time_s == pytest.approx(4.23e-6, rel=1e-3)
    # at equal P/E the step scales with the Rayleigh time, i.e. as E^(-1/2)
    stiff = DemConfig(youngs_modulus_pa=5e11, pressures_pa=(5e7,))
    assert stiff.timestep_s() == pytest.approx(cfg.timestep_s() / 500**0.5)
    # small P/E: the plain Rayleigh criterion
    assert DemConfig(pressures_pa=(1e3,)).timestep_s() == pytest.approx(0.12 * cfg.rayleigh_time_s)


def test_servo_gain_near_target_bounds_the_wall_step():
    # the paper's packing keeps the full gain at every pressure of the grid
    soft = DemConfig(pressures_pa=(1e5, 5e5, 1e6, 1e7, 5e7))
    assert all(soft.relax_kp(p) == 1.0 for p in soft.pressures_pa)
    # a 500x stiffer, nearly elastic one (little contact damping): the wall moves per step
    # by servo_step_overlap of the overlap scale
    stiff = DemConfig(youngs_modulus_pa=5e11, restitution=0.9)
    kp = stiff.relax_kp(1e5)
    assert kp < 0.5
    per_step = stiff.vel_max_m_s * kp * stiff.timestep_s(1e5)
    assert per_step == pytest.approx(stiff.servo_step_overlap * stiff.radius_m * (1e5 / 5e11) ** (2 / 3))


def test_servo_gain_bounds_the_damping_feedback(tmp_path):
    # at E = 500 GPa, 0.1 MPa the full gain fed the wall-contact damping back with a gain > 1
    cfg = DemConfig(youngs_modulus_pa=5e11, pressures_pa=(1e5, 5e5))
    f_c = 1e5 * (2 * cfg.radius_m) ** 2
    full = cfg.wall_damping_kg_s(f_c) * cfg.vel_max_m_s / f_c
    assert full > 1.0
    assert full * cfg.relax_kp(1e5) == pytest.approx(cfg.servo_damping_gain)
    # the Hertz damping grows with the overlap: a larger force, a larger gamma_n
    assert cfg.wall_damping_kg_s(10 * f_c) > cfg.wall_damping_kg_s(f_c)
    deck = render(cfg, tmp_path).read_text()
    assert 'if "${ferr_ave} < 0.5"' in deck and "fix fwave all ave/time 1 10 10 v_fw_zhi" in deck
    # the second stage starts at its gentle gain, the first at the full one
    assert f"fix_modify zhi servo/ctrlParam {cfg.relax_kp(5e5):.6e} 0 0\nvariable chunk1" in deck
    assert f"fix_modify zhi servo/ctrlParam {cfg.servo_kp:.6e} 0 0\nvariable chunk0" in deck


def test_first_stage_has_time_for_the_approach(tmp_path):
    # at vel_max a wall crosses the box within the extra chunks, whatever E
    for E in (1e9, 5e11):
        cfg = DemConfig(youngs_modulus_pa=E)
        chunk_s = cfg.steps(cfg.chunk_steps, cfg.pressures_pa[0]) * cfg.timestep_s()
        assert cfg.approach_chunks * chunk_s * cfg.vel_max_m_s >= cfg.box_edge_m
    cfg = DemConfig(youngs_modulus_pa=5e11, pressures_pa=(1e5, 1e6))
    deck = render(cfg, tmp_path).read_text()
    limit = cfg.max_stage_steps // cfg.chunk_steps
    assert f"variable chunk0 loop {limit + cfg.approach_chunks}" in deck
    assert f"variable chunk1 loop {limit}\n" in deck


@pytest.mark.parametrize("bad", [dict(geometry="shear"), dict(pressures_pa=(1e6, 1e5)), dict(pressures_pa=()),
                                 dict(size_ratio=0.5), dict(n_particles=0)])
def test_bad_config_is_a_clear_error(bad):
    with pytest.raises(UserError):
        DemConfig(**bad)


def test_unknown_config_key(tmp_path):
    path = tmp_path / "c.toml"
    path.write_text("[dem]\ngeometry = 'uniaxial'\nyoungs_modulus = 1e9\n")
    with pytest.raises(UserError, match=r"c.toml: unknown DEM parameter\(s\) \['youngs_modulus'\]"):
        DemConfig.from_toml(path)


@pytest.mark.liggghts
def test_small_packing_end_to_end_and_cached(tmp_path):
    cfg = DemConfig(**SMALL_CONFIG)
    started = time.time()
    result = run_dem(cfg, cache_dir=tmp_path)
    assert time.time() - started < 60
    assert not result.cached
    (ds,) = result.datasets
    assert ds.n_particles == 80
    assert ds.meta["equilibrium"]["equilibrium_residual"] <= 1e-6
    assert ds.meta["provenance"]["liggghts_version"].startswith("LIGGGHTS-PUBLIC 3.8.0")
    started = time.time()
    again = run_dem(cfg, cache_dir=tmp_path)
    assert again.cached and time.time() - started < 5
    assert again.datasets[0].n_contacts == ds.n_contacts


@pytest.mark.liggghts
def test_state_not_at_rest_is_refused(tmp_path):
    # stop the loading after 30,000 steps: the packing is still moving when dumped
    cfg = DemConfig(**SMALL_CONFIG, chunk_steps=30000, max_stage_steps=30000, settle_steps=1, approach_crossings=0)
    with pytest.raises(DemRunError, match=r"not at rest: \|K_eq f\|/\|K_st f\| = .*rest criterion was never met"):
        run_dem(cfg, cache_dir=tmp_path, max_attempts=1)
    attempts = list(tmp_path.glob("*/attempt0/screen.log"))
    assert attempts and "NOTRELAXED" in attempts[0].read_text()


@pytest.mark.liggghts
def test_two_mpi_ranks(tmp_path):
    result = run_dem(DemConfig(**SMALL_CONFIG), cache_dir=tmp_path, n_procs=2)
    assert "2 by 1 by 1 MPI" in (result.folder / "attempt0" / "screen.log").read_text() or \
        "1 by 2 by 1 MPI" in (result.folder / "attempt0" / "screen.log").read_text() or \
        "1 by 1 by 2 MPI" in (result.folder / "attempt0" / "screen.log").read_text()
    assert result.datasets[0].meta["equilibrium"]["equilibrium_residual"] <= 1e-6


@pytest.mark.liggghts
def test_liggghts_error_is_reported(tmp_path, monkeypatch):
    from harness.dem import runner

    # an impossible deck: a negative Young's modulus is refused by LIGGGHTS itself
    monkeypatch.setattr(runner, "render", lambda cfg, d: (render(cfg, d), (d / "in.compress").write_text(
        (d / "in.compress").read_text().replace("youngsModulus peratomtype", "youngsModulus peratomtype -"))))
    with pytest.raises(DemRunError, match=r"ERROR.*\n  run folder: .*\n  log tail:"):
        run_dem(DemConfig(**SMALL_CONFIG), cache_dir=tmp_path, max_attempts=1)


def test_missing_binary_gives_install_hint(tmp_path, monkeypatch):
    from harness.dem import runner

    monkeypatch.setattr(runner, "LIGGGHTS", "liggghts-not-installed")
    runner.liggghts_version.cache_clear()
    try:
        with pytest.raises(DemRunError, match="apt-get install -y --no-install-recommends liggghts"):
            run_dem(DemConfig(**SMALL_CONFIG), cache_dir=tmp_path)
    finally:
        runner.liggghts_version.cache_clear()


def test_cli_help_for_every_command(capsys):
    from harness.cli.main import main

    for argv in (["--help"], ["dem", "run", "--help"], ["dataset", "info", "--help"], ["dataset", "list", "--help"]):
        with pytest.raises(SystemExit) as exit_:
            main(argv)
        assert exit_.value.code == 0
    assert "usage" in capsys.readouterr().out


def test_protocol_fields_reach_the_deck(tmp_path):
    base = render(DemConfig(pressures_pa=(1e5, 5e5)), tmp_path / "base").read_text()
    assert "fix damp all viscous" in base and "set group all omegax 0.0" in base and "HARNESS STAGE prep" not in base
    # a lubricated preparation: a first stage at mu = 0, then the friction is raised and stage 0 relaxes again
    lub = render(DemConfig(pressures_pa=(1e5, 5e5), prep_friction_pp=0.0), tmp_path / "lub").read_text()
    prep, rest = lub.split("# ---- preparation done")
    assert "coefficientFriction peratomtypepair 2 0.0 0.0 0.0 0.0" in prep and "HARNESS STAGE prep START" in prep
    assert "coefficientFriction peratomtypepair 2 0.4 0.0 0.0 0.0" in rest and "HARNESS STAGE 0 START" in rest
    # contact damping only: no viscous damping and no spin zeroing
    bare = render(DemConfig(damping_time_s=None), tmp_path / "bare").read_text()
    assert "fix damp all viscous" not in bare and "set group all omegax" not in bare and "unfix damp" not in bare
    # a snapshot while the servo works: dumped on the averaged force error alone, the walls not held
    servo = render(DemConfig(snapshot="servo", force_tol=1e-3), tmp_path / "servo").read_text()
    assert 'if "${ferr_ave} < 1.000000e-03" then' in servo and "servo/ctrlParam 1.000000e-12" not in servo
    assert "servo/ctrlParam 1.000000e-12" in base


@pytest.mark.parametrize("bad, match", [({"prep_friction_pp": -0.1}, "prep_friction_pp must be >= 0"),
                                        ({"snapshot": "moving"}, "snapshot must be one of"),
                                        ({"damping_time_s": 0.0}, "damping_time_s must be positive or None")])
def test_protocol_fields_are_checked(bad, match):
    with pytest.raises(UserError, match=match):
        DemConfig(**bad)
