"""Board pose from any subset of its corners: PnP, a robust refit, and the pose's covariance.

With corners ``u_k`` (px) of object points ``X_k`` (corner ids carried, so any subset works),
``solvePnP`` (IPPE, planar) gives a start and ``solvePnPRefineLM`` minimises
``sum_k |pi(K, d; R(r) X_k + t) - u_k|^2`` over ``(r, t)``. Through a fisheye (`equidistant`
lens, `rmc.camera`) OpenCV has neither: IPPE runs on the corners' ideal normalised points and
the same Levenberg-Marquardt on ``cv2.fisheye.projectPoints`` (its Jacobian) refines in pixels.

Robust refit: with ``e_k = |pi(...) - u_k|`` of the fit, a corner is *used* when
``e_k <= max(0.25 px, 6 * 1.4826 * median_used(e))``; the fit is redone on the used corners
(re-admitting any that now fit) until the used set no longer changes (at most 10 rounds), so
no used corner is off the final pose by more than that bound. More left out than
``max_outlier_share`` of the corners: the fit keeps every corner (its large RMS then rejects
the view, or the caller reports hidden corners).

Covariance: with the Jacobian ``J`` (2k x 6) of the used corners' projections with respect to
``[t, r]`` (m, rotation vector in rad: the order of measurements.csv) at the solution, and the
corner noise estimated from the view's own residual,
``s^2 = max(sigma_floor^2, sum_k e_k^2 / (2k - 6))`` (px^2, per image coordinate),
``cov([t, r]) = s^2 (J^T J)^-1`` (m^2, m rad, rad^2), the Gauss-Newton (Cramer-Rao) covariance
of independent isotropic corner noise. At 2 m a board of 30 cm is seen under about 9 degrees,
so its depth (along the ray) is several times less certain than its lateral position.

Correlated corner errors: where a corner's error depends on its sub-pixel phase (a render that
samples each pixel at its centre, a sensor without an anti-aliasing filter) or on blur that
varies across a tilted board, neighbouring corners err alike, and such a pattern is absorbed
by the pose (a board scaled by 1e-4 is 0.2 mm in depth at 1.6 m) where the residual cannot
see it. The corner errors are modelled as ``e ~ N(0, Sigma)``, ``Sigma = a I + b (C (x) I_2)``
(white noise ``a`` per coordinate, a correlated share ``b`` between corners ``d_ij`` squares
apart on the board, ``C_ij = exp(-d_ij^2 / (2 l^2))``, ``l`` = `CORRELATION_SQUARES`: the
correlation of the true corner errors of the benchmark's and the rendered views whose pose
was beyond 3 sigma fits ``0.38 exp(-d^2/2)`` best, 0.24 / 0.12 / 0.05 at 1 / sqrt 2 / 2
squares). With the residual ``r = M e``, ``M = I - J (J^T J)^-1 J^T``, and ``N`` the pairs of
coordinates of neighbouring corners (at most `NEIGHBOUR_SQUARES` apart),
``E[r^T r] = a tr(M) + b tr(M K M)`` and ``E[r^T N r] = a tr(N M) + b tr(N M K M)``
(``K = C (x) I_2``): two equations for ``a, b`` from the view's own residual (moments). ``b``
is kept where it exceeds `SHARED_MIN_SIGMAS` standard deviations of its estimate under white
noise, else it is 0 and ``a = r^T r / (2k - 6)`` as for white noise alone (a ``b`` of noise
alone would inflate half the views, and pushed a ChArUco view at 0.595 mm over the limit
below). The covariance is
``A (max(sigma_floor^2, a) I + b K) A^T``, ``A = (J^T J)^-1 J^T``: the floor stays on the
white part, the correlated part is what the residual's neighbours share.
"""

from __future__ import annotations

import logging
from dataclasses import dataclass

import cv2
import numpy as np

from ..camera import CameraIntrinsics, normalised_points, project
from ..geometry import so3_exp, transform
from ..targets import Target
from .rejections import RejectReason, ViewRejected

