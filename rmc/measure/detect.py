"""Corner detection per target type.

Chessboard (`locate_chessboard`, `detect_corners`): full-resolution
``findChessboardCornersSB`` with its accuracy flag is slow (0.5-0.8 s a 1280x960 view on one
core here) and, on tilted boards, no more accurate, so by default the board is located on an
image downscaled by ``coarse_scale`` (``findChessboardCornersSB``, falling back to the classic
``findChessboardCorners``, then to the SB detector at full resolution) and each corner is
refined at full resolution with ``cornerSubPix`` in a window sized from the local spacing of
the grid (40 % of the distance to the nearest neighbouring corner, diagonals included).

Every chessboard corner is then checked to be a real X-junction of the expected orientation
(`junction_check`): with the grid's local axes ``e_c``, ``e_r`` (half the vectors between the
corner's neighbours along the columns and the rows), the grey levels ``v_k`` on two rings
``u + rho (cos a_k e_c + sin a_k e_r)`` (``rho`` = 0.15 and 0.3, 16 angles ``a_k`` between
the axes) must correlate with the X pattern ``sign(cos a_k sin a_k)`` by at least 0.8 on both
rings, with the sign ``(-1)^(r+c)`` times the board's (the colours alternate from corner to
corner). A corner that fails is refined once more from where the homography of the others puts
it (``cornerSubPix`` cannot move a corner whose coarse start lies farther than its window);
one the arm hides, or that an edge pulls off its junction (the ring is then off-centre), still
fails, and the view is rejected as ``CORNERS HIDDEN`` (a chessboard's pose is
only taken from the whole board). The corners are then put in
`BoardSpec.object_points` order (`rmc.measure.order`).

ChArUco (`detect_charuco`): ``cv2.aruco.CharucoDetector``; the markers give every corner its
id, so the order needs no rule, and a partly hidden board gives the corners it shows; a view is
measured when at least ``min_corners`` remain and they are not all on one line (their board
points spread by at least half a square across their main direction).
"""

from __future__ import annotations

import functools
from dataclasses import dataclass

import cv2
import numpy as np

from ..camera import BoardSpec, CameraIntrinsics, project
from ..targets import CharucoSpec, Target
from .images import _blank_std, _to_gray_u8
from .order import OrderEvidence, decide_order, order_evidence, right_handed
from .rejections import RejectReason, ViewRejected

_SB_FLAGS = cv2.CALIB_CB_NORMALIZE_IMAGE
_CLASSIC_FLAGS = cv2.CALIB_CB_ADAPTIVE_THRESH | cv2.CALIB_CB_NORMALIZE_IMAGE
_SUBPIX_CRITERIA = (cv2.TERM_CRITERIA_EPS + cv2.TERM_CRITERIA_MAX_ITER, 40, 1e-3)
MIN_CORNERS = 12


@dataclass(frozen=True)
class CornerDetection:
    """The corners of one view, by corner id (`BoardSpec.object_points` order).

    Attributes
    ----------
    corners_px : array, shape (n_corners, 2)
        Pixel coordinates (OpenCV: centre of the top-left pixel at (0, 0)) of every corner of
        the target, NaN for corners not seen (ChArUco); chessboard corner ``(c, r)`` at index
        ``r*cols + c``.
    method : str
        Which detector located the board and how it was refined, e.g. ``"sb@0.5+subpix"``.
    order_source : str
        ``"prediction"`` or ``"colour"``: what fixed the 180-degree ambiguity; ``"ids"`` for
        a ChArUco board.
    order_margin : float
        How decisive the order was: with a prediction, the RMS distance (px) of the rejected
        ordering over that of the chosen one; with the colour rule, the grey-level difference
        of the two corner squares over the board's contrast (inf for ids).
    colour_agrees : bool or None
        With a prediction: whether the colour rule gives the same order (None when it is
        inconclusive or there is no prediction).
    """

    corners_px: np.ndarray
    method: str
    order_source: str
    order_margin: float
    colour_agrees: bool | None = None

    @property
    def corner_ids(self) -> np.ndarray:
        """Ids of the corners seen, shape (k,)."""
        return np.flatnonzero(np.isfinite(self.corners_px).all(axis=1))


