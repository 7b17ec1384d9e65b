"""Render a DemConfig into a LIGGGHTS run folder: the deck and the six STL walls.

Templates live in liggghts_inputs/ and use ``@@{field}`` fields (``$`` is LIGGGHTS's own).
"""

from __future__ import annotations

import hashlib
import string
from dataclasses import dataclass
from pathlib import Path

from ..paths import TEMPLATE_DIR
from .config import DemConfig

DECK_NAME = "in.compress"
#: walls in the order of the wall/gran meshes list (the mesh index of wall dumps)
WALLS = ("xlo", "xhi", "ylo", "yhi", "zlo", "zhi")
#: wall overhang beyond the cube edges, in units of the cube edge
OVERHANG = 0.1
FLOAT = "%.16e"
PAIR_COLUMNS = 25  # pos(6) id(3) force(3) force_normal(3) force_tangential(3) torque(3) delta(1) contactPoint(3)
WALL_COLUMNS = 12  # pos(6) id(3) force(3)


class _Template(string.Template):
    delimiter = "@"


@dataclass(frozen=True)
class Wall:
    name: str
    axis: int  # 0, 1, 2
    high: bool  # the +x_i wall (moves inwards when it is a servo)


def servo_walls(geometry: str) -> tuple[str, ...]:
    """Stress-controlled walls: +x3 for uniaxial, +x1, +x2, +x3 for triaxial."""
    return ("zhi",) if geometry == "uniaxial" else ("xhi", "yhi", "zhi")


def wall(name: str) -> Wall:
    return Wall(name, "xyz".index(name[0]), name.endswith("hi"))


def template_hash() -> str:
    """Hash of the deck templates (part of every run's cache key)."""
    h = hashlib.sha256()
    for path in sorted(TEMPLATE_DIR.glob("*.in")):
        h.update(path.name.encode() + path.read_bytes())
    return h.hexdigest()[:16]


def stl_square(w: Wall, edge_m: float) -> str:
    """ASCII STL of a square wall plane at 0 or edge_m, overhanging the cube."""
    lo, hi = -OVERHANG * edge_m, (1 + OVERHANG) * edge_m
    level = edge_m if w.high else 0.0
    u, v = [a for a in range(3) if a != w.axis]
    corners = []
    for cu, cv in ((lo, lo), (hi, lo), (hi, hi), (lo, hi)):
        p = [0.0, 0.0, 0.0]
        p[w.axis], p[u], p[v] = level, cu, cv
        corners.append(p)

    def facet(a, b, c):
        verts = "".join(f"      vertex {x:.12e} {y:.12e} {z:.12e}\n" for x, y, z in (a, b, c))
        return f"  facet normal 0 0 0\n    outer loop\n{verts}    endloop\n  endfacet\n"

    a, b, c, d = corners
    return f"solid {w.name}\n{facet(a, b, c)}{facet(a, c, d)}endsolid {w.name}\n"


def _force_error(force: str, wall_name: str) -> str:
    """LIGGGHTS expression |force - target| / (P A) of a servo wall (the target is -P A)."""
    return f"abs({force}+v_target_{wall_name})/(v_P*v_area_{wall_name})"


