"""Corner detection per target type.

Chessboard (`locate_chessboard`, `detect_corners`): full-resolution
``findChessboardCornersSB`` with its accuracy flag is slow (0.5-0.8 s a 1280x960 view on one
core here) and, on tilted boards, no more accurate. With a predicted pose (the nominal model's)
the board is first located on a fronto-parallel canvas of the predicted region: the image
warped by the homography ``H`` from the board plane (``p`` = 16..32 px a square, two squares
of margin around the inner corners) to the predicted corners, ``u = H [x/s + 2, y/s + 2, 1]^T
p``; the SB detector finds the grid there in a few milliseconds even when the view is so steep
that the squares are a few pixels across in the image, and ``H`` maps its corners back. If the
canvas shows only part of the grid, on the predicted lattice (within a quarter square), the
missing corners are where the board must be and nothing found them: the view is rejected at
once as ``INCOMPLETE_CORNERS``, unless every missing corner that is no junction has a
highlight near it (`_highlight_near`: a saturated pixel within 1.5 grid steps, or, where the
print's white clips everywhere, washed-out or saturated black print that fades out into lit
print); then the grid is completed from the homography of the corners found and the missing
corners are refined and checked as the others (still ``INCOMPLETE_CORNERS`` when one is
neither a junction nor left out under glare). The lattice fixes the found corners' labels only
up to whole squares (a prediction may be off by more than half a square): every shift that
keeps them on the board is a placement, and the one whose placed corners the image confirms
as junctions is taken (`_choose_placement`; a tie rejects the view). Otherwise (no
prediction, or one off by more than the canvas shows) the board is located on an image
downscaled by ``coarse_scale`` (``findChessboardCornersSB``,
falling back to the classic ``findChessboardCorners``, then to the SB detector at full
resolution). Each corner is then refined at full resolution with ``cornerSubPix`` in a
window sized from the local spacing of the grid (40 % of the distance to the nearest
neighbouring corner, diagonals included), on the image smoothed by a Gaussian of a quarter
of the half window, at most 1.5 px (`subpix_smoothing_px`: the blurred X-junction keeps its
centre, and cornerSubPix no longer locks to pixels).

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
only taken from the whole board, less the corners left out under glare). The corners are then
put in `BoardSpec.object_points` order (`rmc.measure.order`).

Glare (`fit_junctions`, `glare_levels`, `_refine_glare`): a highlight adds a smooth field
``b(u)`` to the print, clipped at 255, and cornerSubPix's point moves by about ``grad b`` over
the junction's second derivative. A corner whose black squares are brighter than the board's
black (`glare_levels` > `GLARE_SUSPECT_SHARE`), or that neighbours a strongly lit one, is
fitted by the model ``m(u) = B(u) + C(u) erf(s_1/(sqrt(2) sigma)) erf(s_2/(sqrt(2) sigma))``
(``B`` quadratic, ``C`` linear, ``s_i`` the distances to the two edges through the junction
``q``) with the saturated pixels censored (a pixel at 255 counts only while the model is below
it), by Levenberg-Marquardt over its 14 parameters; the fit is taken when ``q`` is certain to
`_JUNCTION_MAX_SIGMA_PX` and its contrast and residual say it is this board's junction. A lit
corner without such a fit that is saturated around the junction, or washed out (black half the
contrast up) next to a saturated core, is left out with the reason ``glare``
(`rmc.dataset.LEFT_OUT_REASONS`); where the exposure clips the print's white everywhere, only
washed-out or saturated black print that fades out into lit print counts (the arm's corners
have saturated white next to them too, and so has white margin where a grid a square off
expects print). Any other goes on to the junction check. ChArUco
(`_charuco_junction_fit`): the same model, on the junction disc's pixels clear of the
markers, puts every ChArUco corner, lit or not.

ChArUco (`detect_charuco`): ``cv2.aruco.CharucoDetector``; its corners are refined again in
the window the markers leave clean (`refine_charuco`); the markers give every corner its
id, so the order needs no rule, and a partly hidden board gives the corners it shows; a view is
measured when at least ``min_corners`` remain and they are not all on one line (their board
points spread by at least half a square across their main direction).
"""

from __future__ import annotations

import functools
import logging
from dataclasses import dataclass, replace

import cv2
import numpy as np
from scipy.ndimage import label as ndimage_label
from scipy.ndimage import maximum_filter
from scipy.special import erf

from ..camera import BoardSpec, CameraIntrinsics, pinhole_points, project
from ..dataset import LEFT_OUT_REASONS
from ..targets import CharucoSpec, Target
from .images import _blank_std, _to_gray_u8
from .order import OrderEvidence, decide_order, order_evidence, right_handed
from .rejections import RejectReason, ViewRejected

log = logging.getLogger(__name__)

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
    left_out : array of int, shape (len(LEFT_OUT_REASONS),), or None
        Corners the detector found but left out of ``corners_px`` (NaN there), by reason in
        the order of `rmc.dataset.LEFT_OUT_REASONS` (ChArUco: `refine_charuco_why`); None:
        none left out.
    """

    corners_px: np.ndarray
    method: str
    order_source: str
    order_margin: float
    colour_agrees: bool | None = None
    left_out: np.ndarray | None = None

    @property
    def left_out_counts(self) -> np.ndarray:
        """``left_out`` with None as zeros, shape (len(LEFT_OUT_REASONS),), int."""
        return np.zeros(len(LEFT_OUT_REASONS), np.int64) if self.left_out is None \
            else np.asarray(self.left_out, dtype=np.int64)

    @property
    def n_detected(self) -> int:
        """Corners the detector found: those given and those it left out."""
        return int(len(self.corner_ids) + self.left_out_counts.sum())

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
    glare_out : array of bool, shape (rows, cols), optional
        Corners left out under a highlight (`fit_junctions` could not put them to its
        accuracy; ``grid_px`` keeps their cornerSubPix positions for the order); None: none.
    """

    grid_px: np.ndarray
    method: str
    evidence: OrderEvidence
    glare_out: np.ndarray | None = None

    def ordered(self, origin_square: str | None) -> CornerDetection:
        """In object-point order for the board's phase (``None``: the prediction alone).

        Raises
        ------
        ViewRejected
            ``ORDER_AMBIGUOUS`` (`rmc.measure.order.decide_order`).
        """
        keep, source, margin, agrees = decide_order(self.evidence, origin_square)
        grid = self.grid_px if keep else self.grid_px[::-1, ::-1]
        corners_px = np.array(grid.reshape(-1, 2))
        left_out = None
        if self.glare_out is not None and self.glare_out.any():
            out = (self.glare_out if keep else self.glare_out[::-1, ::-1]).reshape(-1)
            corners_px[out] = np.nan
            left_out = np.zeros(len(LEFT_OUT_REASONS), np.int64)
            left_out[_GLARE] = int(out.sum())
        corners_px.setflags(write=False)
        return CornerDetection(corners_px, self.method, source, float(margin), agrees, left_out)


#: ``findChessboardCornersSB`` draws from OpenCV's global random generator (``cv::theRNG``), so
#: on one image it returned what the views the process had detected before left in it: one
#: canvas gave a partial grid of 27, 12, 18 or 27 corners on four calls in a row, and a
#: simulated run's measured views changed from one run to the next. Every call starts from
#: this seed: a view's detection depends on the view alone.
_SB_RNG_SEED = 0


def _sb_corners(image: np.ndarray, pattern: tuple[int, int], flags: int):
    """``findChessboardCornersSBWithMeta`` from `_SB_RNG_SEED`: ``(found, corners, meta)``."""
    cv2.setRNGSeed(_SB_RNG_SEED)
    return cv2.findChessboardCornersSBWithMeta(image, pattern, flags=flags)


def _find_sb(gray: np.ndarray, board: BoardSpec, flags: int) -> np.ndarray | None:
    cv2.setRNGSeed(_SB_RNG_SEED)
    ok, c = cv2.findChessboardCornersSB(gray, (board.cols, board.rows), flags=flags)
    return c.reshape(-1, 2).astype(np.float64) if ok else None


def _find_classic(gray: np.ndarray, board: BoardSpec) -> np.ndarray | None:
    ok, c = cv2.findChessboardCorners(gray, (board.cols, board.rows), flags=_CLASSIC_FLAGS)
    return c.reshape(-1, 2).astype(np.float64) if ok else None


_PLACEMENT_ROUNDS = 4           # of refining a partial grid's placed corners (`_choose_placement`)
_RECTIFIED_MARGIN_SQUARES = 2   # canvas around the inner corners: the outer squares, the
                                # plate's border and some slack for the prediction's error


def _find_rectified(gray: np.ndarray, board: BoardSpec, uv_pred: np.ndarray | None
                    ) -> tuple[np.ndarray | None, Completion | None]:
    """The whole grid found on a fronto-parallel canvas of the predicted board region.

    The image is warped by the homography from the canvas (the board plane, ``p`` px a square,
    ``p`` the predicted spacing clipped to 16..32) to the predicted corners, the SB detector runs
    on the canvas and its corners are mapped back, px in the full image, shape (n, 2) in the
    detector's order. A steep view that defeats the detector on the image (squares sheared to
    a few pixels across) is square here; a prediction off by more than about a square or
    partly outside the image gives None. A board the canvas shows only in part, on the
    predicted lattice, is completed from the homography of the corners found
    (`_complete_on_canvas`): the corners in object-point order and which of them were missing.
    """
    if uv_pred is None or not np.all(np.isfinite(uv_pred)):
        return None, None
    H, W = gray.shape
    if (uv_pred.min(axis=0) < 0).any() or (uv_pred.max(axis=0) > (W - 1, H - 1)).any():
        return None, None  # a board predicted partly outside the frame: the other passes say so
    spacing = float(np.median(_neighbour_distance_px(uv_pred.reshape(board.rows, board.cols,
                                                                        2))))
    p = float(np.clip(np.round(spacing), 16, 32))
    m = _RECTIFIED_MARGIN_SQUARES
    X_canvas = (board.object_points()[:, :2] / board.square_m + m) * p
    H_img_canvas, _ = cv2.findHomography(X_canvas.astype(np.float32),
                                         uv_pred.astype(np.float32), 0)
    if H_img_canvas is None:
        return None, None
    size = (int((board.cols - 1 + 2 * m) * p), int((board.rows - 1 + 2 * m) * p))
    canvas = cv2.warpPerspective(gray, H_img_canvas, size,
                                 flags=cv2.INTER_LINEAR | cv2.WARP_INVERSE_MAP,
                                 borderMode=cv2.BORDER_REPLICATE)
    c = _find_sb(canvas, board, _SB_FLAGS)
    if c is not None:
        return cv2.perspectiveTransform(c.reshape(-1, 1, 2), H_img_canvas).reshape(-1, 2), None
    return _complete_on_canvas(canvas, board, p, H_img_canvas)