@dataclass(frozen=True)
class GridCandidate:
    """A whole chessboard found in a view, checked, not yet ordered.

    Attributes
    ----------
    grid_px : array, shape (rows, cols, 2)
        The corners as detected, turned right-handed (`rmc.measure.order`), px.
    method : str
    evidence : OrderEvidence
        What the corner colours and the prediction say about the order.
    """

    grid_px: np.ndarray
    method: str
    evidence: OrderEvidence

    def ordered(self, origin_square: str | None) -> CornerDetection:
        """In object-point order for the board's phase (``None``: the prediction alone).

        Raises
        ------
        ViewRejected
            ``ORDER_AMBIGUOUS`` (`rmc.measure.order.decide_order`).
        """
        keep, source, margin, agrees = decide_order(self.evidence, origin_square)
        grid = self.grid_px if keep else self.grid_px[::-1, ::-1]
        corners_px = np.ascontiguousarray(grid.reshape(-1, 2))
        corners_px.setflags(write=False)
        return CornerDetection(corners_px, self.method, source, float(margin), agrees)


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



def _bilinear(gray: np.ndarray, uv: np.ndarray) -> np.ndarray:
    """Grey levels at sub-pixel points uv (..., 2), bilinear; outside the image: NaN."""
    flat = uv.reshape(-1, 2).astype(np.float32)
    val = cv2.remap(gray.astype(np.float32), flat[:, :1].copy(), flat[:, 1:].copy(),
                    cv2.INTER_LINEAR, borderMode=cv2.BORDER_CONSTANT, borderValue=np.nan)
    return val.reshape(uv.shape[:-1])


_RING_RADII = (0.15, 0.3)     # of the local grid step
_RING_ANGLES = (np.arange(16) + 0.5) * (2 * np.pi / 16)
JUNCTION_MIN_CORR = 0.8


def junction_check(gray: np.ndarray, grid: np.ndarray,
                   min_corr: float = JUNCTION_MIN_CORR) -> tuple[np.ndarray, np.ndarray]:
    """Whether each corner of a (rows, cols, 2) grid is a chessboard X-junction of the
    orientation its neighbours give (module docstring).

    Returns
    -------
    ok : array of bool, shape (rows, cols)
    corr : array, shape (rows, cols)
        The smaller over the two rings of the signed correlation with the X pattern (1 at a
        perfect junction of the board's orientation).
    """
    rows, cols = grid.shape[:2]
    pad = np.pad(grid, ((1, 1), (1, 1), (0, 0)), mode="reflect", reflect_type="odd")
    e_c = (pad[1:-1, 2:] - pad[1:-1, :-2]) / 2  # (rows, cols, 2): one column step
    e_r = (pad[2:, 1:-1] - pad[:-2, 1:-1]) / 2
    c, s = np.cos(_RING_ANGLES), np.sin(_RING_ANGLES)
    template = np.sign(c * s)  # + where the square at (+c, +r) lies
    rs = []
    for rho in _RING_RADII:
        pts = (grid[:, :, None, :] + rho * (c[:, None] * e_c[:, :, None, :]
                                            + s[:, None] * e_r[:, :, None, :]))
        v = _bilinear(gray, pts)
        v = v - v.mean(axis=-1, keepdims=True)
        with np.errstate(invalid="ignore", divide="ignore"):
            rs.append((v @ template) / (np.linalg.norm(v, axis=-1) * np.linalg.norm(template)))
    parity = np.where((np.add.outer(np.arange(rows), np.arange(cols)) % 2) == 0, 1.0, -1.0)
    signed = np.stack(rs) * parity
    finite = np.isfinite(signed)
    board_sign = np.sign(np.median(signed[finite])) if finite.any() else 0.0
    signed = np.min(signed * board_sign, axis=0)  # NaN (outside the image) stays NaN
    finite = np.isfinite(signed)
    with np.errstate(invalid="ignore"):
        ok = finite & (signed >= min_corr)
    return ok, signed


