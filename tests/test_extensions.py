"""The extension mechanism: outside perturbations, metrics and methods register like the
built-ins, are checked when they register, run in scenarios, and leave other points cached."""

from __future__ import annotations

import textwrap
from pathlib import Path

import numpy as np
import pytest

from harness.dem.assemble import assemble_stage
from harness.dem.config import DemConfig
from harness.errors import UserError
from harness.registry import METHODS, METRICS, PERTURBATIONS, RegistrationError
from harness.sweep.cache import PointCache
from harness.report.regenerate import run_scenarios
from harness.sweep.spec import ScenarioError, load_scenario

from .datafiles import SMALL_CONFIG, SMALL_STAGE, SMALL_WALL_POSITIONS

REPO = Path(__file__).resolve().parents[1]

PLUGIN = '''
"""An outside error source and an outside metric, registered without touching harness/."""
import numpy as np
from harness.registry import METRICS, PERTURBATIONS


@PERTURBATIONS.register("wall_stress_bias_test", draws=False, bounds={"factor": (0.0, 10.0)})
def wall_stress_bias(ds, *, rng, factor):
    """Stresses of the particles touching a wall multiplied by factor (a boundary artefact)."""
    touching = np.zeros(ds.n_particles, bool)
    touching[ds.contact_p[ds.is_wall_contact]] = True
    stress = ds.stress_pa.copy()
    stress[touching] *= factor
    return ds.replace(stress_pa=stress)


@METRICS.register("max_force_error_test", unit="1", label="max error")
def max_force_error(ev):
    """Largest | |f| - |f_GT| | over the true contacts, divided by <|f_GT|>."""
    t = ev.true_contacts
    d = np.linalg.norm(ev.forces_n[t], axis=1) - np.linalg.norm(ev.measured.force_n[t], axis=1)
    return float(np.abs(d).max() / ev.mean_true_n)
'''


def scenario(folder: Path, name: str, body: str) -> Path:
    path = folder / f"{name}.toml"
    path.write_text(textwrap.dedent(body))
    return path


def test_outside_step_and_metric_run_and_other_points_stay_cached(tmp_path, small_folder):
    cache = PointCache(tmp_path / "cache")
    unrelated = load_scenario(scenario(tmp_path, "unrelated", f"""
        title = "unrelated"
        dataset = "{small_folder}"
        seed = 1
        replicates = 2
        [[chain]]
        step = "stress_noise"
        scale = 1.0
        """))
    first = run_scenarios([unrelated], tmp_path / "results", cache, executor="serial")
    assert first.summary.n_computed == 2
    (tmp_path / "my_errors.py").write_text(PLUGIN)
    new = load_scenario(scenario(tmp_path, "wallbias", f"""
        title = "wall bias"
        dataset = "{small_folder}"
        plugins = ["my_errors.py"]
        [[chain]]
        step = "wall_stress_bias_test"
        factor = "$factor"
        [sweep]
        factor = [1.0, 1.5]
        [outputs]
        metrics = ["f_e", "max_force_error_test"]
        """))
    entry = PERTURBATIONS.get("wall_stress_bias_test")
    assert entry.origin.startswith("file ") and entry.capabilities["params"] == ["factor"]
    regen = run_scenarios([new], tmp_path / "results", cache, executor="serial")
    assert regen.written == ["wallbias"] and not regen.summary.failures
    metrics = {r.point.labels["factor"]: r.outcome["metrics"] for r in regen.summary.records}
    assert metrics[1.0]["max_force_error_test"] < 1e-5 < metrics[1.5]["max_force_error_test"]
    assert metrics[1.5]["f_e"] > 0.01
    # the unrelated scenario: every point from the cache (its metrics re-measured from the
    # stored forces, since a metric was added), no solve
    again = run_scenarios([unrelated], tmp_path / "results", cache, executor="serial")
    assert again.summary.n_computed == 0 and again.summary.n_cached == 2
    rec = again.summary.records[0]
    assert "max_force_error_test" in rec.outcome["metrics"]
    assert rec.outcome["metrics"]["f_e"] == first.summary.records[0].outcome["metrics"]["f_e"]


def test_a_step_named_by_file_and_function(tmp_path, small_folder):
    (tmp_path / "steps.py").write_text(textwrap.dedent('''
        def halve(ds, *, rng, frac=0.5):
            return ds.replace(stress_pa=ds.stress_pa * frac)
        '''))
    s = load_scenario(scenario(tmp_path, "spec", f"""
        title = "spec"
        dataset = "{small_folder}"
        [[chain]]
        step = "{tmp_path / 'steps.py'}:halve"
        """))
    regen = run_scenarios([s], tmp_path / "results", PointCache(None), executor="serial")
    assert regen.summary.records[0].outcome["metrics"]["f_e"] == pytest.approx(0.5, rel=1e-3)


