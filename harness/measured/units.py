"""Length and stress units understood in measured-data files, as factors to SI (m, Pa)."""

from __future__ import annotations

from .errors import MeasuredConfigError, did_you_mean

#: unit name -> metres
LENGTH_UNITS = {
    "m": 1.0, "dm": 1e-1, "cm": 1e-2, "mm": 1e-3, "um": 1e-6, "µm": 1e-6, "μm": 1e-6,
    "micron": 1e-6, "nm": 1e-9,
}
#: unit name -> pascals
STRESS_UNITS = {
    "Pa": 1.0, "kPa": 1e3, "MPa": 1e6, "GPa": 1e9,
    "N/m2": 1.0, "N/m^2": 1.0, "N/mm2": 1e6, "N/mm^2": 1e6, "bar": 1e5,
}


def unit_factor(unit: object, kind: str, where: str) -> float:
    """SI factor of ``unit`` (kind "length" or "stress"); an unknown unit is an error
    naming ``where`` and the known ones. Units are case-sensitive (MPa is not mPa)."""
    table = LENGTH_UNITS if kind == "length" else STRESS_UNITS
    if not isinstance(unit, str) or unit.strip() not in table:
        text = unit if isinstance(unit, str) else repr(unit)
        hint = did_you_mean(text.strip(), table) if isinstance(unit, str) else ""
        raise MeasuredConfigError(f"{where}: {kind} unit {text!r} is not understood{hint}; "
                                  f"known: {', '.join(table)}")
    return table[unit.strip()]


def parse_quantity(value: object, kind: str, default_unit: str, where: str) -> float:
    """A number (in ``default_unit``) or a string "<number> <unit>" -> SI value."""
    if isinstance(value, bool):
        raise MeasuredConfigError(f"{where}: expected a number or a string like '1 GPa', got {value!r}")
    if isinstance(value, (int, float)):
        return float(value) * unit_factor(default_unit, kind, where)
    if isinstance(value, str):
        parts = value.split()
        if len(parts) == 2:
            try:
                number = float(parts[0])
            except ValueError:
                number = None
            if number is not None:
                return number * unit_factor(parts[1], kind, where)
    raise MeasuredConfigError(f"{where}: expected a number or a string like '1 GPa', got {value!r}")
