"""The TOML file of constants and units of a measured-data folder (measured.toml).

Every key is checked: a misspelled key is an error with the close name, never silently
ignored. Numbers are converted to SI here, once.
"""

from __future__ import annotations

import math

from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from ..data.perturbations import NOISE_DIAGONAL, NOISE_OFF_DIAGONAL
from ..errors import UserError
from ..files import read_toml
from .errors import MeasuredConfigError, did_you_mean
from .units import parse_quantity, unit_factor

CONFIG_NAME = "measured.toml"
#: default contact-point tolerance: distance to a body's surface / its radius
DEFAULT_POINT_TOLERANCE = 0.25

_SCHEMA: dict[str, set[str]] = {
    "": {"name", "description", "units", "material", "noise", "validation", "inference"},
    "units": {"length", "stress"},
    "material": {"youngs_modulus", "poisson_ratio", "friction_particle_particle", "friction_particle_wall"},
    "noise": {"strain_sd_diagonal", "strain_sd_off_diagonal", "stress_sd_diagonal", "stress_sd_off_diagonal"},
    "validation": {"contact_point_tolerance"},
}
_REQUIRED = {"units": ("length", "stress"), "material": ("youngs_modulus", "friction_particle_particle")}


@dataclass(frozen=True)
class MeasuredConfig:
    """Constants of one measured dataset, in SI.

    ``stress_noise_sd_pa``: (diagonal, off-diagonal) standard deviation of the stress
    measurement (default E x 1e-4 and E x 5e-5, spec section 8); the diagonal one is the
    Sigma of A = Sigma / |<tr sigma>|. ``length_unit_m`` / ``stress_unit_pa`` convert the
    tables' numbers to SI. ``inference``: InferenceSettings keywords."""

    length_unit: str
    stress_unit: str
    length_unit_m: float
    stress_unit_pa: float
    youngs_modulus_pa: float
    friction_pp: float
    friction_pw: float | None = None
    poisson_ratio: float | None = None
    stress_noise_sd_pa: tuple[float, float] = (math.nan, math.nan)
    contact_point_tolerance: float = DEFAULT_POINT_TOLERANCE
    name: str = ""
    description: str = ""
    inference: dict[str, Any] = field(default_factory=dict)
    path: str = ""

    def inference_settings(self):
        """The InferenceSettings of the [inference] table (defaults: method 3, j = 2, SOC)."""
        from ..inference import InferenceSettings

        try:
            return InferenceSettings.from_dict(self.inference)
        except UserError as err:
            raise MeasuredConfigError(f"{self.path}: [inference]: {err}") from None


def load_config(path: str | Path) -> MeasuredConfig:
    """Read and check measured.toml."""
    path = Path(path)
    if not path.is_file():
        raise MeasuredConfigError(f"{path}: the file of constants and units is missing "
                                  f"(see docs/measured_data.md)")
    return config_from_dict(read_toml(path, "file of constants and units", MeasuredConfigError), str(path))


def config_from_dict(raw: dict[str, Any], where: str) -> MeasuredConfig:
    _check_keys(raw, "", where)
    for table, keys in _SCHEMA.items():
        if table and table in raw:
            if not isinstance(raw[table], dict):
                raise MeasuredConfigError(f"{where}: [{table}] must be a table")
            if table != "inference":
                _check_keys(raw[table], table, where)
    for table, keys in _REQUIRED.items():
        for key in keys:
            if key not in raw.get(table, {}):
                raise MeasuredConfigError(f"{where}: [{table}] {key} is required")
    units, mat = raw["units"], raw["material"]
    length_m = unit_factor(units["length"], "length", f"{where}: [units] length")
    stress_pa = unit_factor(units["stress"], "stress", f"{where}: [units] stress")
    e_pa = parse_quantity(mat["youngs_modulus"], "stress", units["stress"], f"{where}: [material] youngs_modulus")
    _positive(e_pa, f"{where}: [material] youngs_modulus")
    mu_pp = _number(mat["friction_particle_particle"], f"{where}: [material] friction_particle_particle", lo=0)
    mu_pw = (_number(mat["friction_particle_wall"], f"{where}: [material] friction_particle_wall", lo=0)
             if "friction_particle_wall" in mat else None)
    nu = _number(mat["poisson_ratio"], f"{where}: [material] poisson_ratio", lo=-1, hi=0.5) \
        if "poisson_ratio" in mat else None

    noise = raw.get("noise", {})
    sd = []
    for comp, frac in (("diagonal", NOISE_DIAGONAL), ("off_diagonal", NOISE_OFF_DIAGONAL)):
        strain, stress = f"strain_sd_{comp}", f"stress_sd_{comp}"
        if strain in noise and stress in noise:
            raise MeasuredConfigError(f"{where}: [noise] give {strain} or {stress}, not both")
        if stress in noise:
            value = parse_quantity(noise[stress], "stress", units["stress"], f"{where}: [noise] {stress}")
        else:
            value = e_pa * _number(noise.get(strain, frac), f"{where}: [noise] {strain}", lo=0)
        _positive(value, f"{where}: [noise] {stress}")
        sd.append(value)
    tol = _number(raw.get("validation", {}).get("contact_point_tolerance", DEFAULT_POINT_TOLERANCE),
                  f"{where}: [validation] contact_point_tolerance", lo=0)
    inference = dict(raw.get("inference", {}))
    cfg = MeasuredConfig(
        length_unit=units["length"].strip(), stress_unit=units["stress"].strip(),
        length_unit_m=length_m, stress_unit_pa=stress_pa, youngs_modulus_pa=e_pa,
        friction_pp=mu_pp, friction_pw=mu_pw, poisson_ratio=nu,
        stress_noise_sd_pa=(sd[0], sd[1]), contact_point_tolerance=tol,
        name=str(raw.get("name", "")), description=str(raw.get("description", "")),
        inference=inference, path=where,
    )
    cfg.inference_settings()  # the [inference] table checked now, not after the tables are read
    return cfg