@dataclass(frozen=True)
class Completion:
    """A grid the canvas showed only in part, completed (`_complete_on_canvas`).

    Attributes
    ----------
    missing : array of bool, shape (n_corners,)
        In object-point order: the corners SB did not find (placed by the homography).
    detail : str
        What was found, for the rejection when a missing corner is not a junction.
    placements : tuple of (corners_px (n_corners, 2), missing (n_corners,) bool)
        Every placement of the corners found on the board (labels shifted by whole squares),
        the prediction's nearest first; `_choose_placement` picks one from the image.
    """

    missing: np.ndarray
    detail: str
    placements: tuple[tuple[np.ndarray, np.ndarray], ...] = ()


def _complete_on_canvas(canvas: np.ndarray, board: BoardSpec, p: float,
                        H_img_canvas: np.ndarray) -> tuple[np.ndarray | None, Completion | None]:
    """A board the canvas shows only in part, completed before the costly whole-image passes.

    SB with ``CALIB_CB_LARGER`` returns any grid of at least 3x3 corners. When its corners lie
    on the predicted lattice (within a quarter square after their common offset, less than
    half a square, is taken out) and it has fewer corners than the board, the missing ones lie
    where the board must be: the arm hides them, or a highlight washes them out, or SB's grid
    stopped short (the canvas cut its outer squares). The lattice gives the corners' labels
    only up to whole squares: a prediction more than half a square off (the nominal model of a
    wrist camera is off by a square and more) shifts them all. So every shift that keeps the
    corners found on the board is a placement: the homography of the corners found (board points to
    image) places the missing ones, px, all in object-point order, and `_choose_placement`
    keeps the one whose placed corners the image confirms. `locate_chessboard` then refines
    and checks them as any other corner, and rejects the view as ``INCOMPLETE_CORNERS`` when
    one is not a junction (hidden) and not left out under glare. (None, None): no such partial
    grid.
    """
    ok, c, meta = _sb_corners(canvas, (3, 3), _SB_FLAGS | cv2.CALIB_CB_LARGER)
    if not ok or c is None or len(c) >= board.n_corners:
        return None, None
    lattice = c.reshape(-1, 2) / p - _RECTIFIED_MARGIN_SQUARES  # board squares, 0..cols-1
    # the prediction may be off by a fraction of a square as a whole: take that out first
    offset = np.median(lattice - np.round(lattice), axis=0)
    lattice = lattice - offset
    if np.abs(lattice - np.round(lattice)).max() >= 0.25:
        return None, None
    ij0 = np.round(lattice).astype(int)
    lo = -ij0.min(axis=0)
    hi = np.array([board.cols - 1, board.rows - 1]) - ij0.max(axis=0)
    if (lo > hi).any():
        return None, None
    shifts = sorted(((dx, dy) for dx in range(lo[0], hi[0] + 1) for dy in range(lo[1], hi[1] + 1)),
                    key=lambda d: (abs(d[0]) + abs(d[1]), d))
    found_img = cv2.perspectiveTransform(c.reshape(-1, 1, 2), H_img_canvas).reshape(-1, 2)
    X = board.object_points()[:, :2].astype(np.float32)
    placements = []
    for d in shifts:
        ij = ij0 + np.array(d)
        H_img_board, _ = cv2.findHomography((ij * board.square_m).astype(np.float32),
                                            found_img.astype(np.float32), 0)
        if H_img_board is None:
            continue
        corners = cv2.perspectiveTransform(X.reshape(-1, 1, 2), H_img_board).reshape(-1, 2)
        idx = ij[:, 1] * board.cols + ij[:, 0]
        corners[idx] = found_img
        missing = np.ones(board.n_corners, bool)
        missing[idx] = False
        placements.append((corners.astype(np.float64), missing))
    if not placements:
        return None, None
    corners, missing = placements[0]
    return corners, Completion(
        missing, f"{len(c)} of {board.n_corners} corners found where the nominal prediction "
        "puts the board (occluded?)", tuple(placements))


def _choose_placement(gray: np.ndarray, board: BoardSpec, completion: Completion,
                      max_window_px: int) -> tuple[np.ndarray, Completion]:
    """The placement of a partial grid (`_complete_on_canvas`) that the image confirms.

    A placement is scored by how many of the corners it places are X-junctions of the board
    (`junction_check`); at the wrong shift they fall on the plate's margin or beyond it.
    Where the best score is shared, the lit corners the junction model puts (`_refine_glare`)
    decide; a placement still shared leaves the corners' labels unknown, and the view is
    rejected (``INCOMPLETE_CORNERS``) rather than measured a square off.

    Returns
    -------
    corners_px : array, shape (n_corners, 2)
        Object-point order, px: the placed corners refined (cornerSubPix) and placed again
        from those confirmed, up to `_PLACEMENT_ROUNDS` times.
    completion : Completion
        With ``missing`` of the placement chosen.

    Raises
    ------
    ViewRejected
        ``INCOMPLETE_CORNERS`` when two placements are equally confirmed.
    """
    shape = (board.rows, board.cols)

    def grow(corners: np.ndarray, missing: np.ndarray):
        """The placed corners refined and placed again (``grid`` (rows, cols, 2)), which of
        them are confirmed junctions (``ok``), the missing ones and the windows."""
        grid, miss = np.array(corners.reshape(shape + (2,))), missing.reshape(shape)
        half_win = _subpix_windows(grid, max_window_px)
        ok = np.zeros(shape, bool)
        # placed by the homography of a few corners, the far ones of a steep view are off by
        # pixels: refined, checked, and placed again from every corner confirmed so far
        for _ in range(_PLACEMENT_ROUNDS):
            todo = miss & ~ok
            start = _homography_starts(grid, board, ~miss | ok)
            grid[todo] = _refine_subpix(gray, start[todo], half_win.reshape(shape)[todo])
            new = todo & junction_check(gray, grid)[0]
            if not new.any():
                break
            ok |= new
        return grid, ok, miss, half_win

    grown = [grow(*p) for p in completion.placements]
    score = np.array([int((ok & miss).sum()) for _, ok, miss, _ in grown])
    best = list(np.flatnonzero(score == score.max()))
    if len(best) > 1:  # the lit corners the junction model puts decide between these
        lit = np.array([int((_refine_glare(gray, grid, hw, only=miss & ~ok)[1] & miss).sum())
                        for grid, ok, miss, hw in (grown[k] for k in best)])
        best = [k for k, n in zip(best, lit) if n == lit.max()]
    if len(best) > 1:
        raise ViewRejected(RejectReason.INCOMPLETE_CORNERS,
                           f"{completion.detail}; where they lie on the board is ambiguous: "
                           f"{len(best)} placements a whole square apart fit the image alike")
    missing = completion.placements[best[0]][1]
    return grown[best[0]][0].reshape(-1, 2), replace(completion, missing=missing)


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


SUBPIX_SMOOTH_MAX_PX = 1.5   # Gaussian sigma of the image cornerSubPix refines on, at most


def subpix_smoothing_px(half_win: np.ndarray) -> np.ndarray:
    """The Gaussian sigma the image is smoothed with before ``cornerSubPix`` in a window of
    half size ``half_win`` (px): a quarter of it, in steps of 0.5 px, at most 1.5 px.

    An X-junction of two straight edges is point-symmetric about the junction, so is its
    Gaussian blur, and the blurred saddle stays on the junction; but the smoothed gradients
    spread over several pixels instead of one or two, which removes most of cornerSubPix's
    pixel locking and averages the noise. On 30 views of the default run the corners' median
    error against the true projection went from 0.037 to 0.010 px and the worst pose from
    0.23 to 0.04 mm (sigma 1.5); on sharp views without MSAA at 2 m from 0.038 to 0.011 px.
    """
    return np.minimum(np.floor(np.asarray(half_win) / 2) / 2, SUBPIX_SMOOTH_MAX_PX)