log = logging.getLogger(__name__)

_LM_CRITERIA = (cv2.TERM_CRITERIA_EPS + cv2.TERM_CRITERIA_MAX_ITER, 50, 1e-12)
# a corner this far off its fit may be an outlier ... (the corners are good to ~0.02 px on
# sharp views: a 0.43 px corner of a clear view moved its pose by 0.5 mm with 0.5 px here)
_OUTLIER_MIN_PX = 0.25
_OUTLIER_MADS = 6.0          # ... if it is also this many robust sigmas off
_MAX_OUTLIER_SHARE = 0.1     # more outliers than this: the view keeps its (large) RMS
_MAX_ROUNDS = 10
SIGMA_FLOOR_PX = 0.02        # corner noise is never taken as smaller than this
# a view whose position is less certain than this along its worst direction (its corners few,
# or bunched in a strip of the board, far away) is rejected as "pose too uncertain": on
# issue 11's ChArUco views such poses were up to 0.9 mm off, within their own 0.7 mm sigma
MAX_POSITION_SIGMA_M = 6e-4
# correlated corner errors (module docstring): correlation length and neighbourhood, squares
CORRELATION_SQUARES = 1.0
NEIGHBOUR_SQUARES = 1.5
SHARED_MIN_SIGMAS = 1.0  # a shared share b within this many of its white-noise spread: none


def _dist_or_none(camera: CameraIntrinsics) -> np.ndarray | None:
    return camera.dist if camera.dist.size else None


def _skew_free_K(camera: CameraIntrinsics) -> np.ndarray:
    """``K`` without its skew ``K[0, 1]``, which OpenCV's plumb_bob PnP and projectPoints
    ignore."""
    K = camera.K.copy()
    K[0, 1] = 0.0
    return K


