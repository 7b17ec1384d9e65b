"""Error measures between inferred and ground-truth forces and stresses (spec section 7).

Force measures compare magnitudes (|f| - |f_GT|, not |f - f_GT|). Averages run over
the true contacts that took part in the inference (``mask``); contacts that are not
true (virtual, zero ground-truth force) are reported separately.
"""

from __future__ import annotations

from dataclasses import dataclass
from functools import cached_property
from typing import Any

import numpy as np

from ..data.conventions import VOIGT
from ..data.dataset import Dataset

#: Strong-network classes: name -> threshold on |f_GT| / <|f_GT|> (strictly greater).
FORCE_CLASSES = {"all": None, "above_mean": 1.0, "above_2mean": 2.0}


def _arrays(inferred_n: np.ndarray, truth_n: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    f = np.asarray(inferred_n, float).reshape(-1, 3)
    g = np.asarray(truth_n, float).reshape(-1, 3)
    if f.shape != g.shape:
        raise ValueError(f"inferred {f.shape} and true {g.shape} forces differ in shape")
    return f, g


def _mask(mask: np.ndarray | None, n: int) -> np.ndarray:
    if mask is None:
        return np.ones(n, bool)
    mask = np.asarray(mask, bool)
    if mask.shape != (n,):
        raise ValueError(f"mask has shape {mask.shape}, expected ({n},)")
    return mask


def magnitude_errors(inferred_n: np.ndarray, truth_n: np.ndarray) -> np.ndarray:
    """Signed f_se^a = |f_a| - |f_GT,a| (N), per contact."""
    f, g = _arrays(inferred_n, truth_n)
    return np.linalg.norm(f, axis=1) - np.linalg.norm(g, axis=1)


def normal_errors(inferred_n: np.ndarray, truth_n: np.ndarray, normals: np.ndarray) -> np.ndarray:
    """Signed f_n,se^a = n_a . f_a - n_a . f_GT,a (N), per contact."""
    f, g = _arrays(inferred_n, truth_n)
    n = np.asarray(normals, float)
    return np.einsum("ij,ij->i", f - g, n)


def angle_errors_deg(inferred_n: np.ndarray, truth_n: np.ndarray) -> np.ndarray:
    """theta_e^a = arccos(f . f_GT / (|f| |f_GT|)) in degrees, cosine clipped to [-1, 1].

    Zero forces: theta = 0 if both forces are exactly zero, 90 degrees if exactly one is.
    """
    f, g = _arrays(inferred_n, truth_n)
    nf, ng = np.linalg.norm(f, axis=1), np.linalg.norm(g, axis=1)
    both = (nf > 0) & (ng > 0)
    cos = np.zeros(len(f))
    cos[both] = np.einsum("ij,ij->i", f[both], g[both]) / (nf[both] * ng[both])
    theta = np.degrees(np.arccos(np.clip(cos, -1.0, 1.0)))
    theta[(nf == 0) & (ng == 0)] = 0.0
    return theta


def directed_angle_errors_deg(inferred_n: np.ndarray, truth_n: np.ndarray,
                              mean_force_n: float | None = None) -> np.ndarray:
    """theta_e^a in degrees where both forces have a direction (see ``directed``), NaN
    elsewhere: the per-contact form of theta_e, for PDFs and per-contact uncertainties.
    ``mean_force_n`` defaults to the mean true magnitude."""
    f, g = _arrays(inferred_n, truth_n)
    if mean_force_n is None:
        mean_force_n = float(np.linalg.norm(g, axis=1).mean()) if len(g) else np.nan
    true_dir, inferred_dir = directed(f, g, mean_force_n)
    return np.where(true_dir & inferred_dir, angle_errors_deg(f, g), np.nan)


def stress_errors(inferred_pa: np.ndarray, truth_pa: np.ndarray,
                  particles: np.ndarray | None = None) -> dict[str, float]:
    """sigma^e_ij = sum_p |sigma^GT_ij - sigma_ij| / sum_p |sigma^GT_ij| per Voigt
    component (keys "11" ... "12"), over ``particles`` (mask or indices; default all).
    NaN when the selection is empty or the true component is identically zero."""
    s = np.asarray(inferred_pa, float).reshape(-1, 6)
    t = np.asarray(truth_pa, float).reshape(-1, 6)
    if particles is not None:
        s, t = s[particles], t[particles]
    num = np.abs(t - s).sum(axis=0)
    den = np.abs(t).sum(axis=0)
    with np.errstate(invalid="ignore", divide="ignore"):
        err = np.where(den > 0, num / den, np.nan)
    return {c: float(e) for c, e in zip(VOIGT, err)}


#: a true force below this fraction of <|f_GT|> has no defined direction: the contact
#: barely touches (a relaxed LIGGGHTS packing has ~1 % of them, at 1e-14 <|f_GT|>), and
#: any solver answers there with a force of its tolerance's size in a random direction
ZERO_FORCE_FRACTION = 1e-6
#: an inferred force below this fraction of <|f_GT|> sits at the cone apex: under noise the
#: sum-of-norms optimum zeroes a few percent of the contacts exactly, and the direction of
#: such a zero vector is whatever the solver's last iterate left (spec section 7)
ZEROED_FORCE_FRACTION = 1e-4


@dataclass(frozen=True)
class ForceErrors:
    """Force errors over one set of contacts. f_e and f_n_e are normalised by <|f_GT|>
    (fractions, over every contact); f_se, f_n_se signed means normalised likewise.
    theta_e in degrees, over the contacts where both forces have a direction (true
    > ZERO_FORCE_FRACTION <|f_GT|>, inferred > ZEROED_FORCE_FRACTION <|f_GT|>);
    zeroed_fraction: the fraction of contacts with a true force whose inferred force is
    below ZEROED_FORCE_FRACTION <|f_GT|> (left out of theta_e, kept in f_e)."""

    n_contacts: int
    f_e: float
    f_se: float
    f_n_e: float
    f_n_se: float
    theta_e: float
    zeroed_fraction: float


def force_errors(
    inferred_n: np.ndarray,
    truth_n: np.ndarray,
    normals: np.ndarray,
    mask: np.ndarray | None = None,
    *,
    mean_force_n: float | None = None,
) -> ForceErrors:
    """Averages over the contacts in ``mask`` (default all). Normalisation <|f_GT|> is
    the mean true magnitude over ``mask`` unless ``mean_force_n`` is given."""
    f, g = _arrays(inferred_n, truth_n)
    m = _mask(mask, len(f))
    if mean_force_n is None:
        mean_force_n = float(np.linalg.norm(g[m], axis=1).mean()) if m.any() else np.nan
    if not m.any():
        return ForceErrors(0, np.nan, np.nan, np.nan, np.nan, np.nan, np.nan)
    fse = magnitude_errors(f[m], g[m])
    fnse = normal_errors(f[m], g[m], np.asarray(normals, float)[m])
    true_dir, inferred_dir = directed(f[m], g[m], mean_force_n)
    theta = angle_errors_deg(f[m][true_dir & inferred_dir], g[m][true_dir & inferred_dir])
    return ForceErrors(
        n_contacts=int(m.sum()),
        f_e=float(np.abs(fse).mean() / mean_force_n),
        f_se=float(fse.mean() / mean_force_n),
        f_n_e=float(np.abs(fnse).mean() / mean_force_n),
        f_n_se=float(fnse.mean() / mean_force_n),
        theta_e=float(theta.mean()) if len(theta) else np.nan,
        zeroed_fraction=float((true_dir & ~inferred_dir).sum() / true_dir.sum()) if true_dir.any() else np.nan,
    )


def directed(inferred_n: np.ndarray, truth_n: np.ndarray, mean_force_n: float) -> tuple[np.ndarray, np.ndarray]:
    """(true force has a direction, inferred force has one) per contact: magnitudes above
    ZERO_FORCE_FRACTION and ZEROED_FORCE_FRACTION times ``mean_force_n`` (N)."""
    f, g = _arrays(inferred_n, truth_n)
    return (np.linalg.norm(g, axis=1) > ZERO_FORCE_FRACTION * mean_force_n,
            np.linalg.norm(f, axis=1) > ZEROED_FORCE_FRACTION * mean_force_n)


def force_errors_by_class(
    inferred_n: np.ndarray,
    truth_n: np.ndarray,
    normals: np.ndarray,
    mask: np.ndarray | None = None,
) -> dict[str, ForceErrors]:
    """force_errors for the classes of FORCE_CLASSES (all, |f_GT| > <|f_GT|>,
    |f_GT| > 2 <|f_GT|>), each normalised by the <|f_GT|> of all masked contacts."""
    f, g = _arrays(inferred_n, truth_n)
    m = _mask(mask, len(f))
    mag = np.linalg.norm(g, axis=1)
    mean = float(mag[m].mean()) if m.any() else np.nan
    out = {}
    for name, k in FORCE_CLASSES.items():
        sel = m if k is None else m & (mag > k * mean)
        out[name] = force_errors(f, g, normals, sel, mean_force_n=mean)
    return out


def normalised_errors(inferred_n: np.ndarray, truth_n: np.ndarray,
                      mask: np.ndarray | None = None) -> np.ndarray:
    """Per-contact f_e,n^a = | |f_a| - |f_GT,a| | / <|f_GT|> over the masked contacts."""
    f, g = _arrays(inferred_n, truth_n)
    m = _mask(mask, len(f))
    mean = np.linalg.norm(g[m], axis=1).mean()
    return np.abs(magnitude_errors(f[m], g[m])) / mean


def spurious_forces(inferred_n: np.ndarray, virtual: np.ndarray,
                    mean_force_n: float) -> dict[str, float]:
    """Forces inferred on virtual contacts (true force zero): count, mean and max
    magnitude normalised by the true mean force."""
    f = np.asarray(inferred_n, float).reshape(-1, 3)[np.asarray(virtual, bool)]
    mag = np.linalg.norm(f, axis=1)
    if not len(mag):
        return {"n_virtual": 0, "mean_norm": np.nan, "max_norm": np.nan}
    return {"n_virtual": int(len(mag)), "mean_norm": float(mag.mean() / mean_force_n),
            "max_norm": float(mag.max() / mean_force_n)}


# ---- the registered metrics: one name each, computed once per point ----------------------

#: tag of each strength class in metric names (theta_e{cls}_deg -> theta_e_strong_deg)
CLASS_TAGS = {"all": "", "above_mean": "_strong", "above_2mean": "_strong2"}


@dataclass(frozen=True)
class Evaluation:
    """Everything a metric may look at for one inference.

    ``exact``: the unperturbed ground truth (its stresses are K_st f_GT / V);
    ``measured``: what the method was given (perturbed), with f_GT on its contacts (zero
    on virtual ones); ``forces_n`` (N_c, 3): the inferred forces on measured's contacts, N;
    ``stress_pa`` (N_p, 6): the inferred stresses K_st f / V on the measured geometry, Pa
    (converted back from the chain's length unit). Derived quantities are computed once.
    """

    exact: Dataset
    measured: Dataset
    forces_n: np.ndarray
    stress_pa: np.ndarray

    @cached_property
    def true_contacts(self) -> np.ndarray:
        """(N_c,) the contacts that exist in the ground truth (virtual ones excluded)."""
        return ~self.measured.virtual_mask

    @cached_property
    def mean_true_n(self) -> float:
        """<|f_GT|> over the true contacts that took part (N)."""
        g = self.measured.force_n[self.true_contacts]
        return float(np.linalg.norm(g, axis=1).mean()) if len(g) else np.nan

    @cached_property
    def force_errors(self) -> dict[str, ForceErrors]:
        """ForceErrors per strength class (FORCE_CLASSES)."""
        return force_errors_by_class(self.forces_n, self.measured.force_n, self.measured.contact_normal,
                                     self.true_contacts)

    @cached_property
    def stress_errors(self) -> dict[str, float]:
        """sigma_e per Voigt component over all particles, against the exact stresses."""
        return stress_errors(self.stress_pa, self.exact.stress_pa)

    @cached_property
    def withheld(self) -> np.ndarray:
        """(N_p,) particles whose stress was withheld from the method."""
        return np.isnan(self.measured.stress_pa).any(axis=1)

    @cached_property
    def withheld_stress_errors(self) -> dict[str, float]:
        return stress_errors(self.stress_pa, self.exact.stress_pa, self.withheld)

    @cached_property
    def spurious(self) -> dict[str, float]:
        return spurious_forces(self.forces_n, self.measured.virtual_mask, self.mean_true_n)

    def contact_arrays(self) -> dict[str, np.ndarray]:
        """Per-contact normalised errors over the true contacts (Figs. 6-8)."""
        t = self.true_contacts
        f, g = self.forces_n[t], self.measured.force_n[t]
        se = magnitude_errors(f, g) / self.mean_true_n
        return {"f_gt_norm": np.linalg.norm(g, axis=1) / self.mean_true_n, "f_se_norm": se,
                "fn_se_norm": normal_errors(f, g, self.measured.contact_normal[t]) / self.mean_true_n,
                "f_e_norm": np.abs(se), "theta_deg": directed_angle_errors_deg(f, g, self.mean_true_n)}


def metric_names() -> list[str]:
    """Every metric name a point reports (class variants expanded), in registry order."""
    from ..registry import METRICS

    out = []
    for e in METRICS.entries():
        tmpl = e.capabilities.get("by_class")
        out += [tmpl.format(cls=tag) for tag in CLASS_TAGS.values()] if tmpl else [e.name]
    return out


#: two values this many times apart, one at a metric's exact level and one above it, are a
#: move whatever the floor: an exact-stress cell whose f_e went 6.7e-12 -> 2.1e-7 stays under
#: a floor of 1e-4 but is no longer an exact answer
EXACT_JUMP = 100.0
#: a point whose zeroed fraction reaches this has every inferred force at zero: a degenerate
#: optimum (method 1 with deleted contacts: only f = 0 satisfies K_eq f = 0), a result, not a
#: failure; the solver's own ``degenerate`` flag (attempts.py) tests the scaled unknowns
#: against an absolute threshold and misses some of these (Table VIII, method 1 in um)
DEGENERATE_ZEROED = 0.999


@dataclass(frozen=True)
class MetricFacts:
    """What every report and regression check knows about one metric name (class variants
    included), read from its registration (harness.registry._metric_contract).

    ``direction``: "lower", "higher", "zero" (closer to zero is better) or "none";
    ``percent``: shown in percent in the paper-style tables; ``floor``: the smallest change
    that counts as a move (metric unit); ``exact``: |value| at or below it is an exact answer
    (None: the metric has no such level)."""

    name: str
    base: str
    cls: str
    unit: str
    label: str
    description: str
    origin: str
    direction: str
    percent: bool
    floor: float
    exact: float | None

    @property
    def scale(self) -> float:
        """Factor of the paper-style tables: 100 for a metric shown in percent, else 1."""
        return 100.0 if self.percent else 1.0

    def at_exact(self, value: float) -> bool:
        """|value| is at the exact level (False for NaN or a metric without one)."""
        return self.exact is not None and bool(abs(value) <= self.exact)

    def leaves_exact(self, base: float, fresh: float) -> bool:
        """One value at the exact level and the other above it by EXACT_JUMP or more: a move
        whatever the floor."""
        if self.exact is None or not (np.isfinite(base) and np.isfinite(fresh)):
            return False
        lo, hi = sorted((abs(base), abs(fresh)))
        return self.at_exact(lo) and not self.at_exact(hi) and hi >= EXACT_JUMP * lo

    def verdict(self, base: float, fresh: float) -> str:
        """"worse", "better" or "changed" (no direction, or no baseline value) for a move
        from ``base`` to ``fresh``; a value that became NaN is worse."""
        if np.isnan(fresh):
            return "worse"
        if np.isnan(base) or self.direction == "none":
            return "changed"
        worse = {"lower": fresh > base, "higher": fresh < base, "zero": abs(fresh) > abs(base)}[self.direction]
        return "worse" if worse else "better"


_WHERE = {"all": "", "above_mean": " (contacts with |f_GT| > <|f_GT|>)",
          "above_2mean": " (strong network, |f_GT| > 2 <|f_GT|>)"}
_WHERE_LABEL = {"all": "", "above_mean": r" ($|f_{GT}| > \langle|f_{GT}|\rangle$)",
                "above_2mean": r" ($|f_{GT}| > 2\langle|f_{GT}|\rangle$)"}


def metric_facts(name: str) -> MetricFacts:
    """The facts of a metric name (class variants included); KeyError for an unknown name."""
    from ..registry import METRICS

    for e in METRICS.entries():
        tmpl = e.capabilities.get("by_class")
        for cls, tag in (CLASS_TAGS.items() if tmpl else [("all", "")]):
            if (tmpl.format(cls=tag) if tmpl else e.name) == name:
                c = e.capabilities
                return MetricFacts(name=name, base=e.name, cls=cls, unit=c["unit"], label=c["label"] + _WHERE_LABEL[cls],
                                   description=e.description + _WHERE[cls], origin=e.origin,
                                   direction=c["direction"], percent=c["percent"], floor=float(c["floor"]),
                                   exact=None if c["exact"] is None else float(c["exact"]))
    raise KeyError(name)


def measure(ev: Evaluation) -> dict[str, float]:
    """Every registered metric of one evaluation, by name. A metric that raises is an
    error naming it (and its origin)."""
    from ..registry import METRICS

    out: dict[str, float] = {}
    for e in METRICS.entries():
        tmpl = e.capabilities.get("by_class")
        for cls, tag in (CLASS_TAGS.items() if tmpl else [(None, "")]):
            name = tmpl.format(cls=tag) if tmpl else e.name
            try:
                value = e.obj(ev, select=cls) if tmpl else e.obj(ev)
                out[name] = float(value)
            except Exception as err:  # noqa: BLE001 -- a plugin's failure names the plugin
                raise MetricError(f"metric {name!r} ({e.origin}) failed: {type(err).__name__}: {err}") from err
    return out


class MetricError(RuntimeError):
    """A registered metric raised while measuring a point."""


def _register_builtin_metrics() -> None:
    from ..registry import METRICS

    reg = METRICS.register
    #: error fractions of an exact solve sit at ~1e-11 (rounding); angles at ~2e-7 deg (the
    #: rounding of arccos near 1 is ~1e-6 deg per contact)
    exact_fraction, exact_deg = 1e-8, 1e-5
    reg("f_e", lambda ev, select="all": ev.force_errors[select].f_e, unit="1", label=r"$f_e$", by_class="f_e{cls}",
        percent=True, exact=exact_fraction,
        description="mean over contacts of | |f_a| - |f_GT,a| |, divided by <|f_GT|> (difference of magnitudes)")
    reg("theta_e_deg", lambda ev, select="all": ev.force_errors[select].theta_e, unit="deg",
        label=r"$\theta_e$", by_class="theta_e{cls}_deg", exact=exact_deg,
        description="mean angle between f_a and f_GT,a over the contacts where both have a direction "
                    "(|f_GT| > 1e-6 <|f_GT|>, |f| > 1e-4 <|f_GT|>)")
    # no direction: a loose solve that stops short of the cone apex lowers it without being better
    reg("zeroed_fraction", lambda ev, select="all": ev.force_errors[select].zeroed_fraction, unit="1",
        label="zeroed fraction", by_class="zeroed_fraction{cls}", direction="none", percent=True,
        description="fraction of contacts with a true force whose inferred force is below 1e-4 <|f_GT|> "
                    "(at the cone apex: left out of theta_e, kept in f_e)")
    reg("f_n_e", lambda ev: ev.force_errors["all"].f_n_e, unit="1", label=r"$f_{n,e}$", percent=True,
        exact=exact_fraction, description="mean over contacts of |f_n,a - f_n,GT,a|, divided by <|f_GT|>")
    reg("f_se", lambda ev: ev.force_errors["all"].f_se, unit="1", label=r"$f_{se} / \langle|f_{GT}|\rangle$ (signed)",
        direction="zero", exact=exact_fraction,
        description="signed mean of |f_a| - |f_GT,a|, divided by <|f_GT|>")
    reg("f_n_se", lambda ev: ev.force_errors["all"].f_n_se, unit="1",
        label=r"$f_{n,se} / \langle|f_{GT}|\rangle$ (signed)", direction="zero", exact=exact_fraction,
        description="signed mean of f_n,a - f_n,GT,a, divided by <|f_GT|>")
    reg("n_contacts", lambda ev: ev.force_errors["all"].n_contacts, unit="count", label="contacts",
        direction="none", description="true contacts that took part in the inference")
    reg("n_virtual", lambda ev: ev.spurious["n_virtual"], unit="count", label="virtual contacts",
        direction="none", description="number of virtual (over-detected) contacts added")
    reg("virtual_force", lambda ev: ev.spurious["mean_norm"], unit="1",
        label=r"mean $|f|$ on virtual contacts $/ \langle|f_{GT}|\rangle$", percent=True, exact=exact_fraction,
        description="mean |f| inferred on the virtual contacts, divided by <|f_GT|> (true value 0)")
    reg("virtual_force_max", lambda ev: ev.spurious["max_norm"], unit="1",
        label=r"max $|f|$ on virtual contacts $/ \langle|f_{GT}|\rangle$", percent=True, exact=exact_fraction,
        description="largest |f| inferred on a virtual contact, divided by <|f_GT|>")
    for c in VOIGT:
        reg(f"sigma_e_{c}", lambda ev, c=c: ev.stress_errors[c], unit="1", label=rf"$\sigma^e_{{{c}}}$",
            percent=True, exact=exact_fraction,
            description=f"stress error of component {c}: sum_p |sigma_GT - sigma| / sum_p |sigma_GT| over all "
                        "particles, inferred stress K_st f / V")
        reg(f"sigma_e_w_{c}", lambda ev, c=c: ev.withheld_stress_errors[c], unit="1",
            label=rf"$\sigma^e_{{{c}}}$ (withheld particles)", percent=True, exact=exact_fraction,
            description=f"stress error of component {c} over the particles whose stresses were withheld")
    reg("n_withheld", lambda ev: ev.withheld.sum(), unit="count", label="particles without a stress",
        direction="none", description="particles whose stress was withheld")
    # the noise amplitude describes the input: any change means the dataset or the noise changed
    reg("A", _noise_amplitude_measured, unit="1", label=r"$A = E\,10^{-4} / |\langle \mathrm{tr}\,\sigma \rangle|$",
        direction="none", floor=1e-9,
        description="E x 1e-4 / |<tr sigma_p>| over the particles with a (perturbed, i.e. measured) stress")
    reg("A_true", _noise_amplitude_true, unit="1",
        label=r"$A = E\,10^{-4} / |\langle \mathrm{tr}\,\sigma_{GT} \rangle|$", direction="none", floor=1e-9,
        description="E x 1e-4 / |<tr sigma_p>| from the exact ground-truth stresses (Fig. 17 is fitted on it)")


def _noise_amplitude_measured(ev: Evaluation) -> float:
    from ..data.perturbations import NOISE_DIAGONAL

    trace = np.nanmean(ev.measured.stress_pa[:, :3].sum(axis=1))  # E and sigma change alike with the unit
    return NOISE_DIAGONAL * ev.measured.youngs_modulus_pa / abs(trace)


def _noise_amplitude_true(ev: Evaluation) -> float:
    from ..data.perturbations import NOISE_DIAGONAL

    return NOISE_DIAGONAL * ev.exact.youngs_modulus_pa / abs(ev.exact.stress_pa[:, :3].sum(axis=1).mean())


_register_builtin_metrics()