def _refine_subpix(gray: np.ndarray, corners_px: np.ndarray, half_win: np.ndarray) -> np.ndarray:
    """The corners (k, 2) refined by ``cornerSubPix`` in their half windows (k,), px; a corner
    outside the image (a partial grid's placement may put one beyond the frame) is returned as
    it is, for the border and junction checks to judge."""
    out = corners_px.astype(np.float32).copy()
    sigma = subpix_smoothing_px(half_win)
    smoothed: dict[float, np.ndarray] = {}
    H, W = gray.shape[:2]
    with np.errstate(invalid="ignore"):
        fits = np.all(np.isfinite(out), axis=1) & (out[:, 0] >= 0) & (out[:, 1] >= 0) \
            & (out[:, 0] <= W - 1) & (out[:, 1] <= H - 1)
    for w in np.unique(half_win[fits]):
        sel = fits & (half_win == w)
        s = float(sigma[sel][0])
        if s not in smoothed:
            smoothed[s] = gray if s == 0 else cv2.GaussianBlur(gray, (0, 0), s)
        pts = out[sel].reshape(-1, 1, 2)
        out[sel] = cv2.cornerSubPix(smoothed[s], pts, (int(w), int(w)), (-1, -1),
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
    ok, c, meta = _sb_corners(small, (3, 3), _SB_FLAGS | cv2.CALIB_CB_LARGER)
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


def _homography_starts(grid: np.ndarray, board: BoardSpec, ok: np.ndarray) -> np.ndarray:
    """The grid (rows, cols, 2) with its corners ``~ok`` where the homography of the ``ok``
    ones puts them (unchanged without one)."""
    X = board.object_points()[:, :2].astype(np.float32)  # labels of the detected grid positions
    flat, good = grid.reshape(-1, 2), ok.reshape(-1)
    H_img_board, _ = cv2.findHomography(X[good], flat[good].astype(np.float32), 0)
    if H_img_board is None:
        return grid
    out = flat.copy()
    out[~good] = cv2.perspectiveTransform(X[~good].reshape(-1, 1, 2), H_img_board).reshape(-1, 2)
    return out.reshape(grid.shape)


def _rerefine_from(gray: np.ndarray, grid: np.ndarray, start: np.ndarray, ok: np.ndarray,
                   half_win: np.ndarray) -> np.ndarray:
    """The grid with its corners ``~ok`` refined again by cornerSubPix from ``start`` (rows,
    cols, 2; `_homography_starts`)."""
    start, bad = start.reshape(-1, 2), ~ok.reshape(-1)
    out = grid.reshape(-1, 2).copy()
    out[bad] = _refine_subpix(gray, start[bad], half_win[bad])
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
    corners, tag, completion = None, "", None
    if method == "sb_accuracy":
        corners, tag = _find_sb(gray, board, sb_flags | cv2.CALIB_CB_ACCURACY), "sb-accuracy"
    else:
        (corners, completion), tag = _find_rectified(gray, board, uv_pred), "rectified"
        if completion is not None and check_junctions:
            corners, completion = _choose_placement(gray, board, completion, max_window_px)
        for tag, img, find in () if corners is not None else (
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

    grid0 = corners.reshape(board.rows, board.cols, 2)
    grid = right_handed(grid0)
    missing = None
    if completion is not None:
        if not check_junctions:
            raise ViewRejected(RejectReason.INCOMPLETE_CORNERS, completion.detail)
        missing = completion.missing.reshape(board.rows, board.cols)
        missing = missing if grid is grid0 else missing[::-1]
        tag += "-completed"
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
    glare_ok = glare_out = np.zeros(grid.shape[:2], bool)
    if missing is not None:
        # a missing corner that is no junction and has no highlight near it is hidden (the
        # arm): rejected at once, as before the completion
        ok, _ = junction_check(gray, grid)
        lost = missing & ~ok
        if lost.any() and not _highlight_near(gray, grid, lost).all():
            raise ViewRejected(RejectReason.INCOMPLETE_CORNERS, completion.detail)
    if method == "coarse_to_fine":
        grid, glare_ok, glare_out = _refine_glare(gray, grid, half_win)
    if check_junctions:
        ok, rel = junction_check(gray, grid)
        # a lit corner the junction model fitted is a junction (its contrast and residual
        # say so); one it could not put is left out, not a hidden corner
        ok |= glare_ok | glare_out
        if not ok.all() and ok.sum() >= 4 and method == "coarse_to_fine":
            # a corner that cornerSubPix left off its junction (a coarse start too far for its
            # window, or a highlight's flank): refine again from where the other corners'
            # homography puts it, a lit one with the junction model
            start = _homography_starts(grid, board, ok)
            grid = _rerefine_from(gray, grid, start, ok, half_win)
            ok, rel = junction_check(gray, grid)
            lost = ~ok & ~glare_ok & ~glare_out
            if lost.any():
                fitted, again_ok, again_out = _refine_glare(
                    gray, np.where(lost[..., None], start, grid), half_win, only=lost)
                grid = np.where(again_ok[..., None], fitted, grid)
                glare_ok, glare_out = glare_ok | again_ok, glare_out | again_out
            ok |= glare_ok | glare_out
        if missing is not None and (missing & ~ok).any():
            raise ViewRejected(RejectReason.INCOMPLETE_CORNERS, completion.detail)
        if not ok.all():
            worst = np.nanmin(rel) if np.isfinite(rel).any() else float("nan")
            raise ViewRejected(RejectReason.CORNERS_HIDDEN,
                               f"{int((~ok).sum())} of {board.n_corners} corners are not a clear "
                               f"chessboard junction (weakest at {worst:.2f} of the board's "
                               "contrast)")
    if glare_ok.any():
        tag += "+glare"
    grid.setflags(write=False)
    if glare_out.any():
        log.info("%d corners under a highlight left out (saturated or too uncertain there)",
                 int(glare_out.sum()))
    return GridCandidate(grid, tag, order_evidence(gray, grid, board, uv_pred, order_ratio_max),
                         glare_out if glare_out.any() else None)


# ----------------------------------------------------------------------------- glare
SATURATION_U8 = 255.0           # grey level of a clipped pixel in an 8-bit view
GLARE_SUSPECT_SHARE = 0.015     # of the contrast: a black square brighter than the board's
                                # black by this much marks its corners as lit (the mean of 9
                                # samples; on a ChArUco board the median of ~100 pixels, whose
                                # noise allows a third of it: `_CHARUCO_GLARE_SHARE`)
_CHARUCO_GLARE_SHARE = 0.005
_JUNCTION_PARAMS = 14           # q (2), the two edge angles, log blur, 3 contrast, 6 background
_JUNCTION_ITERS = 10
_JUNCTION_STEP_PX = 1e-3        # a fit whose junction moves less than this has converged
_JUNCTION_MAX_HALF_PX = 10      # the model's window: the quadratic background holds there
_JUNCTION_MAX_SIGMA_PX = 0.03   # a corner the fit puts less precisely than this is left out
_JUNCTION_MAX_RMS = 0.1         # of the contrast: a worse fit is no X-junction (the arm)
_JUNCTION_MIN_CONTRAST = 0.5    # of the board's: less is not this board's junction
_JUNCTION_CORE = 0.4            # of the window: the censored share there says "saturated"
_GLARE_WASHED_OUT = 0.5         # of the contrast: black squares this bright are washed out
_GLARE_STRONG = 0.1             # of the contrast: a corner this lit makes its neighbours lit
_GLARE_BLACK_SATURATED = 5.0    # grey levels: a black square's samples this near 255 are a
                                # highlight's core (when the print's white itself clips)
_SQRT_2_PI = np.sqrt(2.0 / np.pi)


@dataclass(frozen=True)
class JunctionFit:
    """`fit_junctions`: per corner, shapes (k, ...).

    Attributes
    ----------
    corners_px : array, shape (k, 2)
        The fitted junctions ``q``, px (the start where the fit failed).
    sigma_px : array, shape (k,)
        Standard deviation of ``q`` along its least certain axis (Gauss-Newton, from the fit's
        own residual), px.
    rms : array, shape (k,)
        Residual RMS over the pixels used (grey levels).
    contrast : array, shape (k,)
        The fitted half contrast ``C`` at the junction (signed: + where the square between the
        two edges' positive sides is bright), grey levels.
    censored_core : array, shape (k,)
        Share of the pixels within `_JUNCTION_CORE` of the window that are saturated.
    converged : array of bool, shape (k,)
        The fit ended inside its window (moved less than 2 px, blur below 3 px).
    """

    corners_px: np.ndarray
    sigma_px: np.ndarray
    rms: np.ndarray
    contrast: np.ndarray
    censored_core: np.ndarray
    converged: np.ndarray


def fit_junctions(gray: np.ndarray, corners_px: np.ndarray, e_a: np.ndarray, e_b: np.ndarray,
                  half_px: np.ndarray, saturation: float = SATURATION_U8) -> JunctionFit:
    """X-junctions fitted with an additive background, saturated pixels censored.

    Model of the grey level at pixel ``p`` in a disc of radius ``w_k`` around the start ``q0``:

        m(p) = B(p) + (C + c_x x + c_y y) E(s_1) E(s_2),   E(s) = erf(s / (sqrt(2) sigma)),

    ``s_i = n_i . (p - q)`` the signed distances to the two edges through the junction ``q``
    (normals ``n_i = (-sin a_i, cos a_i)``), ``sigma`` the blur (pixel area and optics),
    ``x, y = (p - q0) / w`` and ``B`` a quadratic in them: a highlight is a smooth field added
    to the print, which moves cornerSubPix's gradient-orthogonal point by about the field's
    gradient over the junction's second derivative, and a veil that also scales the contrast
    is the linear ``c_x, c_y``. A pixel at ``saturation`` only says ``m(p) >= saturation``:
    it adds ``(m - saturation)^2`` when the model is below it and nothing otherwise (Tobit),
    so the clipped white squares are not read as data. Levenberg-Marquardt over the 14
    parameters, vectorised over the corners, started from ``q0``, the edges along the grid
    axes ``e_a``, ``e_b`` and the linear parameters solved by least squares.

    The blurred X-junction is point-symmetric about ``q`` whatever the angle of its edges, and
    so is the model; where the product of the two erfs differs from it (edges far from
    perpendicular) the residual is symmetric and does not move ``q``.

    Parameters
    ----------
    gray : array, shape (H, W), uint8
    corners_px : array, shape (k, 2)
        Starts ``q0``, px.
    e_a, e_b : array, shape (k, 2)
        The directions of the two edges (any length), px.
    half_px : array of int, shape (k,)
        Radius ``w`` of each window, px.
    saturation : float
        Grey level of a clipped pixel.

    Returns
    -------
    JunctionFit
    """
    k = len(corners_px)
    q0 = np.asarray(corners_px, dtype=np.float64)
    half = np.broadcast_to(np.asarray(half_px, dtype=np.int64), (k,))
    R = int(half.max())
    d = np.arange(-R, R + 1)
    du, dv = (a.reshape(-1) for a in np.meshgrid(d, d))
    disc = du ** 2 + dv ** 2 <= R ** 2
    du, dv = du[disc][None], dv[disc][None]
    base = np.rint(q0).astype(np.int64)
    rows, cols = gray.shape
    pu = np.clip(base[:, :1] + du, 0, cols - 1)
    pv = np.clip(base[:, 1:] + dv, 0, rows - 1)
    r2 = du ** 2 + dv ** 2
    win = r2 <= half[:, None] ** 2
    core = win & (r2 <= (_JUNCTION_CORE * half[:, None]) ** 2)
    return _junction_lm(gray[pv, pu].astype(np.float64), pu - q0[:, :1], pv - q0[:, 1:], win,
                        core, q0, e_a, e_b, half.astype(np.float64), saturation)


def _junction_lm(v: np.ndarray, x0: np.ndarray, y0: np.ndarray, win: np.ndarray,
                 core: np.ndarray, q0: np.ndarray, e_a: np.ndarray, e_b: np.ndarray,
                 scale: np.ndarray, saturation: float) -> JunctionFit:
    """`fit_junctions` on given pixels: grey levels ``v`` (k, P) at offsets ``x0, y0`` (k, P)
    px from the starts ``q0`` (k, 2), those fitted ``win`` (k, P) bool and the core ``core``
    (k, P) bool of each window, the edge directions ``e_a, e_b`` (k, 2) and the background's
    length scale ``scale`` (k,) px."""
    k = len(q0)
    # the pixels fitted first in each row, the rest cut off: fewer columns to evaluate
    order = np.argsort(~win, axis=1, kind="stable")[:, :max(int(win.sum(axis=1).max()), 1)]
    v, x0, y0, win, core = (np.take_along_axis(a, order, axis=1)
                            for a in (v, x0, y0, win, core))
    cens = v >= saturation - 0.5
    xn, yn = x0 / scale[:, None], y0 / scale[:, None]
    th = np.zeros((k, _JUNCTION_PARAMS))
    th[:, 2] = np.arctan2(e_a[:, 1], e_a[:, 0])
    th[:, 3] = np.arctan2(e_b[:, 1], e_b[:, 0])
    th[:, 4] = np.log(0.8)
    ones = np.ones_like(xn)
    B = np.stack([ones, xn, yn, xn * xn, xn * yn, yn * yn], axis=-1)  # (k, P, 6)

    def evaluate(th, s):
        """Residuals (j, P), Jacobian (j, P, 14), pixels counted (j, P) and the linear
        columns (j, P, 9) of the corners ``s`` (j,) at parameters ``th`` (j, 14)."""
        qx, qy, a1, a2, ls = (th[:, i:i + 1] for i in range(5))
        inv = np.exp(-np.clip(ls, -3.0, 3.0))          # blur 0.05..20 px
        X, Y = x0[s] - qx, y0[s] - qy
        c1, s1_, c2, s2_ = np.cos(a1), np.sin(a1), np.cos(a2), np.sin(a2)
        t1, t2 = (c1 * Y - s1_ * X) * inv, (c2 * Y - s2_ * X) * inv   # distances / sigma
        E1, E2 = erf(t1 * np.sqrt(0.5)), erf(t2 * np.sqrt(0.5))
        h1 = _SQRT_2_PI * np.exp(-0.5 * t1 * t1)               # dE/dt
        h2 = _SQRT_2_PI * np.exp(-0.5 * t2 * t2)
        g1, g2 = h1 * inv, h2 * inv                             # dE/ds
        P = E1 * E2
        xs, ys = xn[s], yn[s]
        Ct = th[:, 5:6] + th[:, 6:7] * xs + th[:, 7:8] * ys
        m = Ct * P + (B[s] @ th[:, 8:, None])[..., 0]
        J = np.empty(m.shape + (_JUNCTION_PARAMS,))
        g1E2, g2E1 = Ct * g1 * E2, Ct * g2 * E1
        J[..., 0] = g1E2 * s1_ + g2E1 * s2_
        J[..., 1] = -(g1E2 * c1 + g2E1 * c2)
        J[..., 2] = -g1E2 * (c1 * X + s1_ * Y)
        J[..., 3] = -g2E1 * (c2 * X + s2_ * Y)
        J[..., 4] = -Ct * (t1 * h1 * E2 + t2 * h2 * E1)
        J[..., 5], J[..., 6], J[..., 7] = P, xs * P, ys * P
        J[..., 8:] = B[s]
        # a saturated pixel counts only while the model lies below the saturation level
        act = win[s] & (~cens[s] | (m < saturation))
        r = np.where(act, m - v[s], 0.0)
        return r, J * act[..., None], act, J[..., 5:]

    every = np.arange(k)
    _, _, _, L = evaluate(th, every)
    LT = (L * (win & ~cens)[..., None]).transpose(0, 2, 1)
    th[:, 5:] = np.linalg.solve(LT @ L + 1e-9 * np.eye(L.shape[-1]), LT @ v[..., None])[..., 0]
    r, J, act, _ = evaluate(th, every)
    cost = (r ** 2).sum(axis=1)
    lam = np.full(k, 1e-3)
    eye = np.eye(_JUNCTION_PARAMS)
    live = np.ones(k, bool)
    for _ in range(_JUNCTION_ITERS):
        s = np.flatnonzero(live)
        if not s.size:
            break
        JT = J[s].transpose(0, 2, 1)
        JTJ = JT @ J[s]
        diag = np.einsum("kii->ki", JTJ)[:, :, None] * eye
        step = -np.linalg.solve(JTJ + lam[s, None, None] * (diag + 1e-9 * eye),
                                JT @ r[s, :, None])[..., 0]
        r_new, J_new, act_new, _ = evaluate(th[s] + step, s)
        c_new = (r_new ** 2).sum(axis=1)
        better = c_new < cost[s]
        b = s[better]
        th[b] += step[better]
        r[b], J[b], act[b], cost[b] = r_new[better], J_new[better], act_new[better], \
            c_new[better]
        lam[s] = np.where(better, lam[s] * 0.3, lam[s] * 10.0)
        # a corner whose junction no longer moves is done
        live[b[np.abs(step[better, :2]).max(axis=1) < _JUNCTION_STEP_PX]] = False
    n = act.sum(axis=1)
    s2 = cost / np.maximum(n - _JUNCTION_PARAMS, 1)
    JTJ = J.transpose(0, 2, 1) @ J
    with np.errstate(invalid="ignore"):
        cov_q = np.linalg.pinv(JTJ)[:, :2, :2] * s2[:, None, None]
    sigma = np.sqrt(np.clip(np.linalg.eigvalsh(cov_q)[:, -1], 0, None))
    q = q0 + th[:, :2]
    converged = (np.linalg.norm(th[:, :2], axis=1) < 2.0) & (np.exp(th[:, 4]) < 3.0) \
        & np.isfinite(q).all(axis=1) & np.isfinite(sigma)
    q[~converged] = q0[~converged]
    with np.errstate(invalid="ignore"):
        censored_core = (cens & core).sum(axis=1) / np.maximum(core.sum(axis=1), 1)
    return JunctionFit(q, sigma, np.sqrt(s2), th[:, 5], censored_core, converged)


def _grid_axes(grid: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Half the vectors between each corner's neighbours along the columns and the rows of a
    (rows, cols, 2) grid (reflected at its border), shapes (rows, cols, 2) each, px."""
    pad = np.pad(grid, ((1, 1), (1, 1), (0, 0)), mode="reflect", reflect_type="odd")
    return (pad[1:-1, 2:] - pad[1:-1, :-2]) / 2, (pad[2:, 1:-1] - pad[:-2, 1:-1]) / 2


def glare_levels(gray: np.ndarray, grid: np.ndarray) -> tuple[np.ndarray, np.ndarray, float]:
    """How much brighter than the board's black each corner's black squares are, as a share of
    the contrast, shape (rows, cols) (0 where nothing is sampled); the brightest of each
    corner's black-square samples, grey levels (rows, cols) (NaN where none); and the board's
    white level (the median white sample; NaN when too little is sampled).

    The four squares around each corner are sampled at their centres (``u +- e_c/2 +- e_r/2``,
    the mean of 9 points over a third of the square) and halfway from there to the corner (9
    points over a sixth). The excess is the largest over the black squares' samples above the
    board's black level (the low decile of the black samples: a highlight only adds light, and
    may cover half the board), over the contrast (to the median white sample). A highlight
    adds to black and white alike, and the black squares show it where the white ones clip;
    the scene's light scales the white squares and hardly the black ones, and white squares
    saturated all over the board keep their junctions point-symmetric (cornerSubPix stays
    right there).
    """
    e_c, e_r = _grid_axes(grid)
    t = np.array([-1, 0, 1]) / 6.0
    o = np.stack(np.meshgrid(t, t), axis=-1).reshape(-1, 2)          # (9, 2) of a square
    sq = np.array([[1, 1], [-1, 1], [-1, -1], [1, -1]]) / 2
    # the squares' centres, and the points halfway to the corner (a small highlight on the
    # junction)
    offs = np.concatenate([((f * sq)[:, None, :] + f * o[None]).reshape(-1, 2)
                           for f in (1.0, 0.5)])                      # (72, 2)
    pts = grid[:, :, None, :] + offs[:, 0, None] * e_c[:, :, None, :] \
        + offs[:, 1, None] * e_r[:, :, None, :]
    vals = _bilinear(gray, pts).reshape(grid.shape[0], grid.shape[1], 2, 4, 9)
    # (rows, cols, 2, 4); NaN where no sample lies in the image (a corner placed beyond it)
    n_in = np.isfinite(vals).sum(axis=-1)
    level = np.where(n_in > 0, np.nansum(vals, axis=-1) / np.maximum(n_in, 1), np.nan)
    if np.isfinite(level).sum() < 8:
        return np.zeros(grid.shape[:2]), np.full(grid.shape[:2], np.nan), float("nan")
    # squares 0 and 2 are one colour, 1 and 3 the other, and the colours alternate from corner
    # to corner: which pair is bright follows from the board's median
    rows, cols = grid.shape[:2]
    parity = np.where(np.add.outer(np.arange(rows), np.arange(cols)) % 2 == 0, 1.0, -1.0)
    c = level[..., 0, :]
    diff = (c[..., 0] + c[..., 2] - c[..., 1] - c[..., 3]) * parity
    sign = 1.0 if np.nanmedian(diff) >= 0 else -1.0
    bright02 = (parity * sign > 0)[..., None, None]
    is_black = np.broadcast_to(np.where(bright02, [False, True, False, True],
                                        [True, False, True, False]), level.shape)
    dark = np.nanquantile(level[is_black], 0.1)
    bright = np.nanmedian(level[~is_black])
    with np.errstate(invalid="ignore"):
        excess = np.where(is_black, (level - dark) / max(abs(bright - dark), 1e-9), -np.inf)
        black_top = np.where(is_black, level, -np.inf).max(axis=(-2, -1))
        return (np.nan_to_num(excess.max(axis=(-2, -1)), nan=0.0, neginf=0.0),
                np.where(np.isfinite(black_top), black_top, np.nan), float(bright))


def _refine_glare(gray: np.ndarray, grid: np.ndarray, half_win: np.ndarray,
                  only: np.ndarray | None = None
                  ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The grid (rows, cols, 2) with its lit corners put by `fit_junctions`, and which of
    them it put (``ok``) and which it could not put to its accuracy but lie under a highlight
    (``out``: left out), shapes (rows, cols) bool each.

    The lit corners are those `glare_levels` puts above `GLARE_SUSPECT_SHARE` and the
    neighbours of those above `_GLARE_STRONG`. A fit is taken when it converged, its ``q`` is
    certain to `_JUNCTION_MAX_SIGMA_PX`, its contrast is at least half the board's and of the
    sign the corner's place gives, and its residual RMS is at most a tenth of the board's
    contrast (an edge of the arm across the window is not a smooth background). A lit corner
    without a taken fit keeps its cornerSubPix position and is left out (``out``) when
    saturated pixels lie within `_JUNCTION_CORE` of its window, or its black squares are washed
    out to half the contrast (a veil that scales the print's contrast down without clipping
    it), with a highlight near it (`_highlight_near`); where the exposure clips the print's
    white everywhere, `_highlight_near` alone decides. Any other goes on to the junction check
    as any corner. ``only`` (rows, cols) bool: fit those corners alone.
    """
    excess, black_top, white = glare_levels(gray, grid)
    # and the neighbours of a strongly lit corner: its highlight's flank may reach their
    # junctions past their black squares
    suspect = (excess > GLARE_SUSPECT_SHARE) | maximum_filter(
        excess > _GLARE_STRONG, size=3, mode="constant")
    if only is not None:
        suspect &= only
    none = np.zeros(grid.shape[:2], bool)
    if not suspect.any():
        return grid, none, none
    e_c, e_r = _grid_axes(grid)
    hw = np.minimum(half_win.reshape(grid.shape[:2]), _JUNCTION_MAX_HALF_PX)
    fit = fit_junctions(gray, grid[suspect], e_c[suspect], e_r[suspect], hw[suspect])
    # the board's half contrast and sign, from the fits of the corners the light left clean
    rows, cols = grid.shape[:2]
    parity = np.where(np.add.outer(np.arange(rows), np.arange(cols)) % 2 == 0, 1.0, -1.0)
    signed = fit.contrast * parity[suspect]
    clean = fit.converged & (fit.censored_core == 0)
    ref = np.median(signed[clean]) if clean.sum() >= 3 else np.median(signed[fit.converged]) \
        if fit.converged.any() else np.nan
    with np.errstate(invalid="ignore"):
        good = fit.converged & (fit.sigma_px <= _JUNCTION_MAX_SIGMA_PX) \
            & (signed * np.sign(ref) >= _JUNCTION_MIN_CONTRAST * abs(ref)) \
            & (fit.rms <= _JUNCTION_MAX_RMS * 2 * abs(ref))
    out_grid = np.array(grid)
    ok, out = none.copy(), none.copy()
    idx = np.argwhere(suspect)
    out_grid[suspect] = np.where(good[:, None], fit.corners_px, grid[suspect])
    ok[tuple(idx[good].T)] = True
    near = _highlight_near(gray, grid, suspect, (excess, black_top, white))
    if _white_clips(white):     # saturation near a corner is no evidence there
        saturated, washed = near, False
    else:                       # saturated at the junction, or washed out by a veil
        saturated, washed = fit.censored_core > 0, (excess[suspect] >= _GLARE_WASHED_OUT) & near
    out[tuple(idx[~good & (saturated | washed)].T)] = True
    return out_grid, ok, out


def _white_clips(white: float) -> bool:
    """Whether the exposure clips the print's white (its level, grey) everywhere."""
    return bool(white >= SATURATION_U8 - 1.0)


def _highlight_near(gray: np.ndarray, grid: np.ndarray, at: np.ndarray,
                    levels: tuple[np.ndarray, np.ndarray, float] | None = None) -> np.ndarray:
    """Whether a highlight lies at or next to the corners ``at`` (rows, cols) bool of a grid
    (rows, cols, 2), shape (n_at,) bool: a saturated pixel within 1.5 grid steps (the arm is
    not saturated). Where the exposure clips the print's white everywhere (`_white_clips`)
    every corner has such pixels, the arm's too; there only black print washed out to
    `_GLARE_WASHED_OUT` of the contrast, or a black square within one step sampled within
    `_GLARE_BLACK_SATURATED` of 255, is a highlight's core (the arm is darker than that), and
    only a core that borders on partly lit print (black above `GLARE_SUSPECT_SHARE`, not
    washed out): white paper where the grid expects print, as at a grid a square off the
    board, is as bright and has no such flank. ``levels``: `glare_levels` of the grid, when
    computed already."""
    excess, black_top, white = glare_levels(gray, grid) if levels is None else levels
    if _white_clips(white):
        with np.errstate(invalid="ignore"):
            core = (np.nan_to_num(black_top, nan=0.0) >= SATURATION_U8 - _GLARE_BLACK_SATURATED) \
                | (excess >= _GLARE_WASHED_OUT)
        # a highlight fades out: a core whose corners all border on unlit print (or the
        # grid's edge) is no highlight but white paper where the grid expects black print, a
        # grid a square off the board's edge, say
        flank = maximum_filter((excess > GLARE_SUSPECT_SHARE) & ~core, size=3, mode="constant")
        label, _ = ndimage_label(core, structure=np.ones((3, 3), bool))
        lit = np.isin(label, np.unique(label[core & flank]))
        return maximum_filter(lit, size=3, mode="constant")[at]
    return _saturated_near(gray, grid[at], 1.5 * np.linalg.norm(_grid_axes(grid)[0][at], axis=1))


def _saturated_near(gray: np.ndarray, uv: np.ndarray, radius_px: np.ndarray) -> np.ndarray:
    """Whether a saturated pixel lies within ``radius_px`` (k,) (a square box) of each point
    ``uv`` (k, 2), shape (k,) bool."""
    rows, cols = gray.shape
    out = np.zeros(len(uv), bool)
    for j, ((u, v), r) in enumerate(zip(np.rint(uv).astype(int), np.ceil(radius_px).astype(int))):
        patch = gray[max(v - r, 0):min(v + r + 1, rows), max(u - r, 0):min(u + r + 1, cols)]
        out[j] = patch.size > 0 and patch.max() >= SATURATION_U8 - 0.5
    return out


_CHARUCO_MIN_WINDOW_PX = 2      # a smaller clean zone: OpenCV's own corner is as good


def refine_charuco(gray: np.ndarray, board: CharucoSpec, ids: np.ndarray,
                   corners_px: np.ndarray, camera: CameraIntrinsics | None = None
                   ) -> np.ndarray:
    """ChArUco corners refined in the window the markers leave clean, then along their edges,
    each kept only where it agrees with the view's plane.

    Around a ChArUco corner only the square ``|x|, |y| <= g``, ``g = (square_m - marker_m) / 2``
    on the board, is free of marker edges. With the view's homography ``H`` (board to image,
    RANSAC over the corners given) and its Jacobian columns ``a = g dH/dx``, ``b = g dH/dy`` at
    the corner, the largest axis-aligned square window inside the parallelogram ``{s a + t b :
    |s|, |t| <= 1}`` has the half size ``w = 1 / max_i (|M_i1| + |M_i2|)``, ``M = [a b]^-1``.
    Corners whose ``floor(w)`` is at least 2 px are refined in it; smaller ones keep OpenCV's
    position. Then each corner is fitted to the two square edges through it with the markers
    masked out (`_masked_corner_fit`: the edges' whole length instead of the few clean pixels
    around the corner), and put by the X-junction model on the pixels clear of the markers
    where that fit takes (`_charuco_junction_fit`; the "edge fit" below is then the model's).

    Which of the two a corner takes is decided by what is in its windows and by the plane
    (`_plane_residual_px`): the board is flat, so its corners, undistorted through ``camera``,
    lie on one homography, fitted robustly to the edge fits. A corner takes its edge fit when
    no foreign pixel (the arm, glare, the plate's edge: `_foreign_pixels`) touched its strips
    and the fit lies within ``max(0.1 px, 5 robust sigma)`` of the plane, else its clean-window
    corner when no foreign pixel is near that window and it lies as near the plane, else it is
    left out (NaN). (Comparing the two fits with each other instead threw good edge fits
    away: a 2-3 px clean window errs by up to 0.23 px at 2 m, which took one view of scenario
    (c) 0.94 mm off; the arm's edge in a strip pulled edge fits by 0.1-1 px.)

    Parameters
    ----------
    gray : array, shape (H, W), uint8
    board : CharucoSpec
    ids : array of int, shape (k,)
    corners_px : array, shape (k, 2)
        OpenCV's corners of those ids, px.
    camera : CameraIntrinsics, optional
        Its distortion is taken out before the plane test (without it: none).

    Returns
    -------
    corners_px : array, shape (k, 2)
        NaN for the corners left out (why: `refine_charuco_why`).
    """
    return refine_charuco_why(gray, board, ids, corners_px, camera)[0]


#: `refine_charuco_why`'s codes: indices into `rmc.dataset.LEFT_OUT_REASONS`
_KEPT, _FOREIGN, _OFF_PLANE = -1, LEFT_OUT_REASONS.index("foreign_pixels"), \
    LEFT_OUT_REASONS.index("off_plane")
_GLARE = LEFT_OUT_REASONS.index("glare")


def refine_charuco_why(gray: np.ndarray, board: CharucoSpec, ids: np.ndarray,
                       corners_px: np.ndarray, camera: CameraIntrinsics | None = None
                       ) -> tuple[np.ndarray, np.ndarray]:
    """`refine_charuco`, and why each corner left out was.

    Returns
    -------
    corners_px : array, shape (k, 2)
        NaN for the corners left out.
    why : array of int, shape (k,)
        -1 for a corner kept; else its reason's index in `rmc.dataset.LEFT_OUT_REASONS`:
        ``foreign_pixels`` when foreign pixels touched both the edge fit's strips and the
        clean window, ``off_plane`` when one of the two was free of them but off the plane.
    """
    k = len(ids)
    X = board.object_points()[ids, :2]
    H, _ = cv2.findHomography(X.astype(np.float32), corners_px.astype(np.float32),
                              cv2.RANSAC, 3.0)
    if H is None:
        return corners_px, np.full(k, _KEPT)
    g = (board.square_m - board.marker_m) / 2
    ph = np.c_[X, np.ones(len(X))] @ H.T
    uv, w = ph[:, :2] / ph[:, 2:], ph[:, 2:]
    a = g * (H[:2, 0] - uv * H[2, 0]) / w  # (k, 2): image step of g along the board x
    b = g * (H[:2, 1] - uv * H[2, 1]) / w
    M = np.linalg.inv(np.stack([a, b], axis=2))
    half = np.floor(1.0 / np.abs(M).sum(axis=2).max(axis=1))
    half = np.where(np.isfinite(half), half, 0).astype(int)
    clean = corners_px.astype(np.float64).copy()
    sel = half >= _CHARUCO_MIN_WINDOW_PX
    if sel.any():
        clean[sel] = _refine_subpix(gray, clean[sel], np.minimum(half[sel], 30))
    # the masks need the board point of every pixel to a fraction of a pixel: through the lens
    # that is a homography of pinhole pixels, each window's undistortion taken as affine
    base = np.rint(clean)
    base_pin, D = _local_pinhole(base, camera)
    H_pin, _ = cv2.findHomography(X, _local_pinhole(clean, camera)[0], cv2.RANSAC, 3.0)
    if H_pin is None:
        return clean, np.full(k, _KEPT)
    fitted, clean_hit, touched, glare_out = _masked_corner_fit(
        gray, board, X, clean, base.astype(int), base_pin, D, H_pin,
        np.where(sel, np.minimum(half, 30), 0))
    r_fit, r_clean = _plane_residual_px(X, fitted, clean, camera)
    fit_ok = (r_fit <= _charuco_plane_tol_px(r_fit)) & ~touched & ~glare_out
    clean_ok = (r_clean <= _charuco_plane_tol_px(r_fit)) & ~clean_hit & ~glare_out
    out = np.where(fit_ok[:, None], fitted, np.where(clean_ok[:, None], clean, np.nan))
    why = np.where(fit_ok | clean_ok, _KEPT, np.where(
        glare_out, _GLARE, np.where(touched & clean_hit, _FOREIGN, _OFF_PLANE)))
    return out, why


def _pinhole(uv: np.ndarray, camera: CameraIntrinsics | None) -> np.ndarray:
    """Pixels (k, 2) undistorted through ``camera`` and mapped back by its ``K`` (a plane's
    points lie on a homography there); unchanged without a camera or distortion."""
    if camera is None:
        return np.asarray(uv, dtype=np.float64)
    return pinhole_points(camera, uv)


def _local_pinhole(uv: np.ndarray, camera: CameraIntrinsics | None
                   ) -> tuple[np.ndarray, np.ndarray]:
    """`_pinhole` of the points (k, 2) and its Jacobian there (k, 2, 2), by central differences
    of 1 px (the undistortion varies by about 1e-4 px/px^2 at k1 = -0.2: 0.15 px at 40 px)."""
    k = len(uv)
    if camera is None or not camera.distorted:
        return np.asarray(uv, dtype=np.float64), np.broadcast_to(np.eye(2), (k, 2, 2))
    e = np.array([[0, 0], [1, 0], [-1, 0], [0, 1], [0, -1]], dtype=np.float64)
    q = _pinhole((uv[:, None, :] + e[None]).reshape(-1, 2), camera).reshape(k, 5, 2)
    D = np.stack([(q[:, 1] - q[:, 2]) / 2, (q[:, 3] - q[:, 4]) / 2], axis=2)
    return q[:, 0], D


_CHARUCO_PLANE_MIN_PX = 0.1     # a corner this far off the view's plane may be pulled off ...
_CHARUCO_PLANE_SIGMAS = 5.0     # ... if it is also this many robust sigmas off


def _charuco_plane_tol_px(r_fit: np.ndarray) -> float:
    return max(_CHARUCO_PLANE_MIN_PX,
               _CHARUCO_PLANE_SIGMAS * 1.4826 * float(np.median(r_fit[np.isfinite(r_fit)])))


def _plane_residual_px(X: np.ndarray, fitted: np.ndarray, clean: np.ndarray,
                       camera: CameraIntrinsics | None) -> tuple[np.ndarray, np.ndarray]:
    """Distances (px, shape (k,) each) of two candidate positions of every corner from the
    homography fitted to the first (board ``X`` (k, 2) m; RANSAC at 0.3 px, then least squares
    on its inliers), on pinhole pixels: each point undistorted through ``camera`` and mapped
    back by its ``K``, where a plane's corners lie exactly on a homography."""
    p_fit, p_clean = _pinhole(fitted, camera), _pinhole(clean, camera)
    Xf = X.astype(np.float64)
    H, inl = cv2.findHomography(Xf, p_fit, cv2.RANSAC, 0.3, maxIters=2000, confidence=0.999)
    if H is None or inl.sum() < 8:
        return np.zeros(len(X)), np.zeros(len(X))  # no plane to test against: keep the fits
    inl = inl.reshape(-1).astype(bool)
    H, _ = cv2.findHomography(Xf[inl], p_fit[inl], 0)

    def dist(p):
        q = np.c_[Xf, np.ones(len(Xf))] @ H.T
        return np.linalg.norm(q[:, :2] / q[:, 2:] - p, axis=1)
    return dist(p_fit), dist(p_clean)


_CHARUCO_FIT_SIGMA_PX = 0.4     # smoothing of the image for the masked fit
_CHARUCO_FIT_STRIP = 0.6        # of the clean half-width g: the strip along each edge used
_CHARUCO_FIT_REACH = 0.8        # of a square: how far along the edges from the corner


def _masked_corner_fit(gray: np.ndarray, board: CharucoSpec, X: np.ndarray,
                       corners_px: np.ndarray, base_px: np.ndarray, base_pin: np.ndarray,
                       D: np.ndarray, H_pin: np.ndarray, clean_half_px: np.ndarray
                       ) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """ChArUco corners from the two square edges through each, with the markers and anything
    that is not the board masked out.

    cornerSubPix's equations, ``sum_i g_i g_i^T (q - p_i) = 0`` over pixels ``p_i`` with
    gradients ``g_i`` (of the image smoothed by 0.4 px), solved over the pixels whose board
    point (through ``H^-1``) lies within ``0.6 g`` of one of the two edges through the corner
    and within 0.8 of a square of it: the edges' whole length, no marker edge (markers start
    ``g`` from the square edges) and, on a white square, no pixel within 2 px of its marker
    (the smoothed gradient of a marker edge 1.4 px beyond the strip pulled corners of a board
    with 4.5 mm of clean paper at 2.4 m by 0.1 px towards it).

    Foreign pixels (the arm, glare, the plate's edge): the four squares around a corner are
    flat black or white wherever they are neither within 2 px of the two edges (in the image:
    the board offset times ``|det J| / |J_other|``, ``J`` the homography's Jacobian) nor, in a
    white square, on or within 2 px of its marker (offsets beyond ``g``). There the smoothed
    image must be within 20 % of the contrast of its square's level (the median of the pixels
    of that colour around the corner); pixels that are not, grown by 3 px (the reach of the
    smoothing and the Sobel kernel), are left out of the fit.

    The board point of pixel ``p`` of corner ``k``'s window is ``H_pin^-1 (base_pin_k + D_k
    (p - base_px_k))``: ``base_px`` (k, 2) int the windows' centres, ``base_pin`` (k, 2) their
    pinhole pixels, ``D`` (k, 2, 2) the undistortion's Jacobian there (`_local_pinhole`),
    ``H_pin`` the board-to-pinhole homography. Vectorised over the corners.

    Returns the corners (k, 2) px (a corner whose normal equations are singular, or that moves
    by more than 2 px, keeps its position); per corner whether a foreign pixel lies within
    ``clean_half_px + 2`` of it (its clean-window corner then cannot be trusted either), shape
    (k,) bool; whether one touched its strips (the edge fit then cannot be trusted: the
    foreign region's edge within 2 px of a square edge is not seen by the test), (k,) bool;
    and whether it is under a highlight that leaves it unmeasurable, (k,) bool. A corner the
    junction model puts (`_charuco_junction_fit`: every corner is tried, and most are put)
    takes that position instead of its edge fit, as one untouched by foreign pixels (a
    highlight is the model's background, and the arm's edge fails its residual test); the
    plane test still judges it, and its clean window stays as trusted as before.
    """
    s, g = board.square_m, (board.square_m - board.marker_m) / 2
    ph = np.c_[X, np.ones(len(X))] @ H_pin.T
    uv, w = ph[:, :2] / ph[:, 2:], ph[:, 2:]
    Dinv = np.linalg.inv(D)
    # image (distorted) pixels per board metre along x and y at each corner, (k, 2) each
    Jx = np.einsum("kij,kj->ki", Dinv, (H_pin[:2, 0] - uv * H_pin[2, 0]) / w)
    Jy = np.einsum("kij,kj->ki", Dinv, (H_pin[:2, 1] - uv * H_pin[2, 1]) / w)
    step = np.abs(np.concatenate([Jx, Jy], axis=1)) * s
    R = int(min(np.ceil(_CHARUCO_FIT_REACH * step.max()), 40))
    img = cv2.GaussianBlur(gray.astype(np.float32), (0, 0), _CHARUCO_FIT_SIGMA_PX)
    gx = cv2.Sobel(img, cv2.CV_32F, 1, 0, ksize=3)
    gy = cv2.Sobel(img, cv2.CV_32F, 0, 1, ksize=3)
    d = np.arange(-R, R + 1)
    du, dv = (a.reshape(1, -1) for a in np.meshgrid(d, d))
    pu, pv = base_px[:, :1] + du, base_px[:, 1:] + dv             # (k, P) pixels
    rows, cols = gray.shape
    inside = (pu >= 1) & (pu < cols - 1) & (pv >= 1) & (pv < rows - 1)
    pu_c, pv_c = np.clip(pu, 0, cols - 1), np.clip(pv, 0, rows - 1)
    # pinhole pixels of the window, then board points: (k, P) each, written out (no einsum:
    # these arrays are the cost of the fit)
    fu, fv = du.astype(np.float64), dv.astype(np.float64)
    xu = base_pin[:, :1] + D[:, 0, :1] * fu + D[:, 0, 1:] * fv
    xv = base_pin[:, 1:] + D[:, 1, :1] * fu + D[:, 1, 1:] * fv
    Hi = np.linalg.inv(H_pin)
    den = Hi[2, 0] * xu + Hi[2, 1] * xv + Hi[2, 2]
    Bs = np.stack([(Hi[0, 0] * xu + Hi[0, 1] * xv + Hi[0, 2]) / den - X[:, :1],
                   (Hi[1, 0] * xu + Hi[1, 1] * xv + Hi[1, 2]) / den - X[:, 1:]], axis=-1)
    B = np.abs(Bs)                                                # board offsets, m
    reach = (np.maximum(B[..., 0], B[..., 1]) <= _CHARUCO_FIT_REACH * s) & inside
    smooth = img[pv_c, pu_c].astype(np.float64)
    foreign, clear = _foreign_pixels(smooth, Bs, Jx, Jy, g, reach)
    m = (np.minimum(B[..., 0], B[..., 1]) <= _CHARUCO_FIT_STRIP * g) & reach & clear
    grown = maximum_filter(foreign.reshape(-1, 2 * R + 1, 2 * R + 1),
                           size=(1, 2 * _FOREIGN_GROW_PX + 1, 2 * _FOREIGN_GROW_PX + 1))
    grown = grown.reshape(foreign.shape)
    touched = (m & grown).any(axis=1)
    # the normal equations over the pixels used only (a fraction of the windows)
    row, col = np.nonzero(m & ~grown)
    u_, v_ = pu_c[row, col], pv_c[row, col]
    Gx, Gy = gx[v_, u_].astype(np.float64), gy[v_, u_].astype(np.float64)
    n = len(X)
    a11, a12, a22 = (np.bincount(row, w, minlength=n) for w in (Gx * Gx, Gx * Gy, Gy * Gy))
    b1 = np.bincount(row, Gx * Gx * u_ + Gx * Gy * v_, minlength=n)
    b2 = np.bincount(row, Gx * Gy * u_ + Gy * Gy * v_, minlength=n)
    det = a11 * a22 - a12 ** 2
    with np.errstate(invalid="ignore", divide="ignore"):
        q = np.stack([(a22 * b1 - a12 * b2) / det, (a11 * b2 - a12 * b1) / det], axis=1)
    keep = ~np.isfinite(q).all(axis=1) | (np.linalg.norm(q - corners_px, axis=1) > 2.0)
    q[keep] = corners_px[keep]
    near = np.maximum(np.abs(du), np.abs(dv)) <= np.asarray(clean_half_px)[:, None] + 2
    clean_hit = (grown & near).any(axis=1)
    model_ok, glare_out = _charuco_junction_fit(gray, smooth, corners_px, pu_c, pv_c, du, dv,
                                                reach, grown, Bs, Jx, Jy, g,
                                                _charuco_a_black(board, X), q)
    touched &= ~model_ok
    return q, clean_hit, touched, glare_out


_GLARE_MARKER_MARGIN_PX = 1.5  # a white square's paper this far from its marker is fitted


def _charuco_a_black(board: CharucoSpec, X: np.ndarray) -> np.ndarray:
    """Whether the squares where both board offsets from each corner ``X`` (k, 2) m have one
    sign (the square at ``+x, +y`` and the one at ``-x, -y``) are black (they hold no
    marker), shape (k,) bool."""
    marked = _marked_squares(board)
    ij = np.rint(np.asarray(X)[:, :2] / board.square_m).astype(int)
    return np.array([(i, j) not in marked for i, j in ij.tolist()], dtype=bool)


@functools.lru_cache(maxsize=8)
def _marked_squares(board: CharucoSpec) -> frozenset:
    """The (column, row) indices of the squares that hold a marker (the white ones)."""
    centres = np.asarray(board.cv_board().getObjPoints(), dtype=np.float64)[:, :, :2].mean(1)
    return frozenset(tuple(ij) for ij in np.floor(centres / board.square_m).astype(int).tolist())


def _charuco_junction_fit(gray: np.ndarray, smooth: np.ndarray, corners_px: np.ndarray,
                          pu: np.ndarray, pv: np.ndarray, du: np.ndarray, dv: np.ndarray,
                          reach: np.ndarray, grown: np.ndarray, Bs: np.ndarray, Jx: np.ndarray,
                          Jy: np.ndarray, g: float, a_black: np.ndarray, q: np.ndarray
                          ) -> tuple[np.ndarray, np.ndarray]:
    """ChArUco corners put by `fit_junctions`'s model (`_junction_lm`) on the pixels of their
    windows (``reach`` (k, P)) within `_JUNCTION_MAX_HALF_PX` that are clear of the markers:
    the black squares' (``a_black`` (k,), from the markers) and, in a white square, the paper
    `_GLARE_MARKER_MARGIN_PX` from its marker (offsets beyond ``g``). ``q`` (k, 2) is
    overwritten where the fit is taken; returns which were (``ok``) and which lit corners
    could not be put but are saturated around the junction or washed out (their black level
    half the contrast up) (``out``: left out), (k,) bool each.

    Every corner is fitted, lit or not: the model of the grey levels is unbiased where the
    edge fit's gradient centroid is not (`_masked_corner_fit`: at 2 m the clean paper between
    a square edge and its marker is 3-4 px, and a strip that narrow, less its 2 px margin to
    the marker, holds two or three pixel rows, which the centroid follows: whole rows of
    corners 0.03-0.08 px off, and a view's corners spread +54 +- 14 ppm about their centre on
    synthetic views, median error 0.029 px; the model: +5 +- 4 ppm and 0.010 px,
    `tests/rmc/test_measure_hard.py`, docs/measurement.md). A fit is taken as on a chessboard
    (`_refine_glare`), the sign of its contrast from ``a_black`` (``E_1 E_2 < 0`` where the
    board offsets ``Bs`` (k, P, 2) have one sign: black there means ``C > 0``); a corner the
    model does not take keeps its edge fit.

    Lit (suspect) corners (as on a chessboard, `_refine_glare`), the only ones that may be
    left out as ``glare``: foreign pixels (`_foreign_pixels`) grown into their window, or
    their black level (the median of the smoothed ``smooth`` (k, P) over their black squares
    2 px from the edges; which are black: ``a_black`` (k,), from the markers) above the
    board's (the low decile over the corners) by `_CHARUCO_GLARE_SHARE` of the contrast (to
    the median over the corners of their windows' 90th percentile: paper and marker bits).
    """
    k = len(corners_px)
    none = np.zeros(k, bool)
    R = _JUNCTION_MAX_HALF_PX
    r2 = (du ** 2 + dv ** 2).reshape(-1)
    sel = r2 <= R * R
    Bs, reach, smooth = Bs[:, sel], reach[:, sel], smooth[:, sel]
    det = np.abs(Jx[:, 0] * Jy[:, 1] - Jx[:, 1] * Jy[:, 0])
    sx = (det / np.linalg.norm(Jy, axis=1))[:, None]
    sy = (det / np.linalg.norm(Jx, axis=1))[:, None]
    ax, ay = np.abs(Bs[..., 0]), np.abs(Bs[..., 1])
    in_black = (np.sign(Bs[..., 0]) * np.sign(Bs[..., 1]) > 0) == a_black[:, None]
    paper = ((g - ax) * sx > _GLARE_MARKER_MARGIN_PX) | ((g - ay) * sy > _GLARE_MARKER_MARGIN_PX)
    use = reach & (in_black | paper)
    flat = np.minimum(ax * sx, ay * sy) > _FOREIGN_EDGE_PX
    dark = _row_median(smooth, flat & in_black & reach, stride=1)
    # the white level: the 90th percentile of each window (paper and the markers' white bits)
    n = reach.sum(axis=1)
    srt = np.sort(np.where(reach, smooth, -np.inf), axis=1)
    top = srt.shape[1] - n + np.floor(0.9 * np.maximum(n - 1, 0)).astype(int)
    bright = np.where(n > 0, np.take_along_axis(srt, top[:, None], axis=1)[:, 0], np.nan)
    known = np.isfinite(dark) & np.isfinite(bright)
    if known.sum() < 3:
        return none, none
    ref_dark, ref_bright = np.quantile(dark[known], 0.1), np.median(bright[known])
    half_c = (ref_bright - ref_dark) / 2
    with np.errstate(invalid="ignore"):
        lit = dark - ref_dark > _CHARUCO_GLARE_SHARE * 2 * half_c
    suspect = grown.any(axis=1) | lit
    v = gray[pv[:, sel], pu[:, sel]].astype(np.float64)
    x0 = pu[:, sel] - corners_px[:, :1]
    y0 = pv[:, sel] - corners_px[:, 1:]
    core = use & (r2[sel] <= (_JUNCTION_CORE * R) ** 2)
    fit = _junction_lm(v, x0, y0, use, core, corners_px, Jx, Jy, np.full(k, float(R)),
                       SATURATION_U8)
    sign = np.where(a_black, 1.0, -1.0)
    with np.errstate(invalid="ignore"):
        good = fit.converged & (fit.sigma_px <= _JUNCTION_MAX_SIGMA_PX) \
            & (fit.contrast * sign >= _JUNCTION_MIN_CONTRAST * half_c) \
            & (fit.rms <= _JUNCTION_MAX_RMS * 2 * half_c)
    out = none.copy()
    with np.errstate(invalid="ignore"):
        if _white_clips(ref_bright):
            # the exposure clips the paper everywhere: only saturated black print says
            # "highlight" (the arm over a corner is no brighter than the paper)
            saturated = ((v >= SATURATION_U8 - 0.5) & in_black & reach).any(axis=1)
            washed = (dark - ref_dark >= _GLARE_WASHED_OUT * 2 * half_c) & saturated
        else:
            saturated = fit.censored_core > 0
            washed = (dark - ref_dark >= _GLARE_WASHED_OUT * 2 * half_c) \
                & (gray[pv, pu] >= SATURATION_U8 - 0.5).any(axis=1)
    out[~good & (saturated | washed) & suspect] = True
    q[good] = fit.corners_px[good]
    return good, out


_FOREIGN_EDGE_PX = 2.0      # pixels nearer the square edges than this are not tested
_FOREIGN_SHARE = 0.2        # of the contrast: farther from its square's level is not the board
_FOREIGN_GROW_PX = 3        # foreign pixels grown by this before they are left out


def _foreign_pixels(v: np.ndarray, Bs: np.ndarray, Jx: np.ndarray, Jy: np.ndarray, g: float,
                    reach: np.ndarray) -> np.ndarray:
    """Which pixels around each corner are not the board (`_masked_corner_fit`), and which are
    clear of the markers by 2 px (in a black square, or on a white square's paper), shapes
    (k, P) bool each, from their smoothed grey levels ``v`` (k, P), signed board offsets ``Bs``
    (k, P, 2) m, the homography's Jacobian columns ``Jx, Jy`` (k, 2) px/m and the clean
    half-width ``g``."""
    det = np.abs(Jx[:, 0] * Jy[:, 1] - Jx[:, 1] * Jy[:, 0])
    # image distance to the edge line x = X_x is |dx| |det J| / |J_y| (and so for y)
    sx = (det / np.linalg.norm(Jy, axis=1))[:, None]
    sy = (det / np.linalg.norm(Jx, axis=1))[:, None]
    ax, ay = np.abs(Bs[..., 0]), np.abs(Bs[..., 1])
    flat = reach & (np.minimum(ax * sx, ay * sy) > _FOREIGN_EDGE_PX)
    quadrant = np.sign(Bs[..., 0]) * np.sign(Bs[..., 1]) > 0      # the two diagonal pairs
    # a white square's marker starts g from both its edges: paper is clear of it by 2 px
    paper = ((g - ax) * sx > _FOREIGN_EDGE_PX) | ((g - ay) * sy > _FOREIGN_EDGE_PX)
    lvl_a = _row_median(v, flat & paper & quadrant)
    lvl_b = _row_median(v, flat & paper & ~quadrant)
    contrast = np.abs(lvl_a - lvl_b)
    a_black = lvl_a < lvl_b
    black = np.where(a_black[:, None], quadrant, ~quadrant)
    level = np.where(quadrant, lvl_a[:, None], lvl_b[:, None])
    tested = flat & (black | paper)
    with np.errstate(invalid="ignore"):
        off = np.abs(v - level) > _FOREIGN_SHARE * contrast[:, None]
    known = np.isfinite(contrast)[:, None]
    return tested & off & known, black | paper | ~known


def _row_median(v: np.ndarray, mask: np.ndarray, stride: int = 3) -> np.ndarray:
    """Per row of ``v`` (k, P) the median of the entries ``mask`` selects, from every
    ``stride``-th column (NaN for a row with none), shape (k,)."""
    v, mask = v[:, ::stride], mask[:, ::stride]
    n = mask.sum(axis=1)
    srt = np.sort(np.where(mask, v, np.inf), axis=1)
    med = np.take_along_axis(srt, np.maximum(n - 1, 0)[:, None] // 2, axis=1)[:, 0]
    return np.where(n > 0, med, np.nan)


@functools.lru_cache(maxsize=8)
def _charuco_detector(board: CharucoSpec):
    return board.cv_board(), cv2.aruco.CharucoDetector(board.cv_board())


def detect_charuco(gray: np.ndarray, board: CharucoSpec, *,
                   min_corners: int = MIN_CORNERS, camera: CameraIntrinsics | None = None
                   ) -> CornerDetection:
    """The ChArUco corners a grey view shows, by OpenCV's corner ids (module docstring).

    ``camera`` (its distortion) makes the plane test of `refine_charuco` exact; the corners it
    leaves out are logged, NaN in ``corners_px`` and counted by reason in ``left_out``.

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
    _check_spread(board, ids, n)
    refined, why = refine_charuco_why(
        gray, board, ids, np.asarray(ch_corners, dtype=np.float64).reshape(-1, 2), camera)
    off = ~np.isfinite(refined).all(axis=1)
    if off.any():
        log.info("ChArUco corners %s off the view's plane (arm, glare or an edge in their "
                 "window): left out", ids[off].tolist())
        if n - int(off.sum()) < min_corners:
            raise ViewRejected(RejectReason.TOO_FEW_CORNERS,
                               f"{n - int(off.sum())} of the {n} corners seen lie on the view's "
                               f"plane (at least {min_corners} needed; {int(off.sum())} pulled "
                               "off by something in their window)")
        _check_spread(board, ids[~off], n)
    corners_px = np.full((board.n_corners, 2), np.nan)
    corners_px[ids] = refined
    corners_px.setflags(write=False)
    left_out = np.bincount(why[off], minlength=len(LEFT_OUT_REASONS))
    return CornerDetection(corners_px, "charuco", "ids", float("inf"), None, left_out)


def _check_spread(board: CharucoSpec, ids: np.ndarray, n_seen: int) -> None:
    """Raise ``TOO_FEW_CORNERS`` when the corners ``ids`` lie on one line (their board points
    spread by less than half a square across their main direction)."""
    X = board.object_points()[ids, :2]
    sv = np.linalg.svd(X - X.mean(axis=0), compute_uv=False)
    spread = sv[1] / np.sqrt(len(ids))
    if spread < 0.5 * board.square_m:
        raise ViewRejected(RejectReason.TOO_FEW_CORNERS,
                           f"the {len(ids)} corners {'seen' if len(ids) == n_seen else 'kept'} "
                           f"lie on one line (spread {spread * 1e3:.1f} mm across it, a square "
                           f"is {board.square_m * 1e3:.1f} mm)")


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
        Needed with ``T_cam_board_pred``; a ChArUco board's plane test takes out its
        distortion (`refine_charuco`).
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
        return detect_charuco(gray, board, min_corners=min_corners, camera=camera)
    uv_pred = None
    if T_cam_board_pred is not None:
        uv_pred = project(camera, np.asarray(T_cam_board_pred, dtype=float),
                          board.object_points())
    cand = locate_chessboard(gray, board, uv_pred=uv_pred, method=method,
                             coarse_scale=coarse_scale, exhaustive=exhaustive,
                             order_ratio_max=order_ratio_max, max_window_px=max_window_px,
                             check_junctions=check_junctions)
    return cand.ordered(None if phase == "auto" else phase)
