"""Corner detection per target type.

Chessboard (`detect_corners`): full-resolution ``findChessboardCornersSB`` with its accuracy
flag is slow (0.5-0.8 s a 1280x960 view on one core here) and, on tilted boards, no more
accurate, so by default the board is located on an image downscaled by ``coarse_scale``
(``findChessboardCornersSB``, falling back to the classic ``findChessboardCorners``, then to
the SB detector at full resolution) and each corner is refined at full resolution with
``cornerSubPix`` in a window sized from the local spacing of the grid (40 % of the distance to
the nearest neighbouring corner, diagonals included). The corners are then put in
`BoardSpec.object_points` order (`rmc.measure.order`).
"""

from __future__ import annotations

from dataclasses import dataclass

import cv2
import numpy as np

from ..camera import BoardSpec, CameraIntrinsics, project
from .images import _blank_std, _to_gray_u8
from .order import decide_order, order_evidence, right_handed
from .rejections import RejectReason, ViewRejected

_SB_FLAGS = cv2.CALIB_CB_NORMALIZE_IMAGE
_CLASSIC_FLAGS = cv2.CALIB_CB_ADAPTIVE_THRESH | cv2.CALIB_CB_NORMALIZE_IMAGE
_SUBPIX_CRITERIA = (cv2.TERM_CRITERIA_EPS + cv2.TERM_CRITERIA_MAX_ITER, 40, 1e-3)


@dataclass(frozen=True)
class CornerDetection:
    """Inner corners of one view, in :meth:`BoardSpec.object_points` order.

    Attributes
    ----------
    corners_px : array, shape (rows*cols, 2)
        Pixel coordinates (OpenCV: centre of the top-left pixel at (0, 0)); corner ``(c, r)``
        at index ``r*cols + c``.
    method : str
        Which detector located the board and how it was refined, e.g. ``"sb@0.5+subpix"``.
    order_source : str
        ``"prediction"`` or ``"colour"``: what fixed the 180-degree ambiguity.
    order_margin : float
        How decisive the order was: with a prediction, the RMS distance (px) of the rejected
        ordering over that of the chosen one; with the colour rule, the grey-level difference
        of the two corner squares over the board's contrast.
    colour_agrees : bool or None
        With a prediction: whether the colour rule gives the same order (None when it is
        inconclusive or there is no prediction).
    """

    corners_px: np.ndarray
    method: str
    order_source: str
    order_margin: float
    colour_agrees: bool | None = None



def _find_sb(gray: np.ndarray, board: BoardSpec, flags: int) -> np.ndarray | None:
    ok, c = cv2.findChessboardCornersSB(gray, (board.cols, board.rows), flags=flags)
    return c.reshape(-1, 2).astype(np.float64) if ok else None


def _find_classic(gray: np.ndarray, board: BoardSpec) -> np.ndarray | None:
    ok, c = cv2.findChessboardCorners(gray, (board.cols, board.rows), flags=_CLASSIC_FLAGS)
    return c.reshape(-1, 2).astype(np.float64) if ok else None


def _neighbour_distance_px(grid: np.ndarray) -> np.ndarray:
    """Per corner of a (rows, cols, 2) grid, the distance to the nearest of its 8 neighbours."""
    rows, cols = grid.shape[:2]
    pad = np.pad(grid, ((1, 1), (1, 1), (0, 0)), constant_values=np.nan)
    d = np.full((rows, cols), np.inf)
    for dr in (-1, 0, 1):
        for dc in (-1, 0, 1):
            if dr or dc:
                nb = pad[1 + dr:1 + dr + rows, 1 + dc:1 + dc + cols]
                dist = np.linalg.norm(nb - grid, axis=-1)
                d = np.fmin(d, dist)
    return d


def _subpix_windows(grid: np.ndarray, max_half_px: int) -> np.ndarray:
    # 0.4 x the nearest (diagonal included) neighbour keeps the square window clear of the
    # edges through other corners, also under strong perspective shear
    d = _neighbour_distance_px(grid)
    return np.clip(np.floor(0.4 * d), 2, max_half_px).astype(int).reshape(-1)