def config_toml(cfg: MeasuredConfig) -> str:
    """The TOML text of a config (what export_measured writes)."""
    e = cfg.youngs_modulus_pa / cfg.stress_unit_pa
    lines = []
    if cfg.name:
        lines.append(f"name = {_toml_str(cfg.name)}")
    if cfg.description:
        lines.append(f"description = {_toml_str(cfg.description)}")
    lines += ["", "[units]", f'length = "{cfg.length_unit}"   # of x y z, radius (volume: its cube)',
              f'stress = "{cfg.stress_unit}"   # of s11 ... s12 and of the numbers below', "",
              "[material]", f"youngs_modulus = {float(e)!r}"]
    if cfg.poisson_ratio is not None:
        lines.append(f"poisson_ratio = {float(cfg.poisson_ratio)!r}")
    lines.append(f"friction_particle_particle = {float(cfg.friction_pp)!r}")
    if cfg.friction_pw is not None:
        lines.append(f"friction_particle_wall = {float(cfg.friction_pw)!r}")
    lines += ["", "[noise]   # stress-measurement sd = E x strain sd (spec section 8)",
              f"strain_sd_diagonal = {float(cfg.stress_noise_sd_pa[0] / cfg.youngs_modulus_pa)!r}",
              f"strain_sd_off_diagonal = {float(cfg.stress_noise_sd_pa[1] / cfg.youngs_modulus_pa)!r}"]
    if cfg.contact_point_tolerance != DEFAULT_POINT_TOLERANCE:
        lines += ["", "[validation]", f"contact_point_tolerance = {float(cfg.contact_point_tolerance)!r}"]
    if cfg.inference:
        lines += ["", "[inference]"] + [f"{k} = {_toml_value(v)}" for k, v in cfg.inference.items()]
    return "\n".join(lines).lstrip("\n") + "\n"


def _toml_str(s: str) -> str:
    return '"' + s.replace("\\", "\\\\").replace('"', '\\"').replace("\n", "\\n") + '"'


def _toml_value(v: Any) -> str:
    if isinstance(v, str):
        return _toml_str(v)
    if isinstance(v, bool):
        return "true" if v else "false"
    return repr(v)


def _check_keys(table: dict[str, Any], name: str, where: str) -> None:
    known = _SCHEMA[name]
    for key in table:
        if key not in known:
            label = f"[{name}] " if name else ""
            raise MeasuredConfigError(f"{where}: {label}unknown key {key!r}{did_you_mean(key, known)}; "
                                      f"known: {', '.join(sorted(known))}")


def _number(value: Any, where: str, lo: float | None = None, hi: float | None = None) -> float:
    if isinstance(value, bool) or not isinstance(value, (int, float)) or not math.isfinite(value):
        raise MeasuredConfigError(f"{where}: expected a finite number, got {value!r}")
    if (lo is not None and value < lo) or (hi is not None and value > hi):
        raise MeasuredConfigError(f"{where}: {value!r} is out of range [{lo}, {hi}]")
    return float(value)


def _positive(value: float, where: str) -> None:
    if not (math.isfinite(value) and value > 0):
        raise MeasuredConfigError(f"{where}: must be > 0, got {value!r}")