def _rerefine_from_homography(gray: np.ndarray, grid: np.ndarray, board: BoardSpec,
                              ok: np.ndarray, half_win: np.ndarray) -> np.ndarray:
    """The grid with its corners ``~ok`` refined again from the homography of the ``ok`` ones."""
    X = board.object_points()[:, :2].astype(np.float32)  # labels of the detected grid positions
    flat, good = grid.reshape(-1, 2), ok.reshape(-1)
    H_img_board, _ = cv2.findHomography(X[good], flat[good].astype(np.float32), 0)
    if H_img_board is None:
        return grid
    start = cv2.perspectiveTransform(X[~good].reshape(-1, 1, 2), H_img_board).reshape(-1, 2)
    out = flat.copy()
    out[~good] = _refine_subpix(gray, start, half_win[~good])
    return out.reshape(grid.shape)


def locate_chessboard(gray: np.ndarray, board: BoardSpec, *, uv_pred: np.ndarray | None = None,
                      method: str = "coarse_to_fine", coarse_scale: float = 0.5,
                      exhaustive: bool = False, order_ratio_max: float = 0.5,
                      max_window_px: int = 30, check_junctions: bool = True) -> GridCandidate:
    """Find, refine and check the whole chessboard in a grey view (not yet ordered).

    Parameters are those of `detect_corners`; ``uv_pred`` (rows*cols, 2): the predicted
    corners in object-point order, px.

    Raises
    ------
    ViewRejected
        ``BOARD_NOT_FOUND``, ``OUTSIDE_FRAME``, ``INCOMPLETE_CORNERS`` or ``CORNERS_HIDDEN``.
    """
    if method not in ("coarse_to_fine", "sb_accuracy"):
        raise ValueError(f"unknown method {method!r}")
    if not 0 < coarse_scale <= 1:
        raise ValueError(f"coarse_scale must be in (0, 1], got {coarse_scale}")
    H, W = gray.shape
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
    if check_junctions:
        ok, rel = junction_check(gray, grid)
        if not ok.all() and ok.sum() >= 4 and method == "coarse_to_fine":
            # a corner that cornerSubPix left off its junction (a coarse start too far for its
            # window): refine again from where the other corners' homography puts it
            grid = _rerefine_from_homography(gray, grid, board, ok, half_win)
            ok, rel = junction_check(gray, grid)
        if not ok.all():
            worst = np.nanmin(rel) if np.isfinite(rel).any() else float("nan")
            raise ViewRejected(RejectReason.CORNERS_HIDDEN,
                               f"{int((~ok).sum())} of {board.n_corners} corners are not a clear "
                               f"chessboard junction (weakest at {worst:.2f} of the board's "
                               "contrast)")
    grid.setflags(write=False)
    return GridCandidate(grid, tag, order_evidence(gray, grid, board, uv_pred, order_ratio_max))


@functools.lru_cache(maxsize=8)
def _charuco_detector(board: CharucoSpec):
    return board.cv_board(), cv2.aruco.CharucoDetector(board.cv_board())


def detect_charuco(gray: np.ndarray, board: CharucoSpec, *,
                   min_corners: int = MIN_CORNERS) -> CornerDetection:
    """The ChArUco corners a grey view shows, by OpenCV's corner ids (module docstring).

    Raises
    ------
    ViewRejected
        ``BOARD_NOT_FOUND`` (no marker of the board) or ``TOO_FEW_CORNERS``.
    """
    _, detector = _charuco_detector(board)
    ch_corners, ch_ids, _, marker_ids = detector.detectBoard(gray)
    if marker_ids is None or len(marker_ids) == 0:
        raise ViewRejected(RejectReason.BOARD_NOT_FOUND, "no marker of the ChArUco board")
    n = 0 if ch_ids is None else len(ch_ids)
    if n < min_corners:
        raise ViewRejected(RejectReason.TOO_FEW_CORNERS,
                           f"{n} of {board.n_corners} corners seen (at least {min_corners} "
                           "needed)")
    ids = np.asarray(ch_ids, dtype=np.int64).reshape(-1)
    X = board.object_points()[ids, :2]
    sv = np.linalg.svd(X - X.mean(axis=0), compute_uv=False)
    spread = sv[1] / np.sqrt(len(ids))
    if spread < 0.5 * board.square_m:
        raise ViewRejected(RejectReason.TOO_FEW_CORNERS,
                           f"the {n} corners seen lie on one line (spread {spread * 1e3:.1f} mm "
                           f"across it, a square is {board.square_m * 1e3:.1f} mm)")
    corners_px = np.full((board.n_corners, 2), np.nan)
    corners_px[ids] = np.asarray(ch_corners, dtype=np.float64).reshape(-1, 2)
    corners_px.setflags(write=False)
    return CornerDetection(corners_px, "charuco", "ids", float("inf"), None)


