"""Sign, ordering and frame conventions shared by every module (spec section 2).

Contact a joins particle p(a) and body q(a) (a particle or a wall); f_a is the force
on p(a) by q(a); n_a is the unit normal pointing into p(a). Voigt order is
(11, 22, 33, 23, 13, 12) everywhere (the paper's Eq. 11 lists (12, 13, 23): a typo).
"""

from __future__ import annotations

import numpy as np

#: Voigt component names, in the order used by every table and every operator row.
VOIGT = ("11", "22", "33", "23", "13", "12")
#: (i, j) tensor indices of each Voigt component.
VOIGT_INDEX = ((0, 0), (1, 1), (2, 2), (1, 2), (0, 2), (0, 1))
#: Index value used for "no particle" (the q body of a wall contact).
WALL = -1


def voigt_to_tensor(voigt: np.ndarray) -> np.ndarray:
    """(..., 6) Voigt stresses -> (..., 3, 3) symmetric tensors."""
    voigt = np.asarray(voigt, dtype=float)
    out = np.empty(voigt.shape[:-1] + (3, 3))
    for k, (i, j) in enumerate(VOIGT_INDEX):
        out[..., i, j] = voigt[..., k]
        out[..., j, i] = voigt[..., k]
    return out


def tensor_to_voigt(tensor: np.ndarray) -> np.ndarray:
    """(..., 3, 3) tensors -> (..., 6) Voigt vectors of their symmetric part."""
    tensor = np.asarray(tensor, dtype=float)
    sym = 0.5 * (tensor + np.swapaxes(tensor, -1, -2))
    return np.stack([sym[..., i, j] for i, j in VOIGT_INDEX], axis=-1)


def von_mises(voigt: np.ndarray) -> np.ndarray:
    """Von Mises equivalent stress of (..., 6) Voigt stresses (same unit)."""
    s = np.asarray(voigt, dtype=float)
    s11, s22, s33, s23, s13, s12 = (s[..., k] for k in range(6))
    return np.sqrt(
        0.5 * ((s11 - s22) ** 2 + (s22 - s33) ** 2 + (s33 - s11) ** 2)
        + 3.0 * (s23**2 + s13**2 + s12**2)
    )


def tangent_frames(normals: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Orthonormal tangent pair (t1, t2) for each unit normal, vectorised.

    t1 is built from the coordinate axis least aligned with n, so the frame is
    well conditioned for every direction; (t1, t2, n) is right-handed.
    """
    n = np.asarray(normals, dtype=float)
    helper = np.zeros_like(n)
    helper[np.arange(len(n)), np.argmin(np.abs(n), axis=1)] = 1.0
    t1 = np.cross(n, helper)
    t1 /= np.linalg.norm(t1, axis=1, keepdims=True)
    t2 = np.cross(n, t1)
    return t1, t2


def kappa_coefficient(mean_coordination: float) -> float:
    """kappa_p / R_p for spheres (spec section 3): -0.02216 n + 1.2008."""
    return -0.02216 * mean_coordination + 1.2008
