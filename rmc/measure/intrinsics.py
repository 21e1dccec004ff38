"""Camera intrinsics from the views themselves (``cv2.calibrateCamera``; through a fisheye,
``cv2.fisheye.calibrate``)."""

from __future__ import annotations

import logging
from collections.abc import Sequence

import cv2
import numpy as np

from ..camera import CameraIntrinsics
from ..exceptions import RmcError
from ..targets import Target
from .pose import _OUTLIER_MADS

_OUTLIER_MIN_PX = 0.5  # the intrinsics' first fit is rougher than a pose's

log = logging.getLogger(__name__)

def calibrate_intrinsics(corners_px: Sequence[np.ndarray], board: Target,
                         image_size: tuple[int, int], *, n_dist: int = 5,
                         fix_aspect_ratio: bool = False, max_rms_px: float = 1.0,
                         camera_guess: CameraIntrinsics | None = None) -> CameraIntrinsics:
    """Camera intrinsics from the views themselves (``cv2.calibrateCamera``).

    Parameters
    ----------
    corners_px : sequence of array, shape (n_corners, 2)
        Corners of at least 3 views in object-point order, NaN for corners not seen (e.g.
        ``MeasurementResult.corners_px``: any subset of a view's corners serves); the views
        need varied tilts, or the focal length and the distance trade off.
    board : BoardSpec or CharucoSpec
    image_size : (width, height)
        px.
    n_dist : {0, 4, 5, 8}
        Distortion coefficients to estimate (``k1, k2, p1, p2[, k3[, k4, k5, k6]]``; 0 =
        pinhole, 8 = OpenCV's rational model). A guess with 8 coefficients (a
        ``rational_polynomial`` camera) is calibrated as one whatever ``n_dist``.
    fix_aspect_ratio : bool
        Keep ``fx / fy`` at the guess's (1 without a guess), as for a MuJoCo camera.
    max_rms_px : float
        Raise if the calibration's overall reprojection RMS is larger, px.
    camera_guess : CameraIntrinsics, optional
        Start from these intrinsics. An ``equidistant`` guess (a fisheye) is calibrated with
        ``cv2.fisheye.calibrate``: its k1..k4, fx, fy, cx, cy (no skew; ``n_dist`` and
        ``fix_aspect_ratio`` do not apply).

    Returns
    -------
    CameraIntrinsics

    Raises
    ------
    RmcError
        Too few views, or the fit's RMS exceeds ``max_rms_px``.
    """
    if n_dist not in (0, 4, 5, 8):
        raise ValueError(f"n_dist must be 0, 4, 5 or 8, got {n_dist}")
    if camera_guess is not None and camera_guess.dist.size == 8:
        n_dist = 8       # the guess's model, not a smaller one in its place
    if len(corners_px) < 3:
        raise RmcError(f"intrinsics need at least 3 views, got {len(corners_px)}")
    W, H = (int(v) for v in image_size)
    X_all = board.object_points().astype(np.float32)
    seen = [np.isfinite(np.asarray(c, dtype=float).reshape(-1, 2)).all(axis=1)
            for c in corners_px]
    obj = [X_all[s] for s in seen]
    img = [np.asarray(c, dtype=np.float32).reshape(-1, 2)[s].reshape(-1, 1, 2)
           for c, s in zip(corners_px, seen)]
    if camera_guess is not None and camera_guess.equidistant:
        return _calibrate_fisheye(obj, img, camera_guess, max_rms_px)
    flags = 0
    if n_dist == 0:
        flags |= cv2.CALIB_ZERO_TANGENT_DIST | cv2.CALIB_FIX_K1 | cv2.CALIB_FIX_K2
    if n_dist in (0, 4):
        flags |= cv2.CALIB_FIX_K3
    if fix_aspect_ratio:
        flags |= cv2.CALIB_FIX_ASPECT_RATIO
    if n_dist == 8:
        flags |= cv2.CALIB_RATIONAL_MODEL
    d0 = np.zeros(8 if n_dist == 8 else 5)
    if camera_guess is not None:
        K0 = np.array(camera_guess.K, dtype=np.float64)
        d0[: min(d0.size, camera_guess.dist.size)] = camera_guess.dist[:d0.size]
        flags |= cv2.CALIB_USE_INTRINSIC_GUESS
    else:
        # without USE_INTRINSIC_GUESS OpenCV initialises K itself, keeping only fx/fy (= 1)
        f0 = float(max(W, H))
        K0 = np.array([[f0, 0, (W - 1) / 2], [0, f0, (H - 1) / 2], [0, 0, 1.0]])

    def fit(obj, img, K, d, again):
        return cv2.calibrateCamera(obj, img, (W, H), K, d,
                                   flags=flags | (cv2.CALIB_USE_INTRINSIC_GUESS if again else 0))

    K, dist = _fit_and_refit(fit, lambda X, r, t, K, d: cv2.projectPoints(X, r, t, K, d)[0],
                             obj, img, K0, d0, max_rms_px)
    d = np.asarray(dist, dtype=float).reshape(-1)[:8 if n_dist == 8 else 5]
    return CameraIntrinsics(W, H, K, d[:4] if n_dist == 4 else d)