def _servo_lines(cfg: DemConfig) -> tuple[str, str, str, str]:
    """(wall fixes, servo variables, thermo columns, end-of-stage print) of the geometry."""
    L = cfg.box_edge_m
    servos = servo_walls(cfg.geometry)
    fixes, variables, thermo, prints, errors = [], [], [], [], []
    for name in WALLS:
        w = wall(name)
        if name not in servos:
            fixes.append(f"fix {name} all mesh/surface/stress file {name}.stl type 2")
            continue
        axis = " ".join("1" if a == w.axis else "0" for a in range(3))
        com = " ".join(f"{(L if a == w.axis else L / 2):.12e}" for a in range(3))
        fixes.append(
            f"fix {name} all mesh/surface/stress/servo file {name}.stl type 2 com {com} "
            f"ctrlPV force axis {axis} target_val v_target_{name} "
            f"vel_max {cfg.vel_max_m_s:.12e} kp {cfg.servo_kp}"
        )
        # components 1-3: force on the mesh, 7-9: its reference point (the wall position)
        variables.append(f"variable pos_{name} equal f_{name}[{7 + w.axis}]")
        variables.append(f"variable fw_{name} equal f_{name}[{1 + w.axis}]")
    for name in servos:
        w = wall(name)
        # current loaded face: product of the other two extents (lo walls sit at 0)
        sides = [f"v_pos_{n}" if n in servos else f"{L:.12e}" for n in WALLS[1::2] if wall(n).axis != w.axis]
        variables.append(f"variable area_{name} equal {'*'.join(sides)}")
        variables.append(f"variable target_{name} equal -v_P*v_area_{name}")
        errors.append(_force_error(f"v_fw_{name}", name))
        thermo += [f"v_pos_{name}", f"v_fw_{name}"]
        prints.append(f"{name}=${{pos_{name}}},${{fw_{name}}}")
    variables.append(f"variable ferr equal {'+'.join(errors)}")
    # the same error from wall forces averaged over the last AVERAGE_STEPS steps: a wall caught
    # in a step-to-step oscillation has a large instantaneous error but the right mean force
    variables.append(f"fix fwave all ave/time 1 {AVERAGE_STEPS} {AVERAGE_STEPS} "
                     + " ".join(f"v_fw_{n}" for n in servos))
    mean = ["f_fwave"] if len(servos) == 1 else [f"f_fwave[{i + 1}]" for i in range(len(servos))]
    variables.append("variable ferr_ave equal " + "+".join(_force_error(m, n) for m, n in zip(mean, servos)))
    return "\n".join(fixes), "\n".join(variables), " ".join(thermo), " ".join(prints)


#: steps over which the wall forces are averaged for the switch to the gentle servo gain
AVERAGE_STEPS = 10
#: servo gain while a stage settles: the walls stay put (LIGGGHTS refuses kp = ki = kd = 0)
HOLD_KP = 1e-12


def _set_gain(cfg: DemConfig, kp: float, quoted: bool = False) -> str:
    """fix_modify lines setting every servo wall's kp (one quoted argument each for an ``if``)."""
    lines = [f"fix_modify {w} servo/ctrlParam {kp:.6e} 0 0" for w in servo_walls(cfg.geometry)]
    return " ".join(f'"{line}"' for line in lines) if quoted else "\n".join(lines)


def _friction_fix(mu_pp: float, mu_pw: float) -> str:
    """The property/global fix of the friction coefficients (types 1 = particles, 2 = walls)."""
    return f"fix m4 all property/global coefficientFriction peratomtypepair 2 {mu_pp} {mu_pw} {mu_pw} {mu_pw}"


