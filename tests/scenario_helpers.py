"""Cheap point evaluators for the scenario tests (named ``tests.scenario_helpers:NAME`` in scenario files)."""

from __future__ import annotations

import os
import time

import numpy as np

from harness.data.perturbations import apply_chain
from harness.io.readers import load_dataset
from harness.sweep.point_result import PointResult


def fake(point) -> PointResult:
    """Apply the chain, then report cheap numbers; sleeps ``inference.sleep_s``; fails when asked.

    Every call appends a line to $HARNESS_TEST_LOG, so a test can count real computations.
    """
    ds = apply_chain(load_dataset(point.dataset), point.chain, point.seed, point.replicate)
    if log := os.environ.get("HARNESS_TEST_LOG"):
        with open(log, "a") as fh:
            fh.write(f"{point.describe()}\n")
    time.sleep(float(point.settings.get("sleep_s", 0.0)))
    if point.labels.get("x") == point.settings.get("fail_at"):
        raise RuntimeError("this point fails on purpose")
    f = np.linalg.norm(ds.force_n, axis=1)
    noise = float(np.nanstd(ds.stress_pa) / max(np.nanmean(np.abs(ds.stress_pa)), 1e-30))
    return PointResult(metrics={"f_e": noise, "theta_e_deg": 10 * noise, "n_contacts": ds.n_contacts},
                       arrays={"f_gt_norm": f / f.mean(), "f_se_norm": np.zeros_like(f)})
