"""The DEM configuration: every physical and numerical parameter of a compression run.

Defaults are the paper's set-up (spec section 6): 591 spheres of radius 0.5 mm in a
10 mm cube, rho = 2500 kg/m^3, E = 1 GPa, nu = 0.2, e = 0.1, mu_pp = 0.4, mu_pw = 0.
"""

from __future__ import annotations

import dataclasses
import hashlib
import json
import math
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from ..errors import UserError
from ..files import read_toml

GEOMETRIES = ("uniaxial", "triaxial")

#: the fields that say which packing is made (the rest only say how it is brought to rest,
#: which the equilibrium acceptance certifies on the result)
PHYSICAL_FIELDS = ("geometry", "pressures_pa", "n_particles", "radius_m", "size_ratio", "density_kg_m3",
                   "youngs_modulus_pa", "poisson_ratio", "restitution", "friction_pp", "friction_pw",
                   "box_edge_m", "seed", "prep_friction_pp", "snapshot")
#: how the deck takes its snapshot: after the packing came to rest, or while the servo works
SNAPSHOTS = ("rest", "servo")


@dataclass(frozen=True)
class DemConfig:
    """One LIGGGHTS compression run, loaded in stages (one snapshot per pressure)."""

    geometry: str = "uniaxial"
    pressures_pa: tuple[float, ...] = (1.0e5,)
    n_particles: int = 591
    radius_m: float = 5.0e-4
    #: radius of the large species / radius_m; 1.0 = monodisperse (number fraction 1:1)
    size_ratio: float = 1.0
    density_kg_m3: float = 2500.0
    youngs_modulus_pa: float = 1.0e9
    poisson_ratio: float = 0.2
    restitution: float = 0.1
    friction_pp: float = 0.4
    friction_pw: float = 0.0
    box_edge_m: float = 0.01
    seed: int = 1
    #: time step = safety x Rayleigh time of the smallest particle x the stage factor
    #: min(1, (timestep_pe_ref / (P/E))^(1/6)): Hertz contacts stiffen as overlap^(1/2),
    #: i.e. as (P/E)^(1/3), so their period shrinks as (P/E)^(-1/6) (None: no factor)
    timestep_safety: float = 0.12
    timestep_pe_ref: float | None = 2e-6
    #: servo wall speed limit (m/s); None = 0.1 m/s whatever E. (Scaling it as sqrt(E) made
    #: the wall hit loose spheres so hard at E = 100 GPa that the impacts rivalled the target force.)
    servo_vel_max_m_s: float | None = None
    servo_kp: float = 1.0
    #: once a stage's servo error is below 0.5, a wall moves per step by at most this fraction of
    #: the Hertz overlap scale R (P/E)^(2/3) (see relax_kp); above it a stiff packing's wall chatters
    servo_step_overlap: float = 0.05
    #: ... and a wall's speed change per step changes the viscous part of its contact forces
    #: by at most this fraction of the target (see relax_kp); above 1 the wall oscillates
    #: from step to step at twice the target force (seen at E = 500 GPa, 0.1 MPa)
    servo_damping_gain: float = 0.3
    #: Step counts below are in base steps (safety x Rayleigh time): a stage with a smaller
    #: step runs proportionally more steps, so its physical times are the same.
    #: viscous damping time constant while relaxing (s): about the inertial time
    #: d sqrt(rho / P) of a grain at 0.1 MPa (and 300 Rayleigh steps at E = 1 GPa). In
    #: Rayleigh steps it made a 100 GPa packing so overdamped that it crept for 10^6 steps.
    #: None: no artificial dissipation at all (no fix viscous, no zeroing of spins after each
    #: chunk); only the contact damping of the restitution coefficient removes energy.
    damping_time_s: float | None = 1.5e-4
    #: particle-particle friction while the first stage is compressed and relaxed (a
    #: lubricated preparation); the packing is then relaxed again at friction_pp. None: friction_pp throughout.
    prep_friction_pp: float | None = None
    #: "rest": dump once the kinetic energy and the servo error meet the rest criteria, after
    #: settling with the walls held; "servo": dump as soon as the servo error averaged over 10
    #: steps is below force_tol, the servo still working (then settle_steps runs with the servo on)
    snapshot: str = "rest"
    #: relaxation is checked every chunk_steps; a stage gives up after max_stage_steps,
    #: plus, for the first stage, the time a wall needs to cross the box approach_crossings
    #: times at vel_max (loose spheres pushed ahead of it slow it to about half of vel_max,
    #: and it travels about L / 2)
    chunk_steps: int = 20000
    max_stage_steps: int = 600_000
    approach_crossings: float = 1.0
    #: damped steps after the rest criterion is met; the dump is at the last of them
    settle_steps: int = 20000
    #: rest when KE < ke_tol x (P V_box) (P/E) and every servo force is within force_tol
    ke_tol: float = 1e-17
    force_tol: float = 1e-9
    thermo_every: int = 2000

    def __post_init__(self) -> None:
        if self.geometry not in GEOMETRIES:
            raise UserError(f"geometry must be one of {GEOMETRIES}, not {self.geometry!r}")
        if not self.pressures_pa or any(p <= 0 for p in self.pressures_pa):
            raise UserError(f"pressures_pa must be a non-empty list of positive values, got {self.pressures_pa}")
        if list(self.pressures_pa) != sorted(self.pressures_pa):
            raise UserError(f"pressures_pa must increase (one run loads in stages): {self.pressures_pa}")
        for name in ("n_particles", "radius_m", "density_kg_m3", "youngs_modulus_pa", "box_edge_m",
                     "timestep_safety", "chunk_steps", "max_stage_steps", "settle_steps"):
            if not getattr(self, name) > 0:
                raise UserError(f"{name} must be positive, got {getattr(self, name)}")
        if self.damping_time_s is not None and not self.damping_time_s > 0:
            raise UserError(f"damping_time_s must be positive or None (no viscous damping), got {self.damping_time_s}")
        for name in ("friction_pp", "friction_pw", "prep_friction_pp"):
            value = getattr(self, name)
            if value is not None and not value >= 0:
                raise UserError(f"{name} must be >= 0, got {value}")
        if self.snapshot not in SNAPSHOTS:
            raise UserError(f"snapshot must be one of {SNAPSHOTS}, not {self.snapshot!r}")
        if not 0.0 < self.restitution <= 1.0:
            raise UserError(f"restitution must be in (0, 1], got {self.restitution}")
        if self.size_ratio < 1.0:
            raise UserError(f"size_ratio must be >= 1 (large / small radius), got {self.size_ratio}")
        object.__setattr__(self, "pressures_pa", tuple(float(p) for p in self.pressures_pa))

    # ---- derived numbers --------------------------------------------------------------

    @property
    def shear_modulus_pa(self) -> float:
        return self.youngs_modulus_pa / (2.0 * (1.0 + self.poisson_ratio))

    @property
    def rayleigh_time_s(self) -> float:
        """Rayleigh wave time of the smallest sphere: pi R sqrt(rho/G) / (0.1631 nu + 0.8766)."""
        return (math.pi * self.radius_m * math.sqrt(self.density_kg_m3 / self.shear_modulus_pa)
                / (0.1631 * self.poisson_ratio + 0.8766))

    def timestep_s(self, pressure_pa: float | None = None) -> float:
        """Time step (s) of the stage at ``pressure_pa`` (default: the first stage)."""
        p = self.pressures_pa[0] if pressure_pa is None else pressure_pa
        factor = 1.0
        if self.timestep_pe_ref is not None:
            factor = min(1.0, (self.timestep_pe_ref / (p / self.youngs_modulus_pa)) ** (1.0 / 6.0))
        return self.base_timestep_s * factor

    @property
    def vel_max_m_s(self) -> float:
        if self.servo_vel_max_m_s is not None:
            return self.servo_vel_max_m_s
        return 0.1

    def relax_kp(self, pressure_pa: float) -> float:
        """Servo gain near the target at ``pressure_pa``.

        The wall moves vel_max kp err per second, so per step by vel_max kp dt at err = 1; the
        packing's stiffness sets the length that matters, the overlap scale R (P/E)^(2/3). At
        E = 1 GPa, P = 0.1 MPa and the plain Rayleigh step, kp = 1 moved the wall by 0.047 of
        it per step and came to rest without overshoot; a 100x stiffer packing chattered.
        """
        overlap = self.radius_m * (pressure_pa / self.youngs_modulus_pa) ** (2.0 / 3.0)
        per_step = self.vel_max_m_s * self.timestep_s(pressure_pa)
        # The viscous part of a Hertz wall contact, gamma_n v, follows the wall speed at once:
        # v = vel_max kp err feeds the force error back within one step with the gain
        # gamma_n vel_max kp / f_c, for a wall contact force f_c ~ P (2R)^2.
        f_c = pressure_pa * (2.0 * self.radius_m) ** 2
        feedback = self.wall_damping_kg_s(f_c) * self.vel_max_m_s / f_c
        damping_bound = self.servo_damping_gain / feedback if feedback > 0 else math.inf
        return self.servo_kp * min(1.0, self.servo_step_overlap * overlap / per_step, damping_bound)

    def wall_damping_kg_s(self, force_n: float) -> float:
        """LIGGGHTS's Hertz normal damping gamma_n of a sphere on a wall carrying ``force_n``.

        gamma_n = 2 sqrt(5/6) |beta| sqrt(S_n m), beta = ln e / sqrt(ln^2 e + pi^2),
        S_n = 2 Y* sqrt(R delta), force = 4/3 Y* sqrt(R) delta^(3/2), 1/Y* = 2 (1 - nu^2) / E.
        """
        y_eff = self.youngs_modulus_pa / (2.0 * (1.0 - self.poisson_ratio**2))
        delta = (force_n / (4.0 / 3.0 * y_eff * math.sqrt(self.radius_m))) ** (2.0 / 3.0)
        s_n = 2.0 * y_eff * math.sqrt(self.radius_m * delta)
        log_e = math.log(self.restitution)
        beta = abs(log_e) / math.sqrt(log_e**2 + math.pi**2)
        return 2.0 * math.sqrt(5.0 / 6.0) * beta * math.sqrt(s_n * self.small_sphere_mass_kg)

    @property
    def approach_chunks(self) -> int:
        """Chunks a wall needs to cross the box approach_crossings times at vel_max (added to the first stage)."""
        chunk_s = self.steps(self.chunk_steps, self.pressures_pa[0]) * self.timestep_s()
        return int(math.ceil(self.approach_crossings * self.box_edge_m / self.vel_max_m_s / chunk_s))

    @property
    def base_timestep_s(self) -> float:
        return self.timestep_safety * self.rayleigh_time_s

    def steps(self, base_steps: int, pressure_pa: float) -> int:
        """A count of base steps expressed in the steps of the stage at ``pressure_pa``."""
        return int(math.ceil(base_steps * self.base_timestep_s / self.timestep_s(pressure_pa)))

    @property
    def small_sphere_mass_kg(self) -> float:
        return self.density_kg_m3 * 4.0 / 3.0 * math.pi * self.radius_m**3

    @property
    def damping_kg_s(self) -> float | None:
        """fix viscous gamma giving the smallest sphere the damping time constant damping_time_s (None: none)."""
        return None if self.damping_time_s is None else self.small_sphere_mass_kg / self.damping_time_s

    @property
    def liggghts_seeds(self) -> tuple[int, int, int, int]:
        """Four distinct primes > 10000 from the seed (LIGGGHTS wants a distinct prime per fix)."""
        start = 10007 + 7919 * self.seed
        primes: list[int] = []
        n = start
        while len(primes) < 4:
            if all(n % d for d in range(2, int(n**0.5) + 1)):
                primes.append(n)
            n += 1
        return tuple(primes)  # type: ignore[return-value]

    # ---- (de)serialisation ------------------------------------------------------------

    def to_dict(self) -> dict[str, Any]:
        d = dataclasses.asdict(self)
        d["pressures_pa"] = list(self.pressures_pa)
        return d

    def physical_dict(self) -> dict[str, Any]:
        """The PHYSICAL_FIELDS of to_dict()."""
        d = self.to_dict()
        return {k: d[k] for k in PHYSICAL_FIELDS}

    def key(self, *extra: str) -> str:
        """Hash of the config and of anything else the run depends on (template, version)."""
        blob = json.dumps(self.to_dict(), sort_keys=True) + "".join(extra)
        return hashlib.sha256(blob.encode()).hexdigest()[:16]

    def with_(self, **changes: Any) -> "DemConfig":
        return dataclasses.replace(self, **changes)

    @classmethod
    def from_dict(cls, data: dict[str, Any], source: str = "config") -> "DemConfig":
        known = {f.name for f in dataclasses.fields(cls)}
        unknown = sorted(set(data) - known)
        if unknown:
            raise UserError(f"{source}: unknown DEM parameter(s) {unknown}; known: {sorted(known)}")
        if "pressures_pa" in data:
            data = {**data, "pressures_pa": tuple(data["pressures_pa"])}
        try:
            return cls(**data)
        except TypeError as err:
            raise UserError(f"{source}: {err}") from None

    @classmethod
    def from_toml(cls, path: str | Path) -> "DemConfig":
        data = read_toml(path, "config file")
        return cls.from_dict(data.get("dem", data), source=str(path))