def render(cfg: DemConfig, run_dir: Path) -> Path:
    """Write the deck and wall meshes of ``cfg`` into ``run_dir``; return the deck path."""
    run_dir.mkdir(parents=True, exist_ok=True)
    L = cfg.box_edge_m
    for name in WALLS:
        (run_dir / f"{name}.stl").write_text(stl_square(wall(name), L))
    wall_fixes, servo_variables, thermo_walls, walls_print = _servo_lines(cfg)
    stage_template = _Template((TEMPLATE_DIR / "stage.in").read_text())
    box_volume = L**3
    damped = cfg.damping_kg_s is not None
    # (stage name, pressure, index into pressures_pa): a lubricated preparation is one more
    # stage at the first pressure, before the friction is raised to friction_pp
    plan = [(str(k), p, k) for k, p in enumerate(cfg.pressures_pa)]
    if cfg.prep_friction_pp is not None:
        plan.insert(0, ("prep", cfg.pressures_pa[0], 0))
    stages = []
    for name, p, k in plan:
        first = name == plan[0][0]
        stage_dir = f"stage{name}"
        (run_dir / stage_dir).mkdir(exist_ok=True)
        ke_tol = f"{cfg.ke_tol * p * box_volume * p / cfg.youngs_modulus_pa:.6e}"
        rest_test = (f"${{ferr_ave}} < {cfg.force_tol:.6e}" if cfg.snapshot == "servo"
                     else f"(${{kenow}} < {ke_tol}) && (${{ferr}} < {cfg.force_tol:.6e})")
        stages.append(stage_template.substitute(
            k=name, pressure=f"{p:.12e}", dt=f"{cfg.timestep_s(p):.12e}",
            damp_on=f"fix damp all viscous {cfg.damping_kg_s:.12e}" if damped else "# no viscous damping",
            damp_off="unfix damp" if damped else "# (no viscous damping to remove)",
            spin_zero="set group all omegax 0.0 omegay 0.0 omegaz 0.0" if damped else "# (no spin zeroing either)",
            max_chunks=max(1, cfg.max_stage_steps // cfg.chunk_steps) + (cfg.approach_chunks if first else 0),
            chunk_steps=cfg.steps(cfg.chunk_steps, p), rest_test=rest_test, stage_dir=stage_dir,
            atom_floats=" ".join([FLOAT] * 17),
            pair_columns=" ".join(f"c_pgl[{i}]" for i in range(1, PAIR_COLUMNS + 1)),
            pair_format=" ".join([FLOAT] * 6 + ["%.0f"] * 3 + [FLOAT] * 16),
            wall_columns=" ".join(f"c_wgl[{i}]" for i in range(1, WALL_COLUMNS + 1)),
            wall_format=" ".join([FLOAT] * 6 + ["%.0f"] * 3 + [FLOAT] * 3),
            walls_print=walls_print, settle_steps=cfg.steps(cfg.settle_steps, p),
            servo_gentle=_set_gain(cfg, cfg.relax_kp(p), quoted=True),
            servo_start=_set_gain(cfg, cfg.servo_kp if first else cfg.relax_kp(p)),
            servo_hold=("# the servo keeps working while the snapshot is taken (snapshot = servo)"
                        if cfg.snapshot == "servo" else _set_gain(cfg, HOLD_KP)),
        ))
        if name == "prep":
            stages.append(f"# ---- preparation done: friction {cfg.prep_friction_pp} -> {cfg.friction_pp} ----\n"
                          + _friction_fix(cfg.friction_pp, cfg.friction_pw)
                          + f'\nprint "HARNESS FRICTION {cfg.friction_pp}"')
    r_large = cfg.radius_m * cfg.size_ratio
    mono = cfg.size_ratio == 1.0
    seeds = cfg.liggghts_seeds
    margin = 0.2 * L
    deck = _Template((TEMPLATE_DIR / "compress.in").read_text()).substitute(
        geometry=cfg.geometry, n_particles=cfg.n_particles,
        dom_lo=f"{-margin:.12e}", dom_hi=f"{L + margin:.12e}",
        skin=f"{0.4 * cfg.radius_m:.12e}",
        E=f"{cfg.youngs_modulus_pa:.12e}", nu=cfg.poisson_ratio, e=cfg.restitution,
        friction=_friction_fix(cfg.friction_pp if cfg.prep_friction_pp is None else cfg.prep_friction_pp,
                               cfg.friction_pw), dt=f"{cfg.timestep_s():.12e}",
        wall_fixes=wall_fixes, L=f"{L:.12e}", rho=cfg.density_kg_m3,
        seed1=seeds[0], seed2=seeds[1], seed3=seeds[2], seed4=seeds[3],
        r_small=f"{cfg.radius_m:.12e}", r_large=f"{r_large:.12e}",
        frac_small=1.0 if mono else 0.5, frac_large=0.0 if mono else 0.5,
        first_pressure=f"{cfg.pressures_pa[0]:.12e}",
        servo_variables=servo_variables, thermo_walls=thermo_walls,
        thermo_every=cfg.thermo_every, stages="\n".join(stages),
    )
    path = run_dir / DECK_NAME
    path.write_text(deck)
    return path
