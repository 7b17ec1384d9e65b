"""Axis labels and legend values of the figures: one table of (label, unit) per column name.

A registered metric takes its label and unit from the metrics registry (harness.inference.metrics,
``metric_facts``): one name, one label everywhere. This table names the other columns (per-contact
arrays, dataset parameters) and keeps a few figure-specific texts. ``label(name)`` is the axis text, with the unit in
parentheses; ``value_text(column, value)`` is a legend entry in the unit a reader expects
(pressures in MPa, moduli in GPa). A name missing from the table raises KeyError in
``require_label``, which the tests run over every metric a shipped scenario plots.
"""

from __future__ import annotations

import numbers
from typing import Any


#: column -> (label, unit); unit "" for dimensionless quantities (fractions of <|f_GT|>)
LABELS: dict[str, tuple[str, str]] = {
    "f_se_norm": (r"$f_{se}/\langle|f_{GT}|\rangle$", ""),
    "fn_se_norm": (r"$f_{n,se}/\langle|f_{GT}|\rangle$", ""),
    "f_e_norm": (r"$f_{e,n}$", ""),
    "theta_deg": (r"$\theta_e^a$", "deg"),
    "f_gt_norm": (r"$|f_{GT}|/\langle|f_{GT}|\rangle$", ""),
    "pressure_pa": ("applied stress P", "Pa"),
    "youngs_modulus_pa": ("Young's modulus E", "Pa"),
    "solve_time_s": ("solve time", "s"),
}

#: legend values: column -> (name, scale, unit)
_VALUES = {"pressure_pa": ("P", 1e-6, "MPa"), "youngs_modulus_pa": ("E", 1e-9, "GPa"),
           "n_particles": ("N", 1.0, ""), "size_ratio": ("size ratio", 1.0, "")}


def require_label(name: str) -> str:
    """The axis label of a column, with its unit; KeyError when the table has none."""
    if name in LABELS:
        text, unit = LABELS[name]
    else:
        from ..inference.metrics import metric_facts

        facts = metric_facts(name)  # KeyError for an unknown name
        text, unit = facts.label, facts.unit if facts.unit not in ("1", "count") else ""
    return f"{text} ({unit})" if unit else text


def label(name: str) -> str:
    """The axis label of a column (the bare name when the table lacks it)."""
    try:
        return require_label(name)
    except KeyError:
        return name


def value_text(column: str, value: Any) -> str:
    """A legend entry for one value of a column: ``P = 0.1 MPa``, ``E = 1 GPa``, ``uniaxial``."""
    if column in _VALUES and isinstance(value, numbers.Real) and not isinstance(value, bool):
        name, scale, unit = _VALUES[column]
        return f"{name} = {value * scale:g}" + (f" {unit}" if unit else "")
    return f"{value:g}" if isinstance(value, numbers.Real) and not isinstance(value, numbers.Integral) else str(value)