def _refine_subpix(gray: np.ndarray, corners_px: np.ndarray, half_win: np.ndarray) -> np.ndarray:
    out = corners_px.astype(np.float32).copy()
    for w in np.unique(half_win):
        sel = half_win == w
        pts = out[sel].reshape(-1, 1, 2)
        out[sel] = cv2.cornerSubPix(gray, pts, (int(w), int(w)), (-1, -1),
                                    _SUBPIX_CRITERIA).reshape(-1, 2)
    return out.astype(np.float64)


def _diagnose_failure(gray: np.ndarray, small: np.ndarray, scale: float, board: BoardSpec,
                      uv_pred: np.ndarray | None) -> ViewRejected:
    """Why the full board was not found: outside the frame, partly hidden, or absent."""
    H, W = gray.shape
    if uv_pred is not None and np.all(np.isfinite(uv_pred)):
        out = (uv_pred[:, 0] < 0) | (uv_pred[:, 0] > W - 1) | (uv_pred[:, 1] < 0) \
            | (uv_pred[:, 1] > H - 1)
        if np.any(out):
            return ViewRejected(RejectReason.OUTSIDE_FRAME,
                                f"{int(out.sum())} of {board.n_corners} predicted corners "
                                "outside the image")
    # a partial grid (LARGER lets SB return any grid of at least 3x3 corners)
    ok, c, meta = cv2.findChessboardCornersSBWithMeta(
        small, (3, 3), flags=_SB_FLAGS | cv2.CALIB_CB_LARGER)
    if ok and c is not None and len(c) < board.n_corners:
        c = (c.reshape(-1, 2) + 0.5) / scale - 0.5
        spacing = float(np.median(_neighbour_distance_px(
            c.reshape(meta.shape[0], meta.shape[1], 2))))
        # SB needs whole squares around a corner, so the last corners it finds next to a cut
        # lie up to about two squares from the border
        near_edge = (c.min(axis=0) < 2.5 * spacing).any() \
            or (c.max(axis=0) > np.array([W, H]) - 1 - 2.5 * spacing).any()
        detail = f"{len(c)} of {board.n_corners} corners found"
        if near_edge:
            return ViewRejected(RejectReason.OUTSIDE_FRAME, detail + ", grid at the image edge")
        return ViewRejected(RejectReason.INCOMPLETE_CORNERS, detail + " (occluded?)")
    if ok and c is not None:
        return ViewRejected(RejectReason.BOARD_NOT_FOUND,
                            f"no {board.cols}x{board.rows} grid of inner corners, but a "
                            f"{meta.shape[1]}x{meta.shape[0]} one (another board?)")
    return ViewRejected(RejectReason.BOARD_NOT_FOUND,
                        f"no {board.cols}x{board.rows} grid of inner corners")