def test_contracts_are_checked_when_a_piece_registers():
    with pytest.raises(RegistrationError, match=r"perturbation 'bad_step_test' .*keyword argument 'rng'"):
        PERTURBATIONS.register("bad_step_test", lambda ds, scale: ds)
    with pytest.raises(RegistrationError, match=r"bounds for unknown parameter.*'sigma'"):
        PERTURBATIONS.register("bad_bounds_test", lambda ds, *, rng, scale: ds, bounds={"sigma": (0, 1)})
    with pytest.raises(RegistrationError, match="declare unit="):
        METRICS.register("bad_metric_test", lambda ev: 0.0, label="x")
    with pytest.raises(RegistrationError, match="a method takes"):
        METHODS.register("bad_method_test", lambda measured: None)
    with pytest.raises(RegistrationError, match="already registered by built-in"):
        PERTURBATIONS.register("stress_noise", lambda ds, *, rng: ds)


def test_a_plugin_that_does_not_import_is_named(tmp_path, small_folder):
    path = scenario(tmp_path, "broken", f"""
        title = "broken"
        dataset = "{small_folder}"
        plugins = ["no_such_module_for_harness"]
        """)
    with pytest.raises(ScenarioError, match="plugins: cannot import 'no_such_module_for_harness'"):
        load_scenario(path)
    with pytest.raises(UserError, match=r"no_such_file.py"):
        PERTURBATIONS.get(f"{tmp_path}/no_such_file.py:step")


@pytest.mark.parametrize("body, message", [
    ('[[chain]]\nstep = "stress_noize"\nscale = 1.0', "unknown perturbation 'stress_noize'; registered: .*centre_noise"),
    ('[[chain]]\nstep = "stress_noise"\nsigma = 1.0', "unknown parameter.s. sigma; missing scale; its parameters: scale"),
    ('[[chain]]\nstep = "missing_contacts"\nn_c = -0.1', r"n_c = -0.1 is outside \[0, 1\]"),
    ('[outputs]\nplot = "curv"', "outputs.plot = 'curv': unknown plot; choose from curve, binned, pdf, regression"),
    ('[outputs]\nplot = "curve"\nx = "n_p"\ny = ["f_ee"]', "outputs.y: 'f_ee' is not a metric; choose from f_e"),
    ('[outputs]\nmetrics = ["theta_e"]', "unknown metric 'theta_e'; choose from theta_e_deg"),
    ('[outputs]\ncolour = "red"', "outputs.colour: unknown key; known: plot"),
    ('[inference]\ntoll = 1e-4', "inference: unknown setting.s. toll"),
    ('[inference]\nmethod = "no_such_method"', "unknown method 'no_such_method'; registered: .*method1"),
    ('[[chain]]\nstep = "missing_stresses"\nn_p = "$n_p"\n[sweep]\nn_p = [0.1]\n[[cases.m]]\nlabel = "a"\n'
     'dataset = "x"\n[[expect]]\nmetric = "f_e"\ntrend = "up"',
     "trend 'up'; choose from increasing"),
])
def test_scenario_mistakes_are_named_before_any_point_runs(tmp_path, small_folder, body, message):
    path = scenario(tmp_path, "bad", f'title = "bad"\ndataset = "{small_folder}"\n' + body + "\n")
    with pytest.raises(ScenarioError, match=message) as err:
        load_scenario(path)
    assert str(path) in str(err.value)


def test_every_way_to_make_a_dataset_is_a_reader(tmp_path):
    """The shipped format, measured data, a LIGGGHTS run folder and LAMMPS dumps all come
    through harness.io.readers.read_dataset, each detected from what its folder holds."""
    import json
    import shutil

    from harness.io.readers import read_dataset, reader_for

    from .datafiles import SMALL_RUN

    run = tmp_path / "run"
    shutil.copytree(SMALL_RUN, run)
    (run / "config.json").write_text(json.dumps(SMALL_CONFIG))
    ds = read_dataset(run / "stage0")
    ref = assemble_stage(SMALL_STAGE, DemConfig(**SMALL_CONFIG), SMALL_WALL_POSITIONS, {})
    np.testing.assert_array_equal(ds.force_n, ref.force_n)
    np.testing.assert_array_equal(ds.contact_point_m, ref.contact_point_m)
    saved = ds.save(tmp_path / "saved")
    assert reader_for(run / "stage0").name == "liggghts" and reader_for(saved).name == "harness"
    assert reader_for(REPO / "examples" / "measured_example").name == "measured"
    assert reader_for(REPO / "tests" / "data" / "lammps_small").name == "lammps"
    (run / "config.json").unlink()
    with pytest.raises(UserError, match="no config.json"):
        read_dataset(run / "stage0")


def test_code_hashes_follow_module_attributes_and_compiled_kernels():
    """The ipm back-end calls its cone algebra as ``cones.scale(...)``, numba-compiled
    functions of another module: their sources must be in the back-end's code hash, so
    a change to them re-runs the points they solved."""
    from harness.inference.solvers import ipm_
    from harness.registry import _closure_sources

    sources = "".join(_closure_sources(ipm_.solve))
    assert "def scale(starts" in sources and "def nt_scaling(" in sources
    assert "def factor(self, values" in sources  # a class reached by name, as before


def test_code_hashes_follow_imports_inside_functions():
    """The built-in methods import the inference API inside a function (an import cycle
    otherwise): the problem builder and the fallback chain they run must be in their key."""
    from harness.inference import methods
    from harness.registry import _closure_sources

    sources = "".join(_closure_sources(methods._eq12))
    assert "def build_problem(" in sources and "def _refuted(" in sources and "def infer(" in sources
