"""Axis labels and legend values of the figures: one table of (label, unit) per column name.

Until the metrics registry carries a label and a unit for every metric, this table is the one
place that names them in figures. ``label(name)`` is the axis text, with the unit in
parentheses; ``value_text(column, value)`` is a legend entry in the unit a reader expects
(pressures in MPa, moduli in GPa). A name missing from the table raises KeyError in
``require_label``, which the tests run over every metric a shipped scenario plots.
"""

from __future__ import annotations

import numbers
from typing import Any

_STRONG = r"$|f_{GT}| > \langle|f_{GT}|\rangle$"
_STRONG2 = r"$|f_{GT}| > 2\langle|f_{GT}|\rangle$"

#: column -> (label, unit); unit "" for dimensionless quantities (fractions of <|f_GT|>)
LABELS: dict[str, tuple[str, str]] = {
    "f_e": (r"$f_e$", ""),
    "f_n_e": (r"$f_{n,e}$", ""),
    "f_e_strong": (rf"$f_e$ ({_STRONG})", ""),
    "f_e_strong2": (rf"$f_e$ ({_STRONG2})", ""),
    "theta_e_deg": (r"$\theta_e$", "deg"),
    "theta_e_strong_deg": (rf"$\theta_e$ ({_STRONG})", "deg"),
    "theta_e_strong2_deg": (rf"$\theta_e$ ({_STRONG2})", "deg"),
    "f_se": (r"$f_{se} / \langle|f_{GT}|\rangle$ (signed)", ""),
    "f_n_se": (r"$f_{n,se} / \langle|f_{GT}|\rangle$ (signed)", ""),
    "f_se_norm": (r"$f_{se}/\langle|f_{GT}|\rangle$", ""),
    "fn_se_norm": (r"$f_{n,se}/\langle|f_{GT}|\rangle$", ""),
    "f_e_norm": (r"$f_{e,n}$", ""),
    "theta_deg": (r"$\theta_e^a$", "deg"),
    "f_gt_norm": (r"$|f_{GT}|/\langle|f_{GT}|\rangle$", ""),
    "A": (r"$A = E\,10^{-4} / |\langle \mathrm{tr}\,\sigma \rangle|$", ""),
    "A_true": (r"$A = E\,10^{-4} / |\langle \mathrm{tr}\,\sigma_{GT} \rangle|$", ""),
    "pressure_pa": ("applied stress P", "Pa"),
    "youngs_modulus_pa": ("Young's modulus E", "Pa"),
    "n_contacts": ("contacts", ""),
    "n_virtual": ("virtual contacts", ""),
    "n_withheld": ("particles without a stress", ""),
    "virtual_force": (r"mean $|f|$ on virtual contacts $/ \langle|f_{GT}|\rangle$", ""),
    "virtual_force_max": (r"max $|f|$ on virtual contacts $/ \langle|f_{GT}|\rangle$", ""),
    "solve_time_s": ("solve time", "s"),
}

#: legend values: column -> (name, scale, unit)
_VALUES = {"pressure_pa": ("P", 1e-6, "MPa"), "youngs_modulus_pa": ("E", 1e-9, "GPa"),
           "n_particles": ("N", 1.0, ""), "size_ratio": ("size ratio", 1.0, "")}


def require_label(name: str) -> str:
    """The axis label of a column, with its unit; KeyError when the table has none."""
    if name.startswith("sigma_e_w_"):
        return rf"$\sigma^e_{{{name[-2:]}}}$ (withheld particles)"
    if name.startswith("sigma_e_"):
        return rf"$\sigma^e_{{{name[-2:]}}}$"
    text, unit = LABELS[name]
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