def detect_corners(image_u8: np.ndarray, board: BoardSpec, *,
                   camera: CameraIntrinsics | None = None,
                   T_cam_board_pred: np.ndarray | None = None, method: str = "coarse_to_fine",
                   coarse_scale: float = 0.5, exhaustive: bool = False,
                   origin_square: str = "white", order_ratio_max: float = 0.5,
                   blank_std: float = 2.0, max_window_px: int = 30) -> CornerDetection:
    """Find the board's inner corners in a view, ordered like ``board.object_points()``.

    Parameters
    ----------
    image_u8 : array, shape (H, W) or (H, W, 3|4), uint8
        Grey or BGR(A) view (uint16 is scaled down to 8 bit).
    board : BoardSpec
    camera : CameraIntrinsics, optional
        Needed only with ``T_cam_board_pred``.
    T_cam_board_pred : array, shape (4, 4), optional
        Predicted board pose in the camera frame (e.g. from the nominal kinematic model), m;
        resolves the corner order (module docstring).
    method : {"coarse_to_fine", "sb_accuracy"}
        ``"coarse_to_fine"``: locate on a copy downscaled by ``coarse_scale`` (SB detector,
        then the classic one, then SB at full resolution), refine each corner with
        ``cornerSubPix`` at full resolution. ``"sb_accuracy"``: ``findChessboardCornersSB``
        with ``CALIB_CB_ACCURACY`` on the full image (about 10x slower, and less accurate
        on tilted boards).
    coarse_scale : float
        Downscale factor of the locating pass, in (0, 1].
    exhaustive : bool
        Add ``CALIB_CB_EXHAUSTIVE`` to the SB detector (slower, finds harder boards).
    origin_square : {"black", "white"}
        Colour of the square diagonally outside corner 0 (colour rule of the order).
    order_ratio_max : float
        With a prediction, the chosen ordering's RMS distance to the predicted corners must be
        below this fraction of the other's.
    blank_std : float
        Views whose 4x-averaged grey levels vary less than this (std) are blank.
    max_window_px : int
        Largest ``cornerSubPix`` half window, px.

    Returns
    -------
    CornerDetection

    Raises
    ------
    ViewRejected
        ``BLANK_IMAGE``, ``BOARD_NOT_FOUND``, ``OUTSIDE_FRAME``, ``INCOMPLETE_CORNERS`` or
        ``ORDER_AMBIGUOUS``.
    """
    if method not in ("coarse_to_fine", "sb_accuracy"):
        raise ValueError(f"unknown method {method!r}")
    if origin_square not in ("black", "white"):
        raise ValueError(f"origin_square must be 'black' or 'white', got {origin_square!r}")
    if not 0 < coarse_scale <= 1:
        raise ValueError(f"coarse_scale must be in (0, 1], got {coarse_scale}")
    if T_cam_board_pred is not None and camera is None:
        raise ValueError("a predicted pose needs the camera to project it")
    gray = _to_gray_u8(image_u8)
    H, W = gray.shape
    std = _blank_std(gray)
    if std < blank_std:
        raise ViewRejected(RejectReason.BLANK_IMAGE, f"grey-level std {std:.2f} < {blank_std}")

    uv_pred = None
    if T_cam_board_pred is not None:
        uv_pred = project(camera, np.asarray(T_cam_board_pred, dtype=float),
                          board.object_points())

    sb_flags = _SB_FLAGS | (cv2.CALIB_CB_EXHAUSTIVE if exhaustive else 0)
    small = gray if coarse_scale == 1 else cv2.resize(
        gray, None, fx=coarse_scale, fy=coarse_scale, interpolation=cv2.INTER_AREA)
    # the size INTER_AREA really produced fixes the scale between the two images
    scale = small.shape[1] / W
    corners, tag = None, ""
    if method == "sb_accuracy":
        corners, tag = _find_sb(gray, board, sb_flags | cv2.CALIB_CB_ACCURACY), "sb-accuracy"
    else:
        for tag, img, find in (
                (f"sb@{coarse_scale:g}", small, lambda im: _find_sb(im, board, sb_flags)),
                (f"classic@{coarse_scale:g}", small, lambda im: _find_classic(im, board)),
                ("sb@1", gray if coarse_scale < 1 else None,
                 lambda im: _find_sb(im, board, sb_flags))):
            if img is None:
                continue
            corners = find(img)
            if corners is not None:
                if img is small:
                    # pixel centres: u_full + 0.5 = (u_small + 0.5) / scale
                    corners = (corners + 0.5) / scale - 0.5
                break
    if corners is None:
        raise _diagnose_failure(gray, small, scale, board, uv_pred)

    grid = right_handed(corners.reshape(board.rows, board.cols, 2))

    if method == "coarse_to_fine":
        half_win = _subpix_windows(grid, max_window_px)
        grid = _refine_subpix(gray, grid.reshape(-1, 2), half_win).reshape(grid.shape)
        tag += "+subpix"
    else:
        half_win = np.full(board.n_corners, 2)
    flat = grid.reshape(-1, 2)
    border = half_win + 1
    if (np.any(flat[:, 0] < border) or np.any(flat[:, 0] > W - 1 - border)
            or np.any(flat[:, 1] < border) or np.any(flat[:, 1] > H - 1 - border)):
        raise ViewRejected(RejectReason.OUTSIDE_FRAME, "corners at the image border")

    ev = order_evidence(gray, grid, board, uv_pred, order_ratio_max)
    keep, source, margin, agrees = decide_order(ev, origin_square)
    if not keep:
        grid = grid[::-1, ::-1]
    corners_px = np.ascontiguousarray(grid.reshape(-1, 2))
    corners_px.setflags(write=False)
    return CornerDetection(corners_px, tag, source, float(margin), agrees)


