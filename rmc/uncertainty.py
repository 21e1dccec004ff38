"""Standard deviations of identified errors that account for how the errors are formed.

The textbook ``s^2 (J^T J)^-1`` (docs/method.md, "Uncertainty") assumes independent,
equal-variance rows. Pose errors are neither: position rows are in m and orientation rows in
rad with different noise, and a relative error ``x_j - x_i`` shares the noise of pose i with
its neighbours (consecutive pairs) or with every pair (star). We model the measurement noise
as independent per pose, ``n_i = [n_p (3), n_r (3)]`` with ``Cov = diag(s_p^2 I, s_r^2 I)``,
so that ``e = D n`` with a sparse ``D``:

* absolute: ``D = I``;
* relative pair (i, j): position ``n_p,j - n_p,i``, orientation ``n_r,j - Q^T n_r,i`` with
  ``Q = R_i^T R_j`` (the orientation noise is in the board frame).

The estimate ``dz = J^+ e`` then has ``Cov = J^+ D Cov(n) D^T J^+T``; ``s_p^2`` and ``s_r^2``
come from the residual ``r = (I - H) e`` by the unbiased moment equations
``E |r_y|^2 = sum_x s_x^2 |P_y (I - H) D_x|_F^2`` (y, x in {position, orientation}).
For absolute mode this reduces to the usual formula, per row type.
"""

from __future__ import annotations

import numpy as np


def _apply_Dt(M: np.ndarray, n_poses: int, ij: np.ndarray | None, Q: np.ndarray | None
              ) -> tuple[np.ndarray, np.ndarray]:
    """``M D_p`` and ``M D_r`` for M of shape (k, m): shapes (k, n_poses, 3) each."""
    k = M.shape[0]
    blocks = M.reshape(k, -1, 6)
    if ij is None:
        return blocks[:, :, :3].copy(), blocks[:, :, 3:].copy()
    out_p = np.zeros((k, n_poses, 3))
    out_r = np.zeros((k, n_poses, 3))
    i, j = ij[:, 0], ij[:, 1]
    # row vector times -Q^T: (k, P, 3) @ (P, 3, 3)^T
    rot_i = -np.einsum("kpa,pba->kpb", blocks[:, :, 3:], Q)
    out_p[:, j] += blocks[:, :, :3]            # every pose is some pair's j at most once
    out_r[:, j] += blocks[:, :, 3:]
    if np.unique(i).size == i.size:            # consecutive pairs: fancy += is exact
        out_p[:, i] -= blocks[:, :, :3]
        out_r[:, i] += rot_i
    else:                                      # star: every pair on the reference
        np.add.at(out_p, (slice(None), i), -blocks[:, :, :3])
        np.add.at(out_r, (slice(None), i), rot_i)
    return out_p, out_r


def _pair_rotations(T_cam_board: np.ndarray, ij: np.ndarray | None) -> np.ndarray | None:
    if ij is None:
        return None
    R = T_cam_board[:, :3, :3]
    return np.swapaxes(R[ij[:, 0]], 1, 2) @ R[ij[:, 1]]


def noise_moment_equations(J: np.ndarray, e: np.ndarray, T_cam_board: np.ndarray,
                           ij: np.ndarray | None, svd: tuple | None = None
                           ) -> tuple[np.ndarray, np.ndarray]:
    """The moment equations ``A [s_p^2, s_r^2] = b`` of the per-pose noise levels.

    ``A[y, x] = |P_y (I - H) D_x|_F^2`` and ``b[y] = |P_y (I - H) e|^2`` with the hat matrix
    ``H = J J^+`` and y, x in (position, orientation) rows.

    Returns
    -------
    A : array, shape (2, 2)
    b : array, shape (2,)
    """
    n_poses = T_cam_board.shape[0]
    m, r = J.shape
    U = (np.linalg.svd(J, full_matrices=False) if svd is None else svd)[0]
    Q = _pair_rotations(T_cam_board, ij)
    pos_rows = np.zeros(m, dtype=bool)
    pos_rows.reshape(-1, 6)[:, :3] = True
    # |P_y D_x|_F^2: D's own blocks (each I or a rotation contributes 3 per block)
    blocks_per_row_group = 1 if ij is None else 2
    own = 3.0 * blocks_per_row_group * (m // 6)
    Ut = U.T                                                  # (r, m)
    B = [b.reshape(r, -1) for b in _apply_Dt(Ut, n_poses, ij, Q)]   # U^T D_x
    A = np.zeros((2, 2))
    for y, rows in enumerate((pos_rows, ~pos_rows)):
        Uy = np.where(rows[None, :], Ut, 0.0)                 # U_y^T = (P_y U)^T
        C = [c.reshape(r, -1) for c in _apply_Dt(Uy, n_poses, ij, Q)]  # U_y^T D_x
        G = Uy @ Uy.T
        for x in range(2):
            A[y, x] = (own if x == y else 0.0) - 2.0 * np.sum(B[x] * C[x]) \
                + np.sum(B[x] * (G @ B[x]))
    res = e - U @ (U.T @ e)
    b = np.array([res[pos_rows] @ res[pos_rows], res[~pos_rows] @ res[~pos_rows]])
    return A, b


def pose_covariance(J: np.ndarray, var_position_m2: float, var_orientation_rad2: float,
                    T_cam_board: np.ndarray, ij: np.ndarray | None, svd: tuple | None = None
                    ) -> np.ndarray:
    """``J^+ D Cov(n) D^T J^+T`` for given per-pose noise variances, shape (r, r)."""
    n_poses = T_cam_board.shape[0]
    r = J.shape[1]
    U, s, Vt = np.linalg.svd(J, full_matrices=False) if svd is None else svd
    pinv = (Vt.T / s) @ U.T                                   # (r, m)
    Gp, Gr = _apply_Dt(pinv, n_poses, ij, _pair_rotations(T_cam_board, ij))
    Gp, Gr = Gp.reshape(r, -1), Gr.reshape(r, -1)
    return var_position_m2 * Gp @ Gp.T + var_orientation_rad2 * Gr @ Gr.T


def pose_noise_covariance(J: np.ndarray, e: np.ndarray, T_cam_board: np.ndarray,
                          ij: np.ndarray | None) -> tuple[np.ndarray, float, float]:
    """Covariance of the least-squares estimate ``J^+ e`` under per-pose measurement noise
    whose two levels are estimated from the residual (`noise_moment_equations`).

    Parameters
    ----------
    J : array, shape (m, r)
        Identification Jacobian of the identified parameters (full column rank).
    e : array, shape (m,)
        Errors at the solution.
    T_cam_board : array, shape (n_poses, 4, 4)
        Measured board poses (for the pair rotations Q).
    ij : array of int, shape (n_pairs, 2), or None
        The pairs of relative errors; None for absolute errors (one per pose).

    Returns
    -------
    cov : array, shape (r, r)
        m^2, m rad, rad^2.
    sigma_position_m, sigma_orientation_rad : float
        Estimated per-pose noise of the measurements.
    """
    svd = np.linalg.svd(J, full_matrices=False)         # shared by both steps
    A, b = noise_moment_equations(J, e, T_cam_board, ij, svd)
    try:
        var = np.linalg.solve(A, b)
    except np.linalg.LinAlgError:
        var = b / np.maximum(np.diag(A), 1e-300)
    var = np.maximum(var, 0.0)
    cov = pose_covariance(J, var[0], var[1], T_cam_board, ij, svd)
    return cov, float(np.sqrt(var[0])), float(np.sqrt(var[1]))
