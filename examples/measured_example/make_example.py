"""Regenerate this example folder from the real 80-sphere LIGGGHTS packing in tests/data.

Uniaxial compression to 0.1 MPa (E = 1 GPa, mu = 0.4, frictionless walls), stress noise
of the spec's level (sd E x 1e-4 diagonal, E x 5e-5 shear), 10 % of the stresses left
blank, forces removed; lengths in mm, stresses in MPa. Run from the repository root:

    python examples/measured_example/make_example.py
"""

from pathlib import Path

import numpy as np

from harness.dem.assemble import assemble_stage
from harness.dem.config import DemConfig
from harness.measured import export_measured
from harness.data.perturbations import add_stress_noise, drop_stresses

ROOT = Path(__file__).resolve().parents[2]
STAGE = ROOT / "tests" / "data" / "small_uniaxial" / "stage0"
#: from tests/datafiles.py: the servo wall's position at the dump and the run's config
WALL_POSITIONS = {"zhi": 0.00246417804301872}
CONFIG = dict(geometry="uniaxial", n_particles=80, box_edge_m=0.006, pressures_pa=(1e5,))


def main() -> Path:
    cfg = DemConfig(**CONFIG)
    meta = {"name": "measured_example", "loading": {"geometry": "uniaxial", "pressure_pa": 1e5},
            "materials": {"youngs_modulus_pa": cfg.youngs_modulus_pa, "poisson_ratio": cfg.poisson_ratio,
                          "friction_pp": cfg.friction_pp, "friction_pw": cfg.friction_pw}}
    ds = assemble_stage(STAGE, cfg, WALL_POSITIONS, meta)
    ds = add_stress_noise(ds, 1.0, np.random.default_rng([2022, 0]))
    ds = drop_stresses(ds, 0.1, np.random.default_rng([2022, 1]))
    return export_measured(ds, Path(__file__).parent, length_unit="mm", stress_unit="MPa",
                           description="80-sphere LIGGGHTS packing (tests/data/small_uniaxial), uniaxial 0.1 MPa, "
                                       "stress noise x 1, 10 % missing stresses, seed 2022; "
                                       "made by examples/measured_example/make_example.py")


if __name__ == "__main__":
    print(main())
