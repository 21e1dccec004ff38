"""Board pose from its corners: PnP (IPPE, then Levenberg-Marquardt), with clear outliers
refitted out."""

from __future__ import annotations

import logging

import cv2
import numpy as np

from ..camera import BoardSpec, CameraIntrinsics, project
from ..geometry import so3_exp, transform
from .rejections import RejectReason, ViewRejected

log = logging.getLogger(__name__)

_LM_CRITERIA = (cv2.TERM_CRITERIA_EPS + cv2.TERM_CRITERIA_MAX_ITER, 50, 1e-12)

def _dist_or_none(camera: CameraIntrinsics) -> np.ndarray | None:
    return camera.dist if camera.dist.size else None


_OUTLIER_MIN_PX = 0.5        # a corner this far off its fit may be an outlier ...
_OUTLIER_MADS = 6.0          # ... if it is also this many robust sigmas off
_MAX_OUTLIER_SHARE = 0.1     # more outliers than this: the view keeps its (large) RMS


def estimate_pose(corners_px: np.ndarray, board: BoardSpec,
                  camera: CameraIntrinsics) -> tuple[np.ndarray, float]:
    """Board pose from its corners: ``solvePnP`` (IPPE) refined by ``solvePnPRefineLM``.

    Parameters
    ----------
    corners_px : array, shape (rows*cols, 2)
        Corners in ``board.object_points()`` order, px.
    board : BoardSpec
    camera : CameraIntrinsics
        Its distortion is modelled.

    Returns
    -------
    T_cam_board : array, shape (4, 4)
        ``X_cam = R X_board + t``, m.
    reproj_rms_px : float
        ``sqrt(mean_k |project(T, X_k) - corner_k|^2)`` over the corners used, px. Up to 10%
        of the corners that lie clearly off the first fit (> 0.5 px and > 6 robust sigmas)
        are left out of a second fit (logged).

    Raises
    ------
    ViewRejected
        ``POSE_FAILED`` when PnP fails or puts the board behind the camera.
    """
    uv = np.asarray(corners_px, dtype=np.float64).reshape(-1, 2)
    X = board.object_points()
    if uv.shape[0] != X.shape[0]:
        raise ValueError(f"{uv.shape[0]} corners for a board of {X.shape[0]}")
    K, dist = camera.K, _dist_or_none(camera)
    ok, rvec, tvec = cv2.solvePnP(X, uv, K, dist, flags=cv2.SOLVEPNP_IPPE)
    if not ok:
        raise ViewRejected(RejectReason.POSE_FAILED, "solvePnP (IPPE) found no solution")
    rvec, tvec = cv2.solvePnPRefineLM(X, uv, K, dist, rvec, tvec, criteria=_LM_CRITERIA)
    T_cam_board = transform(so3_exp(rvec.reshape(3)), tvec.reshape(3))
    if T_cam_board[2, 3] <= 0:
        raise ViewRejected(RejectReason.POSE_FAILED, "board behind the camera")
    r = np.linalg.norm(project(camera, T_cam_board, X) - uv, axis=1)
    # A corner that sub-pixel refinement pulled onto a neighbouring edge (seen: 5 px off on a
    # small, tilted board) moves the pose by millimetres: refit without clear outliers.
    outlier = r > max(_OUTLIER_MIN_PX, _OUTLIER_MADS * 1.4826 * np.median(r))
    if 0 < outlier.sum() <= _MAX_OUTLIER_SHARE * r.size:
        log.info("%d of %d corners off by more than %.2f px: pose refit without them",
                  outlier.sum(), r.size, r[outlier].min())
        rvec, tvec = cv2.solvePnPRefineLM(X[~outlier], uv[~outlier], K, dist, rvec, tvec,
                                          criteria=_LM_CRITERIA)
        T_cam_board = transform(so3_exp(rvec.reshape(3)), tvec.reshape(3))
        r = np.linalg.norm(project(camera, T_cam_board, X) - uv, axis=1)[~outlier]
    return T_cam_board, float(np.sqrt(np.mean(r**2)))

