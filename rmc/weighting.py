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

Variance components (docs/method.md §11). A measured pose is not only as uncertain as the
camera says: the joints land where the commanded angles plus their repeatability put them, and
that noise moves the board by the joint twists ``A_i`` (6x7: the ``theta`` columns of rows
1..7 of `rmc.kinematics.board_motion`, in noise coordinates ``[dp ; R_i^T dphi]``). Each view's
noise is modelled as

    C_i = a C'_i + b A_i A_i^T,

the measured covariance at an unknown scale ``a`` and independent joint noise of an unknown
variance ``b`` (rad^2). With ``V_k = D blockdiag(S_k,i) D^T`` (``S_1 = C'``, ``S_2 = A A^T``)
and ``P = C_e^-1 - C_e^-1 J (J^T C_e^-1 J)^-1 J^T C_e^-1`` at the current ``C_e``, the MINQUE
equations

    sum_l tr(P V_k P V_l) theta_l = e^T P V_k P e

are unbiased for any ``C_e``; iterated (refit, components, weights) they reach the REML
estimate (`estimate_components`). In noise coordinates ``P e = C_e^-1 r`` with ``r`` the
residual of the weighted linear fit, so the right side is ``sum_i u_i^T S_k,i u_i`` with
``u = D^T C_e^-1 r``, and ``D^T P D = B - L L^T`` with ``B = blockdiag(C_i^-1)`` and a low-rank
``L`` (the null-space term above and ``D^T C_e^-1 J`` times the inverse Cholesky factor of
``J^T C_e^-1 J``), so every trace is a sum over views: O(n). Neither needs ``C_e`` factorised:
with ``[J | e] = D K`` (a preimage ``K`` in noise coordinates, once: for consecutive pairs
cumulative sums of the rows from pose 0, which gets 0), ``D^T C_e^-1 [J | e] = (B - L_N L_N^T)
K`` and ``J^T C_e^-1 J = K_J^T D^T C_e^-1 J``, so an iteration costs one 6x6 inverse per view;
only the weights of the result are factorised.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from functools import lru_cache

import numpy as np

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


_PAIR_BLOCKS: dict[bytes, np.ndarray] = {}


def _pair_blocks_cached(T_cam_board: np.ndarray, ij: np.ndarray) -> np.ndarray:
    """`_pair_blocks`, kept for the measurements at hand (the variance components rebuild the
    whitening of the same poses at every iteration). Read-only."""
    key = T_cam_board.tobytes() + ij.tobytes()
    if key not in _PAIR_BLOCKS:
        if len(_PAIR_BLOCKS) > 8:
            _PAIR_BLOCKS.clear()
        A = _pair_blocks(T_cam_board, ij)
        A.flags.writeable = False
        _PAIR_BLOCKS[key] = A
    return _PAIR_BLOCKS[key]


@lru_cache(maxsize=8)
def _band_layout(p: int) -> tuple[np.ndarray, ...]:
    """Flat indices that place the 6x6 blocks of a consecutive-pair covariance (p pairs) in
    LAPACK's lower band storage, and that turn a lower band factor into its transpose's upper
    band storage.

    Returns ``(dst_diag, src_diag, dst_off, src_off, lower_to_upper)``: ``band.flat[dst] =
    blocks.flat[src]`` for the diagonal blocks (p, 6, 6, lower triangle) and the blocks below
    them (p - 1, 6, 6); ``upper.flat = lower.flat[lower_to_upper]``.
    """
    width = 6 * p
    r, k = np.tril_indices(6)                                 # within diagonal blocks
    dst_diag = ((r - k)[None, :] * width + 6 * np.arange(p)[:, None] + k).ravel()
    src_diag = (36 * np.arange(p)[:, None] + 6 * r + k).ravel()
    r, k = (a.ravel() for a in np.indices((6, 6)))            # below: next block row
    dst_off = ((6 + r - k)[None, :] * width + 6 * np.arange(p - 1)[:, None] + k).ravel()
    src_off = (36 * np.arange(p - 1)[:, None] + 6 * r + k).ravel()
    # upper[BAND - d, c] = lower[d, c - d] (the entry (c - d, c) of L^T); zero padding
    # (lower's last entries of each row are zero) where c < d
    d, c = np.indices((_BAND + 1, width))
    src = np.where(c >= d, d * width + c - d, d * width + width - 1)
    lower_to_upper = np.empty_like(src)
    lower_to_upper[_BAND - d, c] = src
    return dst_diag, src_diag, dst_off, src_off, lower_to_upper.ravel()


def _banded_triangular_solve(band: np.ndarray, M: np.ndarray, lower: bool) -> np.ndarray:
    """``T^-1 M`` for a triangular band matrix ``T`` in LAPACK band storage, lower
    (`scipy.linalg.cholesky_banded`'s, diagonal in row 0) or upper (diagonal in the last
    row); M of shape (m,) or (m, k).

    LAPACK's triangular band solve: a third of the time of `scipy.linalg.solve_banded`, which
    factorises the (already triangular) matrix again on every call.
    """
    from scipy.linalg.lapack import dtbtrs  # here: scipy.linalg costs 0.15 s to import

    X, info = dtbtrs(band, M.reshape(M.shape[0], -1), uplo="L" if lower else "U")
    if info != 0:
        raise np.linalg.LinAlgError(f"banded triangular solve failed (info {info})")
    return X.reshape(M.shape)


def _blocks_apply(B: np.ndarray, M: np.ndarray) -> np.ndarray:
    """Block-diagonal (p, 6, 6) times M (6p,) or (6p, k)."""
    k = M.reshape(B.shape[0], 6, -1)
    return (B @ k).reshape(M.shape)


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
    _cache: dict = field(default_factory=dict, repr=False, compare=False)

    @classmethod
    def build(cls, view_cov: np.ndarray, T_cam_board: np.ndarray, ij: np.ndarray | None,
              pairing: str = "consecutive") -> Whitening:
        """Factorise ``C_e`` once. ``view_cov`` in noise coordinates (`error_noise_covariance`)."""
        C = np.asarray(view_cov, dtype=float)
        if ij is None:
            L = np.linalg.cholesky(C)
            return cls("absolute", C, T_cam_board, None, (np.linalg.inv(L), np.linalg.inv(C)))
        A = _pair_blocks_cached(T_cam_board, ij)
        i, j = ij[:, 0], ij[:, 1]
        # own blocks: A_j = I on pose j, A_i on pose i
        diag = C[j] + A @ C[i] @ np.swapaxes(A, 1, 2)
        if pairing == "consecutive":
            p = len(ij)
            # pair p+1's pose i is pair p's pose j: Cov(e_{p+1}, e_p) = A_{p+1} C_{p+1} I
            off = A[1:] @ C[i[1:]]                                    # (p-1, 6, 6)
            # lower band storage: ab[i - j, j] = C_e[i, j]
            dst_diag, src_diag, dst_off, src_off, lower_to_upper = _band_layout(p)
            band = np.zeros((_BAND + 1) * 6 * p)
            band[dst_diag] = diag.reshape(-1)[src_diag]
            band[dst_off] = off.reshape(-1)[src_off]
            from scipy.linalg.lapack import dpbtrf

            Lb, info = dpbtrf(band.reshape(_BAND + 1, 6 * p), lower=1)
            if info != 0:
                raise np.linalg.LinAlgError(f"pair covariance not positive definite (info {info})")
            # L^T in upper band storage: LAPACK's transposed band solve is slower than this
            Ub = Lb.reshape(-1)[lower_to_upper].reshape(Lb.shape)
            return cls("consecutive", C, T_cam_board, ij, (Lb, Ub), {"pair_blocks": A})
        # star: C_e = B + G C_0 G^T with B = blockdiag(C_j), G_p = A_p (all on the reference)
        ref = int(i[0])
        LB = np.linalg.cholesky(C[j])
        LBinv = np.linalg.inv(LB)
        L0 = np.linalg.cholesky(C[ref])
        V = np.einsum("pij,pjk,kl->pil", LBinv, A, L0).reshape(-1, 6)
        Uv, s, _ = np.linalg.svd(V, full_matrices=False)
        return cls("star", C, T_cam_board, ij, (LBinv, Uv, s), {"pair_blocks": A})

    @classmethod
    def layout(cls, view_cov: np.ndarray, T_cam_board: np.ndarray, ij: np.ndarray | None,
               pairing: str = "consecutive") -> Whitening:
        """The structure of `build` without factorising ``C_e``: for `noise_preimage`,
        `information_factors` and `view_information` only."""
        structure = "absolute" if ij is None else pairing
        return cls(structure, np.asarray(view_cov, dtype=float), T_cam_board, ij)

    # ------------------------------------------------------------------------- operators
    def apply(self, M: np.ndarray) -> np.ndarray:
        """``W M`` for M of shape (m,) or (m, k)."""
        if self.structure == "absolute":
            return _blocks_apply(self._factors[0], M)
        if self.structure == "consecutive":
            return _banded_triangular_solve(self._factors[0], M, True)
        LBinv, Uv, s = self._factors
        Y = _blocks_apply(LBinv, M)
        f = (1.0 / np.sqrt(1.0 + s**2) - 1.0).reshape((-1,) + (1,) * (Y.ndim - 1))
        return Y + Uv @ (f * (Uv.T @ Y))

    def _pair_blocks(self) -> np.ndarray:
        """``A_i`` of every pair, computed once per whitening."""
        if "pair_blocks" not in self._cache:
            self._cache["pair_blocks"] = _pair_blocks(self.T_cam_board, self.ij)
        return self._cache["pair_blocks"]

    def solve(self, M: np.ndarray) -> np.ndarray:
        """``C_e^-1 M`` for M of shape (m,) or (m, k)."""
        if self.structure == "absolute":
            return _blocks_apply(self._factors[1], M)
        if self.structure == "consecutive":       # L^-T L^-1 M
            Lb, Ub = self._factors
            return _banded_triangular_solve(Ub, _banded_triangular_solve(Lb, M, True), False)
        LBinv, Uv, s = self._factors
        Y = _blocks_apply(LBinv, M)
        g = (s**2 / (1.0 + s**2)).reshape((-1,) + (1,) * (Y.ndim - 1))
        Y = Y - Uv @ (g * (Uv.T @ Y))
        return _blocks_apply(np.swapaxes(LBinv, 1, 2), Y)

    def solve_whitened(self, Mw: np.ndarray) -> np.ndarray:
        """``C_e^-1 M`` from ``W M`` (m,) or (m, k): ``W^T (W M)``, half of `solve`."""
        if self.structure == "absolute":
            return _blocks_apply(np.swapaxes(self._factors[0], 1, 2), Mw)
        if self.structure == "consecutive":
            return _banded_triangular_solve(self._factors[1], Mw, False)
        LBinv, Uv, s = self._factors    # W^T = LB^-T (I + U f U^T), W's factor symmetric
        f = (1.0 / np.sqrt(1.0 + s**2) - 1.0).reshape((-1,) + (1,) * (Mw.ndim - 1))
        return _blocks_apply(np.swapaxes(LBinv, 1, 2), Mw + Uv @ (f * (Uv.T @ Mw)))

    def apply_Dt(self, M: np.ndarray) -> np.ndarray:
        """``D^T M`` for M (m,) or (m, k): shape (n_views, 6) or (n_views, 6, k)."""
        n = self.view_cov.shape[0]
        Mb = M.reshape(-1, 6, *M.shape[1:])
        if self.ij is None:
            return Mb.copy()
        A = self._pair_blocks()
        out = np.zeros((n,) + Mb.shape[1:])
        i, j = self.ij[:, 0], self.ij[:, 1]
        # A = -blockdiag(I, Q^T): A^T M by halves, without a general einsum
        AtM = np.concatenate([-Mb[:, :3], np.swapaxes(A[:, 3:, 3:], 1, 2) @ Mb[:, 3:]
                              if Mb.ndim == 3 else
                              (np.swapaxes(A[:, 3:, 3:], 1, 2) @ Mb[:, 3:, None])[..., 0]],
                             axis=1)
        if self.structure == "consecutive":            # pair p is (p, p+1): slices
            out[1:] = Mb
            out[:-1] += AtM
            return out
        out[j] += Mb                                   # every pose is some pair's j once
        if np.unique(i).size == i.size:                # consecutive: fancy += is exact
            out[i] += AtM
        else:                                          # star: all on the reference
            np.add.at(out, i, AtM)
        return out

    def noise_preimage(self, M: np.ndarray) -> np.ndarray:
        """A ``K`` with ``D K = M`` for M (m,) or (m, k): shape (n_views, 6) or (n_views, 6, k).

        Absolute: ``K = M``. Pairs: pose ``i`` of the first pair (the reference of a star) gets
        0 and each pair's pose ``j`` what its row leaves: consecutive, ``K_j^pos`` the sum of
        the position rows so far and ``R_j K_j^rot`` the sum of the camera-frame rotation rows
        ``R_j M^rot`` (``K_j^rot = M^rot + Q^T K_i^rot``, ``Q^T = R_j^T R_i``).
        """
        Mb = M.reshape(-1, 6, *M.shape[1:])
        if self.ij is None:
            return Mb.copy()
        n = self.view_cov.shape[0]
        K = np.zeros((n,) + Mb.shape[1:])
        R = self.T_cam_board[:, :3, :3]
        j = self.ij[:, 1]
        if self.structure == "star":             # K_ref = 0: each pose j is its own row
            K[j] = Mb
            return K
        Rj = R[1:]
        rot = Rj @ Mb[:, 3:] if Mb.ndim == 3 else (Rj @ Mb[:, 3:, None])[..., 0]
        K[1:, :3] = np.cumsum(Mb[:, :3], axis=0)
        y = np.cumsum(rot, axis=0)                # R_j K_j^rot
        K[1:, 3:] = (np.swapaxes(Rj, 1, 2) @ y if Mb.ndim == 3
                     else (np.swapaxes(Rj, 1, 2) @ y[..., None])[..., 0])
        return K

    def _view_inverse(self) -> np.ndarray:
        """``C_i^-1`` of every view, (n, 6, 6), computed once per whitening."""
        if "view_inverse" not in self._cache:
            self._cache["view_inverse"] = (self._factors[1] if self.structure == "absolute"
                                           and self._factors else np.linalg.inv(self.view_cov))
        return self._cache["view_inverse"]

    def _null_space_terms(self) -> tuple[np.ndarray, np.ndarray]:
        """``C^-1 N`` (n, 6, 6) and ``N^T C^-1 N`` (6, 6) of the pairs' null space
        ``N_i = blockdiag(I_3, R_i^T)`` (module docstring)."""
        if "null_space" in self._cache:
            return self._cache["null_space"]
        Cinv = self._view_inverse()
        # C^-1 N by halves: the first three columns are C^-1's, the last C^-1's times R^T
        R_t = np.swapaxes(self.T_cam_board[:, :3, :3], 1, 2)
        CN = np.concatenate([Cinv[:, :, :3], Cinv[:, :, 3:] @ R_t], axis=2)
        N_top = np.concatenate([CN[:, :3].sum(axis=0),
                                np.einsum("nji,njk->ik", R_t, CN[:, 3:])], axis=0)
        self._cache["null_space"] = CN, N_top
        return CN, N_top

    def information_factors(self) -> tuple[np.ndarray, np.ndarray | None]:
        """``B`` (n, 6, 6) and ``L_N`` (n, 6, 6) or None with ``D^T C_e^-1 D = B - L_N L_N^T``.

        ``B = blockdiag(C_i^-1)``; ``L_N = C^-1 N (N^T C^-1 N)^-1/2`` for pairs (module docstring).
        """
        Cinv = self._view_inverse()
        if self.ij is None:
            return Cinv, None
        CN, S = self._null_space_terms()
        return Cinv, CN @ np.linalg.inv(np.linalg.cholesky(S)).T

    def view_information(self) -> np.ndarray:
        """Diagonal blocks of ``D^T C_e^-1 D``, shape (n_views, 6, 6)."""
        Cinv = self._view_inverse()
        if self.ij is None:
            return Cinv
        CN, S = self._null_space_terms()
        return Cinv - CN @ np.linalg.inv(S) @ np.swapaxes(CN, 1, 2)


def joint_noise_covariance(T_cam_board: np.ndarray, dp_joint: np.ndarray,
                           dphi_joint: np.ndarray) -> np.ndarray:
    """``A_i A_i^T``: the noise of one rad^2 of independent noise on every joint angle.

    Parameters
    ----------
    T_cam_board : array, shape (n, 4, 4)
        Measured board poses (the body frame of the rotation noise).
    dp_joint, dphi_joint : array, shape (n, 7, 3)
        Board twist per joint angle (camera frame): m/rad and rad/rad.

    Returns
    -------
    cov : array, shape (n, 6, 6)
        Noise coordinates ``[n_p (m), n_r (body frame, rad)]``, per rad^2 of joint variance.
    """
    R = T_cam_board[:, :3, :3]
    A = np.concatenate([np.swapaxes(dp_joint, 1, 2),
                        np.swapaxes(R, 1, 2) @ np.swapaxes(dphi_joint, 1, 2)], axis=1)
    return A @ np.swapaxes(A, 1, 2)


@dataclass(frozen=True)
class VarianceComponents:
    """Result of `estimate_components`.

    Attributes
    ----------
    theta : array, shape (k,)
        The component variances (``a``, unit 1, and ``b``, rad^2, for measurement and joints).
    whitening : Whitening
        Of ``sum_k theta_k S_k``.
    iterations : int
    linear_fit : tuple or None
        ``(delta, predicted, cost, condition_bound)`` of the result's weights, when they are
        an iteration's: the weighted least-squares step ``(J^T C_e^-1 J)^-1 J^T C_e^-1 e``,
        its decrease of the cost ``|Lc^-1 J^T C_e^-1 e|^2``, the cost ``e^T C_e^-1 e`` and
        ``||Lc||_F ||Lc^-1||_F`` (``Lc Lc^T = J^T C_e^-1 J``; bounds kappa of ``W J``).
    """

    theta: np.ndarray
    whitening: Whitening
    iterations: int
    linear_fit: tuple | None = None


#: Smallest scale of the measured covariance (the camera is never believed 100x better).
MEASUREMENT_SCALE_FLOOR = 1e-4


def estimate_components(J: np.ndarray, e: np.ndarray, components: np.ndarray,
                        build, theta0: np.ndarray, max_iterations: int = 8,
                        rtol: float = 1e-2, layout: Whitening | None = None
                        ) -> VarianceComponents:
    """Iterated MINQUE (REML) of ``C_i = sum_k theta_k S_k,i`` on the linearised model.

    Parameters
    ----------
    J : array, shape (m, r)
        Jacobian of the identified parameters at the fit (full column rank).
    e : array, shape (m,)
        Errors at the fit (the linear model ``e - J dx`` is refitted with each weight).
    components : array, shape (k, n_views, 6, 6)
        ``S_k,i`` in noise coordinates; the first is the measured covariance.
    build : callable
        ``build(view_cov) -> Whitening`` of per-view covariances (n_views, 6, 6).
    theta0 : array, shape (k,)
        Start (any positive values: each step is unbiased whatever the weights).
    max_iterations : int
    layout : Whitening, optional
        `Whitening.layout` of the views (default: from ``build`` at ``theta0``); only the
        result's weights are factorised.
    rtol : float
        Stop when an update changes no component by more than this fraction of the larger
        one's share (of the mean trace); the weights then are those of the last step, and
        ``theta`` what they were built from (weights within 1% change an estimate by far
        less than its sigma).

    Returns
    -------
    VarianceComponents
    """
    from scipy.linalg.lapack import dtrtri

    S = np.asarray(components, dtype=float)
    theta = np.asarray(theta0, dtype=float).copy()
    # a component's size: the mean trace of its share, to compare changes across units
    size = np.einsum("knii->k", S) / S.shape[1]
    r = J.shape[1]
    if layout is None:
        layout = build(np.tensordot(theta, S, 1))
    # [J | e] = D K: then D^T C_e^-1 [J | e] = (B - L_N L_N^T) K, O(n) per weight (no solve)
    K = layout.noise_preimage(np.column_stack([J, e]))                # (n, 6, r + 1)
    Kf = K.reshape(-1, r + 1)
    for it in range(1, max_iterations + 1):
        # the weights' view blocks; factorised only for the result
        W = Whitening(layout.structure, np.tensordot(theta, S, 1), layout.T_cam_board,
                      layout.ij)
        B, LN = W.information_factors()
        DCJe = B @ K                                                  # D^T C_e^-1 [J | e]
        if LN is not None:
            LNf = LN.reshape(-1, LN.shape[2])
            DCJe -= (LNf @ (LNf.T @ Kf)).reshape(DCJe.shape)
        G, u_e = DCJe[..., :r], DCJe[..., r]                          # (n, 6, r), (n, 6)
        info = Kf[:, :r].T @ G.reshape(-1, r)                         # J^T C_e^-1 J
        Lc_inv, _ = dtrtri(np.linalg.cholesky(0.5 * (info + info.T)), lower=1)
        z = Lc_inv @ (G.reshape(-1, r).T @ Kf[:, r])
        delta = Lc_inv.T @ z
        u = u_e - G @ delta                                           # D^T C_e^-1 (e - J delta)
        L = (G.reshape(-1, r) @ Lc_inv.T).reshape(G.shape)            # G Lc^-T: (n, 6, r)
        if LN is not None:
            L = np.concatenate([LN, L], axis=2)
        k, n, q = S.shape[0], S.shape[1], L.shape[2]
        # every trace as one product of flattened arrays (no Python loop over views)
        BS = B[None] @ S                                              # (k, n, 6, 6)
        SL = S @ L[None]                                              # (k, n, 6, q)
        BSL = B[None] @ SL
        Tk = L.reshape(1, n * 6, q).swapaxes(1, 2) @ SL.reshape(k, n * 6, q)  # L^T S_k L
        F = (BS.reshape(k, -1) @ BS.swapaxes(2, 3).reshape(k, -1).T
             - 2.0 * SL.reshape(k, -1) @ BSL.reshape(k, -1).T
             + Tk.reshape(k, -1) @ Tk.swapaxes(1, 2).reshape(k, -1).T)
        rhs = np.sum((S @ u[None, :, :, None])[..., 0] * u[None], axis=(1, 2))
        new = _nonnegative_solve(F, rhs)
        new[0] = max(new[0], MEASUREMENT_SCALE_FLOOR)
        share = new * size
        done = np.max(np.abs(new - theta) * size) <= rtol * share.max()
        if done:
            # converged: keep the weights just used (the update is within rtol of them)
            result = build(W.view_cov)
            result._cache.update(W._cache)   # its view blocks and null-space terms
            bound = float(np.sqrt(np.trace(info)) * np.linalg.norm(Lc_inv))
            return VarianceComponents(theta, result, it,
                                      (delta, float(z @ z), float(Kf[:, r] @ u_e.ravel()),
                                       bound))
        theta = new
    return VarianceComponents(theta, build(np.tensordot(theta, S, 1)), max_iterations)


def _nonnegative_solve(F: np.ndarray, rhs: np.ndarray) -> np.ndarray:
    """``F theta = rhs`` with ``theta >= 0``: a negative component is set to zero and the rest
    solved again (the variance of a noise that is not there is 0, not below)."""
    active = np.ones(rhs.size, dtype=bool)
    theta = np.zeros(rhs.size)
    for _ in range(rhs.size):
        try:
            theta[active] = np.linalg.solve(F if active.all() else F[np.ix_(active, active)],
                                            rhs[active])
        except np.linalg.LinAlgError:
            theta[active] = rhs[active] / np.maximum(np.diag(F)[active], 1e-300)
        if (theta >= 0).all():
            return theta
        active &= theta > 0
        theta[~active] = 0.0
    return np.maximum(theta, 0.0)


__all__ = ["Whitening", "VarianceComponents", "error_noise_covariance",
           "isotropic_noise_covariance", "joint_noise_covariance", "estimate_components",
           "MEASUREMENT_SCALE_FLOOR"]