def _skew_free(camera: CameraIntrinsics, uv: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """``(K without its skew, the pixels that camera sees)`` for OpenCV's plumb_bob PnP:
    ``u' = u - s (v - cy) / fy`` is exactly ``fx x_d + cx`` (the fit's noise weighting changes
    by ``O(s / fy)``)."""
    if camera.K[0, 1] == 0.0:
        return camera.K, uv
    K = _skew_free_K(camera)
    uv = np.array(uv, dtype=np.float64).reshape(-1, 2)
    uv[:, 0] -= camera.K[0, 1] * (uv[:, 1] - K[1, 2]) / K[1, 1]
    return K, uv


def _initial_pose(X: np.ndarray, uv: np.ndarray, camera: CameraIntrinsics
                  ) -> tuple[bool, np.ndarray, np.ndarray]:
    """``solvePnP`` (IPPE); through a fisheye on the corners' ideal normalised points (OpenCV's
    PnP knows only the plumb_bob lens)."""
    if camera.equidistant:
        xy = normalised_points(camera, uv)
        return cv2.solvePnP(X, xy, np.eye(3), None, flags=cv2.SOLVEPNP_IPPE)
    K, uv = _skew_free(camera, uv)
    return cv2.solvePnP(X, uv, K, _dist_or_none(camera), flags=cv2.SOLVEPNP_IPPE)


def _refine(X: np.ndarray, uv: np.ndarray, camera: CameraIntrinsics, rvec: np.ndarray,
            tvec: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """The pose minimising the corners' squared pixel errors, from ``(rvec, tvec)``:
    ``solvePnPRefineLM``, or for a fisheye the same Levenberg-Marquardt on
    ``cv2.fisheye.projectPoints`` and its Jacobian (pixels, not normalised points: the
    corners' noise is in pixels)."""
    if not camera.equidistant:
        K, uv = _skew_free(camera, uv)
        return cv2.solvePnPRefineLM(X, uv, K, _dist_or_none(camera), rvec, tvec,
                                    criteria=_LM_CRITERIA)
    p = np.r_[np.ravel(rvec), np.ravel(tvec)].astype(np.float64)
    target = np.asarray(uv, dtype=np.float64).reshape(-1)

    def errors(p):
        uvp, J = _fisheye_projection(X, p[:3], p[3:], camera)
        return uvp.reshape(-1) - target, J[:, 8:14]        # om, T

    e, J = errors(p)
    cost, lam = float(e @ e), 1e-3
    for _ in range(_LM_CRITERIA[1]):
        A, g = J.T @ J, J.T @ e
        try:
            step = -np.linalg.solve(A + lam * np.diag(np.diag(A)), g)
        except np.linalg.LinAlgError:   # corners that fix no pose: the caller's checks judge
            break
        e_new, J_new = errors(p + step)
        cost_new = float(e_new @ e_new)
        if cost_new <= cost:
            p, e, J, done = p + step, e_new, J_new, cost - cost_new <= 1e-14 * cost
            cost, lam = cost_new, max(lam / 10.0, 1e-12)
            if done or np.abs(step).max() < _LM_CRITERIA[2]:
                break
        else:
            lam *= 10.0
            if lam > 1e12:
                break
    return p[:3].reshape(3, 1), p[3:].reshape(3, 1)


def _fisheye_projection(X: np.ndarray, rvec: np.ndarray, tvec: np.ndarray,
                        camera: CameraIntrinsics) -> tuple[np.ndarray, np.ndarray]:
    """``cv2.fisheye.projectPoints``: pixels (k, 2) and the Jacobian (2k, 15) with columns f
    (2), c (2), k1..k4, rotation vector (3), translation (3), skew."""
    uvp, J = cv2.fisheye.projectPoints(
        np.asarray(X, dtype=np.float64).reshape(-1, 1, 3), np.asarray(rvec, np.float64).ravel(),
        np.asarray(tvec, np.float64).ravel(), camera.K, camera.dist,
        alpha=float(camera.K[0, 1] / camera.K[0, 0]))
    return uvp.reshape(-1, 2), J


@dataclass(frozen=True)
class PoseFit:
    """A board pose fitted to corners.

    Attributes
    ----------
    T_cam_board : array, shape (4, 4)
        ``X_cam = R X_board + t``, m.
    reproj_rms_px : float
        ``sqrt(mean_k e_k^2)`` over the used corners, px.
    covariance : array, shape (6, 6)
        Of ``[tx, ty, tz, rx, ry, rz]`` (m, rotation vector rad), m^2, m rad, rad^2.
    sigma_px : float
        The white corner noise ``s`` behind ``covariance`` (per image coordinate, floored),
        px.
    corner_ids : array of int, shape (k,)
        The corners given.
    used : array of bool, shape (k,)
        Which of them the final fit used.
    residual_px : array, shape (k,)
        ``e_k`` of every given corner against the final pose, px.
    robust_ok : bool
        False when more than ``max_outlier_share`` of the corners were off the fit (then
        ``used`` is all True).
    correlated_sigma_px : float
        ``sqrt(b)``: the corner noise shared by neighbouring corners (module docstring), px.
    """

    T_cam_board: np.ndarray
    reproj_rms_px: float
    covariance: np.ndarray
    sigma_px: float
    corner_ids: np.ndarray
    used: np.ndarray
    residual_px: np.ndarray
    robust_ok: bool
    correlated_sigma_px: float = 0.0

    @property
    def n_left_out(self) -> int:
        return int((~self.used).sum())

    @property
    def position_sigma_max_m(self) -> float:
        """The position's standard deviation along its least certain direction (the square root
        of the largest eigenvalue of ``covariance[:3, :3]``; at 2 m nearly the depth), m."""
        return float(np.sqrt(max(np.linalg.eigvalsh(self.covariance[:3, :3])[-1], 0.0)))


def _as_subset(corners_px: np.ndarray, board: Target,
               corner_ids: np.ndarray | None) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(ids (k,), X (k, 3), uv (k, 2)) of the corners given: by ``corner_ids``, or, without
    them, the finite rows of a (n_corners, 2) array in object-point order."""
    uv = np.asarray(corners_px, dtype=np.float64).reshape(-1, 2)
    X_all = board.object_points()
    if corner_ids is None:
        if uv.shape[0] != X_all.shape[0]:
            raise ValueError(f"{uv.shape[0]} corners for a board of {X_all.shape[0]}")
        ids = np.flatnonzero(np.isfinite(uv).all(axis=1))
    else:
        ids = np.asarray(corner_ids, dtype=np.int64).reshape(-1)
        if ids.shape[0] != uv.shape[0]:
            raise ValueError(f"{ids.shape[0]} corner ids for {uv.shape[0]} corners")
        if ids.size and (ids.min() < 0 or ids.max() >= X_all.shape[0]):
            raise ValueError(f"corner ids must lie in 0..{X_all.shape[0] - 1}")
        ids = ids[np.isfinite(uv).all(axis=1)]
        uv = uv[np.isfinite(uv).all(axis=1)]
        return ids, X_all[ids], uv
    return ids, X_all[ids], uv[ids]


def _pose_jacobian(X: np.ndarray, rvec: np.ndarray, tvec: np.ndarray,
                   camera: CameraIntrinsics) -> np.ndarray:
    """d(u, v)/d[t, r], shape (2k, 6) (rows u_1, v_1, u_2, ...)."""
    if camera.equidistant:
        J = _fisheye_projection(X, rvec, tvec, camera)[1]
        return np.concatenate([J[:, 11:14], J[:, 8:11]], axis=1)
    K = _skew_free_K(camera)
    _, J = cv2.projectPoints(X, rvec, tvec, K, _dist_or_none(camera))
    J = np.concatenate([J[:, 3:6], J[:, 0:3]], axis=1)
    J[0::2] += camera.K[0, 1] / K[1, 1] * J[1::2]    # u = u' + s (v - cy) / fy
    return J


def white_noise_covariance(T_cam_board: np.ndarray, object_points: np.ndarray,
                           camera: CameraIntrinsics, sigma_px: float) -> np.ndarray:
    """The covariance `fit_pose` states for views whose corners err by white noise alone:
    ``sigma^2 (J^T J)^-1`` of ``[t, r]`` (no floor, no shared part), for image-free
    simulations of measured views.

    Parameters
    ----------
    T_cam_board : array, shape (n, 4, 4)
        The views' board poses, m.
    object_points : array, shape (k, 3)
        The corners seen, board frame, m.
    camera : CameraIntrinsics
    sigma_px : float
        Corner noise per image coordinate, px.

    Returns
    -------
    cov : array, shape (n, 6, 6)
        m^2, m rad, rad^2.
    """
    T = np.asarray(T_cam_board, dtype=np.float64).reshape(-1, 4, 4)
    X = np.asarray(object_points, dtype=np.float64)
    cov = np.empty((len(T), 6, 6))
    for k, Tk in enumerate(T):
        J = _pose_jacobian(X, cv2.Rodrigues(Tk[:3, :3])[0], Tk[:3, 3].copy(), camera)
        cov[k] = sigma_px ** 2 * np.linalg.inv(J.T @ J)
    return cov


def corner_noise(residual_px: np.ndarray, J: np.ndarray, board_xy_sq: np.ndarray
                 ) -> tuple[float, float, np.ndarray]:
    """White and correlated corner noise from a fit's residual (module docstring).

    With ``Q`` (2k, 6) an orthonormal basis of ``J``'s columns, ``M = I - Q Q^T``, and ``K``,
    ``N`` Kronecker products of (k, k) matrices with ``I_2``, every trace is one of small
    matrices: ``tr(M K M) = tr(K) - tr(Q^T K Q)``, ``tr(N M) = -tr(Q^T N Q)``,
    ``tr(N M K M) = tr(N K) - 2 tr(Q^T K N Q) + tr(Q^T N Q Q^T K Q)``.

    Parameters
    ----------
    residual_px : array, shape (2k,)
        ``pi(...) - u`` of the used corners (rows u_1, v_1, u_2, ...), px.
    J : array, shape (2k, 6)
        d(u, v)/d[t, r] at the solution (the same rows).
    board_xy_sq : array, shape (k, 2)
        The corners' board coordinates in squares.

    Returns
    -------
    a : float
        White noise variance per coordinate, px^2 (unfloored).
    b : float
        Variance shared by corners with correlation ``exp(-d^2 / (2 l^2))``, px^2 (>= 0).
    C : array, shape (k, k)
        That correlation between the corners (``K = C (x) I_2``).
    """
    r = np.asarray(residual_px, dtype=np.float64).reshape(-1, 2)
    k = len(r)
    D2 = np.sum((board_xy_sq[:, None, :] - board_xy_sq[None, :, :]) ** 2, axis=-1)
    C = np.exp(-0.5 * D2 / CORRELATION_SQUARES ** 2)
    Nc = ((D2 > 0) & (D2 <= NEIGHBOUR_SQUARES ** 2)).astype(np.float64)
    white_only = float(np.sum(r * r)) / max(2 * k - 6, 1), 0.0
    if k < 4 or not Nc.any():
        return white_only[0], white_only[1], C
    Q = np.linalg.qr(J)[0].reshape(k, 2 * 6)       # (k, 2 x 6): rows of corners
    KQ = (C @ Q).reshape(2 * k, 6)                   # K Q
    NQ = (Nc @ Q).reshape(2 * k, 6)                  # N Q
    KNQ = (C @ NQ.reshape(k, 12)).reshape(2 * k, 6)
    Qf = Q.reshape(2 * k, 6)
    QKQ, QNQ = Qf.T @ KQ, Qf.T @ NQ
    G = np.array([[2 * k - 6.0, 2.0 * np.trace(C) - np.trace(QKQ)],
                  [-np.trace(QNQ), 2.0 * np.sum(Nc * C) - 2.0 * np.trace(Qf.T @ KNQ)
                   + np.sum(QNQ * QKQ.T)]])
    q = np.array([np.sum(r * r), np.sum(r * (Nc @ r))])
    if abs(np.linalg.det(G)) <= 1e-12 * np.abs(G).max() ** 2:
        return white_only[0], white_only[1], C
    a, b = np.linalg.solve(G, q)
    # the spread of b's estimate when the noise is white (a0 = the white estimate): var q0 =
    # 2 a0^2 tr M, var q1 = 2 a0^2 tr NMNM, cov = 2 a0^2 tr NM; b is kept when it exceeds it
    tr_NMNM = 2.0 * np.sum(Nc) - 2.0 * np.sum(NQ * NQ) + np.sum(QNQ * QNQ.T)
    var_b = 2.0 * white_only[0] ** 2 * max(G[0, 0] ** 2 * tr_NMNM - G[0, 0] * G[1, 0] ** 2,
                                           0.0) / np.linalg.det(G) ** 2
    if b <= SHARED_MIN_SIGMAS * np.sqrt(var_b):
        a, b = white_only
    elif a < 0:  # the residual is all shared
        a, b = 0.0, q[0] / G[0, 1]
    return float(a), float(b), C


def fit_pose(corners_px: np.ndarray, board: Target, camera: CameraIntrinsics, *,
             corner_ids: np.ndarray | None = None, robust: bool = True,
             max_outlier_share: float = _MAX_OUTLIER_SHARE,
             sigma_floor_px: float = SIGMA_FLOOR_PX) -> PoseFit:
    """Board pose from any subset of its corners (module docstring).

    Parameters
    ----------
    corners_px : array, shape (n_corners, 2) or (k, 2)
        Without ``corner_ids``: every corner in object-point order, NaN for corners not seen;
        with them: the corners of those ids, px.
    board : BoardSpec or CharucoSpec
    camera : CameraIntrinsics
        Its distortion is modelled.
    corner_ids : array of int, shape (k,), optional
    robust : bool
        Refit without corners off the fit (module docstring).
    max_outlier_share : float
        Most corners the robust refit may leave out, as a share of those given.
    sigma_floor_px : float
        Smallest corner noise taken for the covariance, px.

    Returns
    -------
    PoseFit

    Raises
    ------
    ViewRejected
        ``POSE_FAILED`` when PnP fails, has fewer than 4 corners or puts the board behind the
        camera.
    """
    ids, X, uv = _as_subset(corners_px, board, corner_ids)
    if len(ids) < 4:
        raise ViewRejected(RejectReason.POSE_FAILED, f"{len(ids)} corners (PnP needs 4)")
    ok, rvec, tvec = _initial_pose(X, uv, camera)
    if not ok:
        raise ViewRejected(RejectReason.POSE_FAILED, "solvePnP (IPPE) found no solution")
    rvec, tvec = _refine(X, uv, camera, rvec, tvec)
    used = np.ones(len(ids), bool)
    robust_ok = True

    def residual(rv, tv):
        T = transform(so3_exp(rv.reshape(3)), tv.reshape(3))
        return np.linalg.norm(project(camera, T, X) - uv, axis=1)

    r = residual(rvec, tvec)
    for _ in range(_MAX_ROUNDS if robust else 0):
        # A corner that sub-pixel refinement pulled onto a neighbouring edge, or one the arm
        # hides, moves the pose by millimetres: refit without clear outliers until none is left.
        limit = max(_OUTLIER_MIN_PX, _OUTLIER_MADS * 1.4826 * float(np.median(r[used])))
        new_used = r <= limit
        if np.array_equal(new_used, used):
            break
        if (~new_used).sum() > max_outlier_share * len(ids) or new_used.sum() < 4:
            robust_ok, used = False, np.ones(len(ids), bool)
            rvec, tvec = _refine(X, uv, camera, rvec, tvec)
            r = residual(rvec, tvec)
            break
        used = new_used
        rvec, tvec = _refine(X[used], uv[used], camera, rvec, tvec)
        r = residual(rvec, tvec)
    if (~used).any():
        log.info("%d of %d corners off by more than %.2f px: pose refit without them",
                 (~used).sum(), len(ids), r[~used].min())
    T_cam_board = transform(so3_exp(rvec.reshape(3)), tvec.reshape(3))
    if T_cam_board[2, 3] <= 0:
        raise ViewRejected(RejectReason.POSE_FAILED, "board behind the camera")
    ru = r[used]
    J = _pose_jacobian(X[used], rvec, tvec, camera)
    r_uv = (project(camera, T_cam_board, X[used]) - uv[used]).reshape(-1)
    a, b, C = corner_noise(r_uv, J, X[used, :2] / board.square_m)
    s2 = max(sigma_floor_px**2, a)
    JtJ_inv = np.linalg.inv(J.T @ J)
    cov = s2 * JtJ_inv
    if b > 0:  # + b A K A^T, A = (J^T J)^-1 J^T, K = C (x) I_2
        At = (J @ JtJ_inv).reshape(-1, 12)
        cov = cov + b * (At.T @ (C @ At)).reshape(2, 6, 2, 6).trace(axis1=0, axis2=2)
    cov = 0.5 * (cov + cov.T)
    return PoseFit(T_cam_board, float(np.sqrt(np.mean(ru**2))), cov, float(np.sqrt(s2)), ids,
                   used, r, robust_ok, float(np.sqrt(b)))


def estimate_pose(corners_px: np.ndarray, board: Target, camera: CameraIntrinsics, *,
                  corner_ids: np.ndarray | None = None) -> tuple[np.ndarray, float]:
    """``(T_cam_board (4, 4), reproj_rms_px)`` of `fit_pose` (robust, default settings).

    ``corners_px`` (n_corners, 2) in ``board.object_points()`` order (NaN: not seen), or
    (k, 2) with ``corner_ids``. The RMS is over the corners used, px.
    """
    fit = fit_pose(corners_px, board, camera, corner_ids=corner_ids)
    return fit.T_cam_board, fit.reproj_rms_px
