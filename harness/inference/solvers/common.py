"""Constraint blocks shared by the back-ends: friction cones and pyramids on x."""

from __future__ import annotations

import numpy as np
import scipy.sparse as sp

from ..problem import Problem


def pyramid_rows(problem: Problem) -> sp.csr_matrix:
    """G (n_rows, n_u) with G x <= 0 the inscribed pyramid of every frictional contact.

    Facet k of m has outward normal angle (k + 1/2) 2 pi / m in the (t1, t2) plane and
    the polygon's vertices lie on the circle ||f_t|| = mu f_n (inscribed), so each row is
    cos(phi_k) x_t1 + sin(phi_k) x_t2 - mu cos(pi / m) x_n <= 0.
    """
    m = problem.facets
    fr = np.flatnonzero(problem.frictional)
    first = problem.first_unknown[fr]
    phi = (np.arange(m) + 0.5) * 2 * np.pi / m
    n_rows = len(fr) * m
    rows = np.repeat(np.arange(n_rows), 3)
    cols = np.stack([np.repeat(first, m), np.repeat(first + 1, m), np.repeat(first + 2, m)], 1)
    vals = np.stack([np.repeat(-problem.mu[fr] * np.cos(np.pi / m), m),
                     np.tile(np.cos(phi), len(fr)), np.tile(np.sin(phi), len(fr))], 1)
    return sp.csr_matrix((vals.ravel(), (rows, cols.ravel())), shape=(n_rows, problem.n_unknowns))


def normal_rows(problem: Problem) -> sp.csr_matrix:
    """S (N_c, n_u) selecting every contact's x_n (so S x >= 0 is f_n >= 0)."""
    n_c = problem.n_contacts
    return sp.csr_matrix((np.ones(n_c), (np.arange(n_c), problem.first_unknown)),
                         shape=(n_c, problem.n_unknowns))


def soc_rows(problem: Problem) -> tuple[sp.csr_matrix, np.ndarray]:
    """C (3 N_f, n_u) with C x = (mu x_n, x_t1, x_t2) per frictional contact (each a
    3-dimensional second-order cone), and the frictionless contacts' indices."""
    fr = np.flatnonzero(problem.frictional)
    first = problem.first_unknown[fr]
    rows = np.arange(3 * len(fr))
    cols = (first[:, None] + np.arange(3)).ravel()
    vals = np.stack([problem.mu[fr], np.ones(len(fr)), np.ones(len(fr))], 1).ravel()
    C = sp.csr_matrix((vals, (rows, cols)), shape=(3 * len(fr), problem.n_unknowns))
    return C, np.flatnonzero(~problem.frictional)
