"""Real LIGGGHTS output kept for the tests (one place, as in MDAnalysis's datafiles)."""

from pathlib import Path

DATA = Path(__file__).parent / "data"
#: an 80-sphere uniaxial compression to 0.1 MPa, run with this harness's deck
SMALL_RUN = DATA / "small_uniaxial"
SMALL_STAGE = SMALL_RUN / "stage0"
SMALL_ATOMS = SMALL_STAGE / "atoms.dump"
SMALL_PAIRS = SMALL_STAGE / "pairs.dump"
SMALL_WALLS = SMALL_STAGE / "walls.dump"
SMALL_LOG = SMALL_RUN / "screen.log"
#: position of its servo wall at the dump (from the log's DUMPED marker)
SMALL_WALL_POSITIONS = {"zhi": 0.00246417804301872}
SMALL_CONFIG = dict(geometry="uniaxial", n_particles=80, box_edge_m=0.006, pressures_pa=(1e5,))

#: the materials the 80-sphere stage is assembled with unless a test says otherwise
SMALL_MATERIALS = {"youngs_modulus_pa": 1e9, "friction_pp": 0.4}


def small_dataset(materials: dict | None = None):
    """The 80-sphere stage assembled as `harness dem run` does (uniaxial, 0.1 MPa), with
    SMALL_MATERIALS or ``materials``."""
    from harness.dem.assemble import assemble_stage
    from harness.dem.config import DemConfig

    return assemble_stage(SMALL_STAGE, DemConfig(**SMALL_CONFIG), SMALL_WALL_POSITIONS,
                          {"name": "small", "loading": {"geometry": "uniaxial", "pressure_pa": 1e5},
                           "materials": SMALL_MATERIALS if materials is None else materials})
