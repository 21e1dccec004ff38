"""Observability indices of an identification Jacobian (Sun & Hollerbach, ICRA 2008).

With ``sigma_1 >= ... >= sigma_L`` the singular values of ``J`` (m rows) on the identifiable,
pool-scaled columns::

    O1 = (sigma_1 ... sigma_L)^(1/L) / sqrt(m)       Borm & Menq; D-optimality
    O2 = sigma_L / sigma_1 = 1 / kappa               inverse condition number
    O3 = sigma_L                                     minimum singular value (Nahvi); E-opt.
    O4 = sigma_L^2 / sigma_1                         noise amplification index (Nahvi & Hollerbach)
    O5 = 1 / (1/sigma_1 + ... + 1/sigma_L)           Sun & Hollerbach; related to A-optimality

The planner works on the information ``M = J^T J`` whose eigenvalues are ``lambda = sigma^2``:
`index_of_eigenvalues` gives each index with m = 1 from ``lambda`` and `index_gradient` its
derivative ``d index / d lambda_i``, which weights the first-order screening of a move.
"""

from __future__ import annotations

import numpy as np

INDICES: tuple[str, ...] = ("O1", "O2", "O3", "O4", "O5")
#: Keys of an index report: the five indices and the condition number (pool-scaled columns).
REPORT_KEYS: tuple[str, ...] = INDICES + ("kappa",)


def indices_from_singular_values(s: np.ndarray, m: int) -> dict[str, float]:
    """The five observability indices and kappa from singular values.

    Parameters
    ----------
    s : array, shape (L,)
        Singular values of the (scaled, identifiable-column) Jacobian, any order.
    m : int
        Rows of the Jacobian (equations).

    Returns
    -------
    indices : dict
        ``O1..O5`` and ``kappa = sigma_1/sigma_L`` (inf when sigma_L = 0).
    """
    s = np.sort(np.clip(np.asarray(s, dtype=float), 0.0, None))[::-1]
    if s.size == 0:
        raise ValueError("no singular values")
    s1, sL = s[0], s[-1]
    with np.errstate(divide="ignore"):
        o1 = float(np.exp(np.mean(np.log(s))) / np.sqrt(m)) if sL > 0 else 0.0
        return {"O1": o1,
                "O2": float(sL / s1) if s1 > 0 else 0.0,
                "O3": float(sL),
                "O4": float(sL**2 / s1) if s1 > 0 else 0.0,
                "O5": float(1.0 / np.sum(1.0 / s)) if sL > 0 else 0.0,
                "kappa": float(s1 / sL) if sL > 0 else float("inf")}


def observability_indices(J: np.ndarray) -> dict[str, float]:
    """`indices_from_singular_values` of a Jacobian as it is (no column selection or scaling).

    Parameters
    ----------
    J : array, shape (m, L)
    """
    J = np.asarray(J, dtype=float)
    return indices_from_singular_values(np.linalg.svd(J, compute_uv=False), J.shape[0])


def _index_of_eigenvalues(lam: np.ndarray, index: str) -> np.ndarray:
    """Index (with m = 1) of information eigenvalues ``lam`` (..., L), ascending (eigvalsh)."""
    lam = np.clip(lam, 0.0, None)
    lo, hi = lam[..., 0], lam[..., -1]
    with np.errstate(divide="ignore", invalid="ignore"):
        if index == "O1":
            v = np.exp(0.5 * np.mean(np.log(lam), axis=-1))
        elif index == "O2":
            v = np.sqrt(lo / hi)
        elif index == "O3":
            v = np.sqrt(lo)
        elif index == "O4":
            v = lo / np.sqrt(hi)
        elif index == "O5":
            v = 1.0 / np.sum(1.0 / np.sqrt(lam), axis=-1)
        else:
            raise ValueError(f"index must be one of {INDICES}, got {index!r}")
    return np.where(lo > 0, np.nan_to_num(v, nan=0.0), 0.0)


def _index_gradient(lam: np.ndarray, index: str) -> np.ndarray:
    """d index / d lambda_i at eigenvalues ``lam`` (L,), ascending, all > 0 (m = 1)."""
    g = np.zeros_like(lam)
    lo, hi = lam[0], lam[-1]
    if index == "O1":
        g = np.exp(0.5 * np.mean(np.log(lam))) / (2 * lam.size * lam)
    elif index == "O2":
        g[0], g[-1] = 0.5 / np.sqrt(lo * hi), -0.5 * np.sqrt(lo) / hi**1.5
    elif index == "O3":
        g[0] = 0.5 / np.sqrt(lo)
    elif index == "O4":
        g[0], g[-1] = 1.0 / np.sqrt(hi), -0.5 * lo / hi**1.5
    elif index == "O5":
        g = 0.5 * lam**-1.5 / np.sum(lam**-0.5) ** 2
    return g


__all__ = ["INDICES", "REPORT_KEYS", "indices_from_singular_values", "observability_indices"]
