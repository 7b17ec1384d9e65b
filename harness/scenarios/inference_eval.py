"""The default point evaluator: perturb a ground-truth dataset, infer its forces, measure the errors.

Errors follow spec section 7 (computed by harness.metrics): per-contact averages over the
true contacts that took part in the inference (virtual ones reported apart), stresses over
all particles and over the withheld ones. The inferred stresses K_st f / V use the perturbed geometry (as an
experimenter would), converted back to pascals when the chain changed the length unit;
the reference stresses are the exact ground-truth ones.
"""

from __future__ import annotations

import dataclasses
import logging
from typing import Any

import numpy as np

from ..dataset import Dataset
from ..errors import UserError
from ..metrics import directed_angle_errors_deg, magnitude_errors, normal_errors, spurious_forces, stress_errors
from ..perturbations import NOISE_DIAGONAL, apply_chain
from .evaluate import PointResult, load_dataset
from .spec import Point

log = logging.getLogger(__name__)

def canonical_inference_settings(settings: dict[str, Any]) -> dict[str, Any]:
    """The engine's InferenceSettings as a dict, defaults filled in (lam: 1 for methods 2/3)."""
    from ..inference import InferenceSettings
    from ..inference.problem import DEFAULT_LAMBDA

    try:
        full = InferenceSettings(**{k: (tuple(sorted(v.items())) if k == "solver_options" else v)
                                    for k, v in settings.items()})
    except TypeError as err:
        known = [f.name for f in dataclasses.fields(InferenceSettings)]
        raise UserError(f"inference settings {settings}: {err}; known: {', '.join(known)}") from None
    if full.lam is None and full.method in (2, 3):
        full = dataclasses.replace(full, lam=DEFAULT_LAMBDA[full.method])
    if full.lam is not None:
        full = dataclasses.replace(full, lam=float(full.lam))
    return dict(sorted(full.to_dict().items()))


def _settings(canonical: dict[str, Any]):
    from ..inference import InferenceSettings

    return InferenceSettings(**{**canonical, "solver_options": tuple(sorted(canonical["solver_options"].items()))})


def measure(exact: Dataset, measured: Dataset, result) -> tuple[dict[str, float], dict[str, np.ndarray]]:
    """Scalar error metrics and per-contact arrays (true contacts only) of one inference result."""
    forces = result.forces_n
    true = ~measured.virtual_mask
    m: dict[str, float] = {}
    for cls, tag in (("all", ""), ("above_mean", "_strong"), ("above_2mean", "_strong2")):
        fe = result.force_errors[cls]
        m[f"f_e{tag}"], m[f"theta_e{tag}_deg"] = fe.f_e, fe.theta_e
        m[f"zeroed_fraction{tag}"] = fe.zeroed_fraction
        if cls == "all":
            m.update(f_n_e=fe.f_n_e, f_se=fe.f_se, f_n_se=fe.f_n_se, n_contacts=fe.n_contacts)
    g, f = measured.force_n[true], forces[true]
    mean_g = float(np.linalg.norm(g, axis=1).mean())
    spurious = spurious_forces(forces, measured.virtual_mask, mean_g)
    m.update(n_virtual=spurious["n_virtual"], virtual_force=spurious["mean_norm"],
             virtual_force_max=spurious["max_norm"])
    # stresses: inferred on the measured geometry (back in Pa if the chain changed the length
    # unit) against the exact ground truth, so deleted contacts count as an error
    unit = float(measured.meta.get("length_unit_m", 1.0))
    sigma = result.stress_pa / unit**2
    withheld = np.isnan(measured.stress_pa).any(axis=1)
    m.update({f"sigma_e_{c}": v for c, v in stress_errors(sigma, exact.stress_pa).items()})
    m.update({f"sigma_e_w_{c}": v for c, v in stress_errors(sigma, exact.stress_pa, withheld).items()})
    m["n_withheld"] = float(withheld.sum())
    trace = np.nanmean(measured.stress_pa[:, :3].sum(axis=1))
    m["A"] = float(NOISE_DIAGONAL * measured.youngs_modulus_pa / abs(trace))
    # the same from the exact stresses: what the DEM regression of Fig. 17 is fitted on
    # (the noisy mean trace is itself unreliable once the noise dominates, A >~ 10)
    m["A_true"] = float(NOISE_DIAGONAL * exact.youngs_modulus_pa / abs(exact.stress_pa[:, :3].sum(axis=1).mean()))
    se = magnitude_errors(f, g) / mean_g
    arrays = {"f_gt_norm": np.linalg.norm(g, axis=1) / mean_g, "f_se_norm": se,
              "fn_se_norm": normal_errors(f, g, measured.contact_normal[true]) / mean_g,
              "f_e_norm": np.abs(se), "theta_deg": directed_angle_errors_deg(f, g, mean_g)}
    return {k: float(v) for k, v in m.items()}, arrays


def evaluate_inference(point: Point) -> PointResult:
    """Perturb, infer (status kept even when not optimal), measure one point."""
    from ..inference import infer

    exact = load_dataset(point.dataset)
    measured = apply_chain(exact, point.chain, point.seed, point.replicate)
    settings = _settings(canonical_inference_settings(point.inference))
    result = infer(measured, settings, true_contacts=~measured.virtual_mask, require_optimal=False)
    metrics, arrays = measure(exact, measured, result)
    metrics["solve_time_s"] = result.solution.solve_seconds
    return PointResult(metrics=metrics, status=result.solution.status, arrays=arrays)