def detect_corners(image_u8: np.ndarray, board: Target, *,
                   camera: CameraIntrinsics | None = None,
                   T_cam_board_pred: np.ndarray | None = None, method: str = "coarse_to_fine",
                   coarse_scale: float = 0.5, exhaustive: bool = False,
                   origin_square: str | None = None, order_ratio_max: float = 0.5,
                   blank_std: float = 2.0, max_window_px: int = 30,
                   min_corners: int = MIN_CORNERS, check_junctions: bool = True
                   ) -> CornerDetection:
    """Find the board's corners in a view, by corner id (``board.object_points()`` order).

    Parameters
    ----------
    image_u8 : array, shape (H, W) or (H, W, 3|4), uint8
        Grey or BGR(A) view (uint16 is scaled down to 8 bit).
    board : BoardSpec or CharucoSpec
    camera : CameraIntrinsics, optional
        Needed only with ``T_cam_board_pred``.
    T_cam_board_pred : array, shape (4, 4), optional
        Predicted board pose in the camera frame (e.g. from the nominal kinematic model), m;
        resolves a chessboard's corner order (`rmc.measure.order`).
    method : {"coarse_to_fine", "sb_accuracy"}
        Chessboard: ``"coarse_to_fine"``: locate on a copy downscaled by ``coarse_scale`` (SB
        detector, then the classic one, then SB at full resolution), refine each corner with
        ``cornerSubPix`` at full resolution. ``"sb_accuracy"``: ``findChessboardCornersSB``
        with ``CALIB_CB_ACCURACY`` on the full image (about 10x slower, and less accurate
        on tilted boards).
    coarse_scale : float
        Downscale factor of the locating pass, in (0, 1].
    exhaustive : bool
        Add ``CALIB_CB_EXHAUSTIVE`` to the SB detector (slower, finds harder boards).
    origin_square : {"black", "white", "auto"}, optional
        Colour of the square diagonally outside corner 0; default ``board.origin_square``.
        With ``"auto"`` (a phase not yet decided) only the prediction orders the corners.
    order_ratio_max : float
        With a prediction, the chosen ordering's RMS distance to the predicted corners must be
        below this fraction of the other's.
    blank_std : float
        Views whose 4x-averaged grey levels vary less than this (std) are blank.
    max_window_px : int
        Largest ``cornerSubPix`` half window, px.
    min_corners : int
        ChArUco: fewest corners a view must show.
    check_junctions : bool
        Chessboard: reject a view whose corners are not all clear X-junctions.

    Returns
    -------
    CornerDetection

    Raises
    ------
    ViewRejected
        ``BLANK_IMAGE``, ``BOARD_NOT_FOUND``, ``OUTSIDE_FRAME``, ``INCOMPLETE_CORNERS``,
        ``CORNERS_HIDDEN``, ``ORDER_AMBIGUOUS`` or ``TOO_FEW_CORNERS``.
    """
    phase = board.origin_square if origin_square is None else origin_square
    if phase not in ("black", "white", "auto"):
        raise ValueError(f"origin_square must be 'black', 'white' or 'auto', got {phase!r}")
    if T_cam_board_pred is not None and camera is None:
        raise ValueError("a predicted pose needs the camera to project it")
    gray = _to_gray_u8(image_u8)
    std = _blank_std(gray)
    if std < blank_std:
        raise ViewRejected(RejectReason.BLANK_IMAGE, f"grey-level std {std:.2f} < {blank_std}")
    if isinstance(board, CharucoSpec):
        return detect_charuco(gray, board, min_corners=min_corners)
    uv_pred = None
    if T_cam_board_pred is not None:
        uv_pred = project(camera, np.asarray(T_cam_board_pred, dtype=float),
                          board.object_points())
    cand = locate_chessboard(gray, board, uv_pred=uv_pred, method=method,
                             coarse_scale=coarse_scale, exhaustive=exhaustive,
                             order_ratio_max=order_ratio_max, max_window_px=max_window_px,
                             check_junctions=check_junctions)
    return cand.ordered(None if phase == "auto" else phase)