def _fit_and_refit(fit, project, obj: list, img: list, K0: np.ndarray, d0: np.ndarray,
                   max_rms_px: float) -> tuple[np.ndarray, np.ndarray]:
    """``(K, dist)`` of ``fit(obj, img, K, d, again) -> (rms, K, d, rvecs, tvecs)`` from
    ``(K0, d0)``, fitted again without clear outliers (``project(X, r, t, K, d)``: the views'
    pixels), and the RMS limit."""
    rms, K, dist, rvecs, tvecs = fit(obj, img, K0, d0, False)
    # A corner that sub-pixel refinement pulled onto a neighbouring edge biases K: drop clear
    # outliers (> 0.5 px and > 6 robust sigmas of the first fit) and fit again.
    res = [np.linalg.norm(np.asarray(project(X, r, t, K, dist)).reshape(-1, 2)
                          - i.reshape(-1, 2), axis=1)
           for X, r, t, i in zip(obj, rvecs, tvecs, img)]
    allres = np.concatenate(res)
    limit = max(_OUTLIER_MIN_PX, _OUTLIER_MADS * 1.4826 * float(np.median(allres)))
    if np.any(allres > limit):
        keep = [r <= limit for r in res]
        log.info("intrinsics: %d of %d corners off by more than %.2f px left out",
                 int((allres > limit).sum()), allres.size, limit)
        rms, K, dist, _, _ = fit([X[k] for X, k in zip(obj, keep)],
                                 [i[k] for i, k in zip(img, keep)], K, dist, True)
    if not rms <= max_rms_px:
        raise RmcError(f"intrinsic calibration RMS {rms:.2f} px > {max_rms_px:.2f} px")
    return K, dist


_FISHEYE_CRITERIA = (3, 100, 1e-12)   # cv2.TERM_CRITERIA_COUNT | EPS


def _calibrate_fisheye(obj: list, img: list, guess: CameraIntrinsics, max_rms_px: float
                       ) -> CameraIntrinsics:
    """`calibrate_intrinsics` through an equidistant lens: ``cv2.fisheye.calibrate`` from the
    guess, the same outlier refit, the same RMS limit."""
    flags = (cv2.fisheye.CALIB_USE_INTRINSIC_GUESS | cv2.fisheye.CALIB_RECOMPUTE_EXTRINSIC
             | cv2.fisheye.CALIB_FIX_SKEW)
    size = (guess.width, guess.height)

    def points(X):
        return np.asarray(X, np.float64).reshape(-1, 1, 3)

    def fit(obj, img, K, D, again):
        try:
            return cv2.fisheye.calibrate([points(X) for X in obj],
                                         [np.asarray(u, np.float64).reshape(-1, 1, 2)
                                          for u in img], size, K.copy(),
                                         D.copy().reshape(4, 1), flags=flags,
                                         criteria=_FISHEYE_CRITERIA)
        except cv2.error as exc:  # an ill-conditioned view set: OpenCV's own check
            raise RmcError(f"fisheye intrinsic calibration failed: "
                           f"{str(exc).strip().splitlines()[-1]}") from None

    K, D = _fit_and_refit(fit, lambda X, r, t, K, D: cv2.fisheye.projectPoints(
        points(X), r, t, K, D)[0], obj, img, np.array(guess.K, np.float64),
        np.array(guess.dist, np.float64), max_rms_px)
    return CameraIntrinsics(guess.width, guess.height, K, np.asarray(D, float).reshape(-1),
                            "equidistant")
