"""Pose errors, absolute and relative, and their derivatives from board twists.

Absolute (AMC), 6 rows per pose::

    e_i = [ p_meas,i - p_model,i ;  log(R_model,i^T R_meas,i)^v ]

Relative (RMC, Lu & Hayes Eqs. 3-6), 6 rows per pair (i, j) of a `Pairing`::

    dp   = (p_j - p_i)_meas - (p_j - p_i)_model                 (camera frame)
    dphi = log( (R_i^T R_j)_model^T (R_i^T R_j)_meas )^v

Rows are stacked pose (or pair) major, ``[dp (3), dphi (3)]`` each. The identification
Jacobian ``J`` is the derivative of the *model* side: ``e(x + dx) = e(x) - J dx + O(dx^2)``, so
a Gauss-Newton step solves ``J dx = e``. With the board twists ``(dp_k, dphi_k)`` of
`rmc.kinematics` (camera frame) and the inverse left Jacobian of SO(3) ``Jl^-1``:

    absolute:  J_p = dp_i,          J_r = Jl^-1(e_r) R_i^T dphi_i
    relative:  J_p = dp_j - dp_i,   J_r = Jl^-1(e_r) R_j^T (dphi_j - dphi_i)

(the model's relative rotation moves by ``R_j^T (dphi_j - dphi_i)`` in the frame of pose j).
It is exact, including the SO(3) log's derivative, so it equals central differences of ``-e``
at any residual size.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .geometry import so3_left_jacobian_inv, so3_log

PAIRINGS: tuple[str, ...] = ("consecutive", "star")


@dataclass(frozen=True)
class Pairing:
    """Which poses a relative error compares.

    Attributes
    ----------
    kind : {'consecutive', 'star'}
        ``consecutive``: (0,1), (1,2), ... as in the paper (the order the robot visited the
        poses); ``star``: (reference, j) for every other j.
    reference : int
        The reference pose of ``star``.
    """

    kind: str = "consecutive"
    reference: int = 0

    def __post_init__(self) -> None:
        if self.kind not in PAIRINGS:
            raise ValueError(f"pairs must be one of {PAIRINGS}, got {self.kind!r}")

    def pairs(self, n_poses: int) -> np.ndarray:
        """Index pairs (i, j), shape (n_pairs, 2), int."""
        if self.kind == "consecutive":
            i = np.arange(max(n_poses - 1, 0))
            return np.stack([i, i + 1], axis=1)
        j = np.delete(np.arange(n_poses), self.reference) if n_poses else np.arange(0)
        return np.stack([np.full_like(j, self.reference), j], axis=1)

    @property
    def label(self) -> str:
        return "consecutive pairs" if self.kind == "consecutive" else \
            f"star pairs (every pose against pose {self.reference})"


def absolute_errors(T_model: np.ndarray, T_meas: np.ndarray) -> np.ndarray:
    """Absolute errors, shape (n_poses, 6): ``[dp (m), dphi (rad)]``."""
    dp = T_meas[:, :3, 3] - T_model[:, :3, 3]
    R_err = np.swapaxes(T_model[:, :3, :3], 1, 2) @ T_meas[:, :3, :3]
    return np.concatenate([dp, so3_log(R_err)], axis=1)


def relative_errors(T_model: np.ndarray, T_meas: np.ndarray, ij: np.ndarray) -> np.ndarray:
    """Relative errors of the pairs ``ij`` (n_pairs, 2), shape (n_pairs, 6)."""
    i, j = ij[:, 0], ij[:, 1]
    dp = (T_meas[j, :3, 3] - T_meas[i, :3, 3]) - (T_model[j, :3, 3] - T_model[i, :3, 3])
    Q_model = np.swapaxes(T_model[i, :3, :3], 1, 2) @ T_model[j, :3, :3]
    Q_meas = np.swapaxes(T_meas[i, :3, :3], 1, 2) @ T_meas[j, :3, :3]
    return np.concatenate([dp, so3_log(np.swapaxes(Q_model, 1, 2) @ Q_meas)], axis=1)


def absolute_jacobian(T_model: np.ndarray, dp: np.ndarray, dphi: np.ndarray,
                      e: np.ndarray) -> np.ndarray:
    """Jacobian blocks of absolute errors, shape (n_poses, 6, n_params).

    ``dp, dphi`` (n_poses, n_params, 3) are the board twists, ``e`` (n_poses, 6) the errors.
    """
    # rows of Jl^-1 R^T dphi_k: dphi_k^T (R Jl^-T), one batched product (not a 3-way einsum)
    M = T_model[:, :3, :3] @ np.swapaxes(so3_left_jacobian_inv(e[:, 3:]), 1, 2)
    Jr = dphi @ M
    return np.swapaxes(np.concatenate([dp, Jr], axis=2), 1, 2)


def relative_jacobian(T_model: np.ndarray, dp: np.ndarray, dphi: np.ndarray, e: np.ndarray,
                      ij: np.ndarray) -> np.ndarray:
    """Jacobian blocks of relative errors, shape (n_pairs, 6, n_params)."""
    i, j = ij[:, 0], ij[:, 1]
    M = T_model[j, :3, :3] @ np.swapaxes(so3_left_jacobian_inv(e[:, 3:]), 1, 2)
    Jr = (dphi[j] - dphi[i]) @ M
    return np.swapaxes(np.concatenate([dp[j] - dp[i], Jr], axis=2), 1, 2)


__all__ = ["Pairing", "PAIRINGS", "absolute_errors", "relative_errors", "absolute_jacobian",
           "relative_jacobian"]
