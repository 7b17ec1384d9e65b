"""Readings of the paper's mixed-error set-up (Tables IX-XI), as a scenario evaluator.

The paper does not say which rows a deleted contact costs, nor in which order the errors
are applied. ``evaluate_reading`` runs one point under a named reading (the ``reading``
key of the point's inference settings) so a study scenario can set them side by side:

- ``spec``: spec sections 7-8, as every other scenario (a deleted contact loses its
  columns only; the measured stresses still include its force);
- ``C_withholds_stresses``: a particle that lost a contact also loses its stress rows;
- ``C_drops_balance_rows``: a particle that lost a contact also loses its 6 force and
  moment balance rows (which its remaining contacts can no longer satisfy);
- ``C_stresses_from_kept``: the measured stresses are those the kept contacts transmit
  (the deleted contacts' share taken out before the noise), so b and K_st agree;
- ``S_drops_balance_rows``: a particle without a stress also loses its force and moment
  balance rows (a missing stress costs all 12 rows, not 6);
- ``V_before_C``: virtual contacts are added before contacts are deleted (so deletions
  can hit virtual contacts and the fraction counts them);
- ``f_e_counts_deleted``: spec inference, but f_e and theta_e also average over the
  deleted contacts (inferred force 0, error |f_GT|);
- ``stresses_shuffled``: a reference, not a reading: the measured stresses permuted at
  random among the particles that have one (what stresses attached to the wrong
  particles cost).

Every reading measures with harness.inference.metrics.force_errors over the true contacts,
normalised by <|f_GT|> of the contacts averaged over.
"""

from __future__ import annotations

import dataclasses
import logging
from functools import lru_cache

import numpy as np
import pandas as pd

from ..data.dataset import Dataset
from ..errors import UserError
from ..inference import InferenceSettings, infer
from ..inference.api import solve_settings
from ..inference.problem import build_problem
from ..inference.solvers import DEFAULT_SOLVER, get_solver
from ..inference.metrics import force_errors
from ..mechanics.operators import stresses_from_forces
from ..data.perturbations import apply_chain
from ..registry import EVALUATORS, SOLVERS
from ..sweep.model import Point
from ..sweep.point_result import PointResult

log = logging.getLogger(__name__)

READINGS = ("spec", "C_withholds_stresses", "C_drops_balance_rows", "C_stresses_from_kept", "S_drops_balance_rows",
            "V_before_C",
            "f_e_counts_deleted", "stresses_shuffled")


@lru_cache(maxsize=4)
def load_dataset(path: str) -> Dataset:
    """A dataset, loaded once per process."""
    return Dataset.load(path)


def _table(ds: Dataset) -> pd.DataFrame:
    """Each contact's two bodies and contact point (m), the columns that identify it."""
    x = ds.contact_point_m
    return pd.DataFrame({"p": ds.contact_p, "q": ds.contact_q, "w": ds.contact_wall,
                         "x": x[:, 0], "y": x[:, 1], "z": x[:, 2]})


def deleted_contacts(exact: Dataset, measured: Dataset) -> np.ndarray:
    """Mask over the exact contacts: those absent from the measured (true) contacts."""
    kept = _table(measured.select_contacts(~measured.virtual_mask)).drop_duplicates()
    found = _table(exact).merge(kept, how="left", indicator=True)["_merge"].to_numpy()
    return found == "left_only"


def _touched(ds: Dataset, mask: np.ndarray) -> np.ndarray:
    """Particles at either end of the masked contacts."""
    ends = np.concatenate([ds.contact_p[mask], ds.contact_q[mask]])
    return np.unique(ends[ends >= 0])


