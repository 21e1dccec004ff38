"""Per-view weights of pose errors: whitening from the measured pose covariances.

A measured board pose carries a covariance ``C_i`` (6x6) in the coordinates of
measurements.csv, ``[t (m), r (rotation vector, rad)]``. The pose errors (`rmc.pose_errors`)
see the noise as ``n_i = [n_p, n_r]``: the position noise as it is, and the rotation noise as
a body-frame rotation, ``R(r + dr) = R(r) exp(Jr(r) dr)`` with the right Jacobian of SO(3)
at the measured rotation. So the noise of the errors is

    C'_i = M_i C_i M_i^T,      M_i = blockdiag(I_3, Jr(r_i))                  (docs/method.md §11)

The errors are ``e = D n`` (`rmc.uncertainty`): ``D = I`` for absolute errors; for a pair
(i, j) position ``n_p,j - n_p,i`` and orientation ``n_r,j - Q^T n_r,i`` with ``Q = R_i^T R_j``
(measured). Their covariance ``C_e = D blockdiag(C'_i) D^T`` is

* block diagonal for absolute errors;
* block tridiagonal (6x6 blocks, band 11) for consecutive pairs: neighbouring pairs share a
  pose;
* block diagonal plus a rank-6 term for star pairs: every pair shares the reference pose,
  ``C_e = B + G C'_0 G^T``.

Gauss-Newton on whitened errors minimises ``e^T C_e^-1 e``: with a factor ``W`` such that
``W C_e W^T = I`` it solves ``(W J) dx = W e``. ``W`` is ``L^-1`` of the Cholesky factor
(banded for consecutive pairs); for star pairs, with ``L_B`` the block-diagonal factor of
``B`` and ``V = L_B^-1 G L_0 = U_v S_v ...`` (thin SVD),
``W = (I + U_v ((1 + S_v^2)^(-1/2) - 1) U_v^T) L_B^-1`` (a symmetric square root of
``(I + V V^T)^-1``). The weights depend only on the measurements, never on the model, so they
are computed once per identification.

The view-level outlier test (`rmc.robust`) needs ``D^T C_e^-1 D``'s diagonal blocks. ``D`` has
full row rank and its null space is spanned by the noise of one rigid motion of every pose,
``N_i = blockdiag(I_3, R_i^T)`` (one translation, one camera-frame rotation), so

    D^T C_e^-1 D = C'^-1 - C'^-1 N (N^T C'^-1 N)^-1 N^T C'^-1,

which is O(n) (for absolute errors ``D = I`` and it is ``C'^-1``).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy.linalg import cho_solve_banded, cholesky_banded, solve_banded

from .geometry import so3_log, so3_right_jacobian

#: Band of a consecutive-pair covariance: 6x6 blocks on the diagonal and beside it.
_BAND = 11


def error_noise_covariance(T_cam_board: np.ndarray, cov_t_r: np.ndarray) -> np.ndarray:
    """Per-view noise ``[n_p, n_r (body frame)]`` from the covariance of ``[t, r]``.

    Parameters
    ----------
    T_cam_board : array, shape (n, 4, 4)
        Measured board poses.
    cov_t_r : array, shape (n, 6, 6)
        Covariance of ``[tx, ty, tz (m), rx, ry, rz (rad)]`` as measurements.csv.

    Returns
    -------
    cov : array, shape (n, 6, 6)
        ``M C M^T`` with ``M = blockdiag(I, Jr(r))``; m^2, m rad, rad^2.
    """
    cov_t_r = np.asarray(cov_t_r, dtype=float)
    n = T_cam_board.shape[0]
    if cov_t_r.shape != (n, 6, 6):
        raise ValueError(f"pose covariances must have shape ({n}, 6, 6), got {cov_t_r.shape}")
    M = np.zeros((n, 6, 6))
    M[:, :3, :3] = np.eye(3)
    M[:, 3:, 3:] = so3_right_jacobian(so3_log(T_cam_board[:, :3, :3]))
    C = M @ cov_t_r @ np.swapaxes(M, 1, 2)
    return 0.5 * (C + np.swapaxes(C, 1, 2))


def isotropic_noise_covariance(n: int, sigma_position_m: float, sigma_orientation_rad: float
                               ) -> np.ndarray:
    """``diag(s_p^2 I, s_r^2 I)`` for every view, shape (n, 6, 6) (the §6 noise model)."""
    # floored at 1 nm and 1 nrad: far below any measurement, above rounding
    d = np.r_[np.full(3, max(sigma_position_m, 1e-9) ** 2),
              np.full(3, max(sigma_orientation_rad, 1e-9) ** 2)]
    return np.broadcast_to(np.diag(d), (n, 6, 6)).copy()


def _pair_blocks(T_cam_board: np.ndarray, ij: np.ndarray) -> np.ndarray:
    """``A_i`` of each pair, the block of D on pose i: ``-blockdiag(I, Q^T)``, (p, 6, 6)."""
    R = T_cam_board[:, :3, :3]
    Q = np.swapaxes(R[ij[:, 0]], 1, 2) @ R[ij[:, 1]]
    A = np.zeros((len(ij), 6, 6))
    A[:, :3, :3] = -np.eye(3)
    A[:, 3:, 3:] = -np.swapaxes(Q, 1, 2)
    return A


def _blocks_apply(B: np.ndarray, M: np.ndarray) -> np.ndarray:
    """Block-diagonal (p, 6, 6) times M (6p,) or (6p, k)."""
    k = M.reshape(B.shape[0], 6, -1)
    return np.einsum("pij,pjk->pik", B, k).reshape(M.shape)


@dataclass(frozen=True)
class Whitening:
    """``W`` with ``W C_e W^T = I`` for the errors of one residual kind, and ``C_e^-1``.

    Attributes
    ----------
    structure : {'absolute', 'consecutive', 'star'}
    view_cov : array, shape (n_views, 6, 6)
        ``C'_i`` of every view, noise coordinates.
    T_cam_board : array, shape (n_views, 4, 4)
        Measured poses (pair rotations, null space).
    ij : array, shape (n_pairs, 2), or None
    """

    structure: str
    view_cov: np.ndarray
    T_cam_board: np.ndarray
    ij: np.ndarray | None
    _factors: tuple = ()

    @classmethod
    def build(cls, view_cov: np.ndarray, T_cam_board: np.ndarray, ij: np.ndarray | None,
              pairing: str = "consecutive") -> Whitening:
        """Factorise ``C_e`` once. ``view_cov`` in noise coordinates (`error_noise_covariance`)."""
        C = np.asarray(view_cov, dtype=float)
        if ij is None:
            L = np.linalg.cholesky(C)
            return cls("absolute", C, T_cam_board, None, (np.linalg.inv(L), np.linalg.inv(C)))
        A = _pair_blocks(T_cam_board, ij)
        i, j = ij[:, 0], ij[:, 1]
        # own blocks: A_j = I on pose j, A_i on pose i
        diag = C[j] + A @ C[i] @ np.swapaxes(A, 1, 2)
        if pairing == "consecutive":
            p = len(ij)
            # pair p+1's pose i is pair p's pose j: Cov(e_{p+1}, e_p) = A_{p+1} C_{p+1} I
            off = A[1:] @ C[i[1:]]                                    # (p-1, 6, 6)
            # lower band storage: ab[i - j, j] = C_e[i, j]
            band = np.zeros((_BAND + 1, 6 * p))
            r, k = np.tril_indices(6)                                 # within diagonal blocks
            band[(r - k)[None, :], 6 * np.arange(p)[:, None] + k] = diag[:, r, k]
            r, k = (a.ravel() for a in np.indices((6, 6)))            # below: next block row
            band[(6 + r - k)[None, :], 6 * np.arange(p - 1)[:, None] + k] = off[:, r, k]
            Lb = cholesky_banded(band, lower=True)
            return cls("consecutive", C, T_cam_board, ij, (Lb,))
        # star: C_e = B + G C_0 G^T with B = blockdiag(C_j), G_p = A_p (all on the reference)
        ref = int(i[0])
        LB = np.linalg.cholesky(C[j])
        LBinv = np.linalg.inv(LB)
        L0 = np.linalg.cholesky(C[ref])
        V = np.einsum("pij,pjk,kl->pil", LBinv, A, L0).reshape(-1, 6)
        Uv, s, _ = np.linalg.svd(V, full_matrices=False)
        return cls("star", C, T_cam_board, ij, (LBinv, Uv, s))

    # ------------------------------------------------------------------------- operators
    def apply(self, M: np.ndarray) -> np.ndarray:
        """``W M`` for M of shape (m,) or (m, k)."""
        if self.structure == "absolute":
            return _blocks_apply(self._factors[0], M)
        if self.structure == "consecutive":
            return solve_banded((_BAND, 0), self._factors[0], M)
        LBinv, Uv, s = self._factors
        Y = _blocks_apply(LBinv, M)
        f = (1.0 / np.sqrt(1.0 + s**2) - 1.0).reshape((-1,) + (1,) * (Y.ndim - 1))
        return Y + Uv @ (f * (Uv.T @ Y))

    def solve(self, M: np.ndarray) -> np.ndarray:
        """``C_e^-1 M`` for M of shape (m,) or (m, k)."""
        if self.structure == "absolute":
            return _blocks_apply(self._factors[1], M)
        if self.structure == "consecutive":
            return cho_solve_banded((self._factors[0], True), M)
        LBinv, Uv, s = self._factors
        Y = _blocks_apply(LBinv, M)
        g = (s**2 / (1.0 + s**2)).reshape((-1,) + (1,) * (Y.ndim - 1))
        Y = Y - Uv @ (g * (Uv.T @ Y))
        return _blocks_apply(np.swapaxes(LBinv, 1, 2), Y)

    def apply_Dt(self, M: np.ndarray) -> np.ndarray:
        """``D^T M`` for M (m,) or (m, k): shape (n_views, 6) or (n_views, 6, k)."""
        n = self.view_cov.shape[0]
        Mb = M.reshape(-1, 6, *M.shape[1:])
        if self.ij is None:
            return Mb.copy()
        A = _pair_blocks(self.T_cam_board, self.ij)
        out = np.zeros((n,) + Mb.shape[1:])
        i, j = self.ij[:, 0], self.ij[:, 1]
        out[j] += Mb                                   # every pose is some pair's j once
        AtM = np.einsum("pji,pj...->pi...", A, Mb)
        if np.unique(i).size == i.size:                # consecutive: fancy += is exact
            out[i] += AtM
        else:                                          # star: all on the reference
            np.add.at(out, i, AtM)
        return out

    def view_information(self) -> np.ndarray:
        """Diagonal blocks of ``D^T C_e^-1 D``, shape (n_views, 6, 6)."""
        Cinv = np.linalg.inv(self.view_cov)
        if self.ij is None:
            return Cinv
        N = np.zeros_like(Cinv)
        N[:, :3, :3] = np.eye(3)
        N[:, 3:, 3:] = np.swapaxes(self.T_cam_board[:, :3, :3], 1, 2)
        CN = Cinv @ N                                                    # (n, 6, 6)
        S = np.einsum("nji,njk->ik", N, CN)
        return Cinv - CN @ np.linalg.inv(S) @ np.swapaxes(CN, 1, 2)


__all__ = ["Whitening", "error_noise_covariance", "isotropic_noise_covariance"]