def _solve(measured: Dataset, settings, drop_balance_of: np.ndarray | None = None):
    """(forces (N_c, 3) N, status) of one inference, optionally without some particles' balance rows."""
    if drop_balance_of is None or len(drop_balance_of) == 0:
        result = infer(measured, settings, true_contacts=~measured.virtual_mask, require_optimal=False)
        return result.forces_n, result.solution.status
    problem = build_problem(measured, method=settings.method, norm=settings.norm, lam=settings.lam,
                            objective=settings.objective, cone=settings.cone, facets=settings.facets)
    keep = np.ones(problem.A_eq.shape[0], bool)
    keep[(6 * drop_balance_of[:, None] + np.arange(6)).ravel()] = False
    problem = dataclasses.replace(problem, A_eq=problem.A_eq[keep])
    solution = get_solver(settings.solver)(problem, **solve_settings(settings))
    return solution.forces_n, solution.status


def evaluate_reading(point: Point) -> PointResult:
    """Perturb, infer and measure one point under ``point.settings["reading"]``."""
    inference = dict(point.settings)
    reading = inference.pop("reading", "spec")
    if reading not in READINGS:
        raise UserError(f"unknown reading {reading!r}; known: {', '.join(READINGS)}")
    settings = InferenceSettings.from_dict(inference)
    exact = load_dataset(point.dataset)
    chain = list(point.chain)
    if reading == "V_before_C":
        names = [n for n, _ in chain]
        if "virtual_contacts" in names and "missing_contacts" in names:
            i, j = names.index("missing_contacts"), names.index("virtual_contacts")
            chain[i], chain[j] = chain[j], chain[i]
    measured = apply_chain(exact, chain, point.seed, point.replicate)
    deleted = deleted_contacts(exact, measured)
    touched = _touched(exact, deleted)
    drop = None
    if reading == "C_withholds_stresses":
        stress = measured.stress_pa.copy()
        stress[touched] = np.nan
        measured = measured.replace(stress_pa=stress)
    elif reading == "C_stresses_from_kept":
        kept = exact.select_contacts(~deleted)
        share = stresses_from_forces(exact, exact.force_n) - stresses_from_forces(kept, kept.force_n)
        measured = measured.replace(stress_pa=measured.stress_pa - share)
    elif reading == "C_drops_balance_rows":
        drop = touched
    elif reading == "S_drops_balance_rows":
        drop = np.flatnonzero(np.isnan(measured.stress_pa).any(axis=1))
    elif reading == "stresses_shuffled":
        stress = measured.stress_pa.copy()
        have = np.flatnonzero(~np.isnan(stress).any(axis=1))
        rng = np.random.default_rng([point.seed, point.replicate, len(chain)])
        stress[have] = stress[rng.permutation(have)]
        measured = measured.replace(stress_pa=stress)
    forces, status = _solve(measured, settings, drop)
    true = ~measured.virtual_mask
    f, g, normals = np.nan_to_num(forces[true]), measured.force_n[true], measured.contact_normal[true]
    if reading == "f_e_counts_deleted":
        f = np.vstack([f, np.zeros((int(deleted.sum()), 3))])
        g = np.vstack([g, exact.force_n[deleted]])
        normals = np.vstack([normals, exact.contact_normal[deleted]])
    fe = force_errors(f, g, normals)
    metrics = {"f_e": fe.f_e, "theta_e_deg": fe.theta_e, "zeroed_fraction": fe.zeroed_fraction,
               "n_deleted": float(deleted.sum()), "n_touched": float(len(touched)),
               "n_withheld": float(np.isnan(measured.stress_pa).any(axis=1).sum()),
               "n_virtual": float(measured.virtual_mask.sum())}
    return PointResult(metrics=metrics, status=status)


def key_parts(point: Point, canonical: dict) -> dict:
    """The back-end it will use, picked by name at run time (out of reach of its code closure)."""
    solver = canonical.get("solver", DEFAULT_SOLVER)
    return {"code": {"solver": SOLVERS.get(solver).code_hash}} if solver in SOLVERS else {}


EVALUATORS.register("paper_readings", evaluate_reading, table="inference", key=key_parts)
