"""Chessboard corner order: the detected grid put in `BoardSpec.object_points` order.

OpenCV returns the ``cols x rows`` grid row by row, but it may start from either end (and a
detector might return a mirrored grid; OpenCV 5.1's do not, so this is a guard). Mirrored
grids are turned the right way first (`right_handed`):
a board seen from its printed side has ``(corner 1 - corner 0) x (corner cols - corner 0)
> 0`` in pixel coordinates (x right, y down), because its frame has x along the columns, y
along the rows and z away from the camera. That leaves the 180-degree turn, which the
board's one odd and one even square count makes visible. It is resolved by the colour of the
board's corner squares: the square diagonally outside corner 0 (board-frame ``x, y`` in
``[-s, 0]``) has the colour ``origin_square`` (``"white"`` is the convention of the boards
that ``sim`` renders and of the tests' synthetic ones: square ``(i, j)``, spanning
``[i s, (i+1) s] x [j s, (j+1) s]``, is black when ``i + j`` is odd; it is also the order
``findChessboardCornersSB`` itself returns for such a board); the square outside the last
corner then has the other colour. When the two differ by less than half the board's contrast
(a corner square outside the image, glare), a predicted pose ``T_cam_board_pred`` (from the
nominal model) decides: the ordering whose corners lie closer (RMS, px) to the projection of
the predicted corners wins if its distance is below ``order_ratio_max`` times the other's.
With neither rule clear, or with both clear and opposite, the view is rejected as
``ORDER_AMBIGUOUS``; :attr:`CornerDetection.colour_agrees` records agreement, so a texture
that is mirrored or turned on the plate shows up as rejected views, never as wrong poses.
"""

from __future__ import annotations

from dataclasses import dataclass

import cv2
import numpy as np

from ..camera import BoardSpec
from .rejections import RejectReason, ViewRejected

# A nominal model off by a spin phi about the board normal moves the corners by 2 sin(phi/2)
# and the turned order's by 2 cos(phi/2): below 0.8 up to phi ~ 77 deg (the paper's 7.theta
# error is 62 deg), so a vote still counts where the prediction cannot order a view alone.
VOTE_RATIO_MAX = 0.8


@dataclass(frozen=True)
class OrderEvidence:
    """What one view says about the order of its detected (right-handed) grid.

    Attributes
    ----------
    first_is_black : bool or None
        Whether the square diagonally outside the detected grid's first corner is the darker
        of the two corner squares; None when they differ by less than half the contrast.
    colour_ratio : float
        Grey-level difference of the two corner squares over the board's contrast (NaN when
        a corner square is outside the image).
    pred_keep : bool or None
        Whether the detected order is the predicted one; None without a clear prediction
        (``d_best <= order_ratio_max d_other``).
    vote_keep : bool or None
        The same with the looser ``d_best <= VOTE_RATIO_MAX d_other``: enough for one vote of
        many on the board's phase, not to order a view by itself.
    d_best, d_other : float
        RMS distance (px) of the predicted corners to the closer and the farther ordering
        (NaN without a prediction).
    has_prediction : bool
    """

    first_is_black: bool | None
    colour_ratio: float
    pred_keep: bool | None
    vote_keep: bool | None
    d_best: float
    d_other: float
    has_prediction: bool

    @property
    def phase_vote(self) -> str | None:
        """The ``origin_square`` this view's clear prediction and clear colours imply."""
        if self.vote_keep is None or self.first_is_black is None:
            return None
        # kept: the first square is the origin square; turned: the last one (other colour)
        return "black" if self.first_is_black == self.vote_keep else "white"


def right_handed(grid: np.ndarray) -> np.ndarray:
    """The (rows, cols, 2) grid, its rows reversed if it is mirrored (module docstring)."""
    ex, ey = grid[0, -1] - grid[0, 0], grid[-1, 0] - grid[0, 0]
    return grid[::-1] if ex[0] * ey[1] - ex[1] * ey[0] < 0 else grid


def _first_square_is_black(gray: np.ndarray, grid: np.ndarray,
                           board: BoardSpec) -> tuple[bool | None, float]:
    """Whether the corner square outside ``grid[0, 0]`` (grid: rows, cols, 2) is the darker
    of the two corner squares; None when inconclusive. Returns (verdict, contrast ratio)."""
    X = board.object_points()[:, :2].astype(np.float32)
    H_img_board, _ = cv2.findHomography(X, grid.reshape(-1, 2).astype(np.float32), 0)
    if H_img_board is None:
        return None, 0.0
    s = board.square_m
    g = (np.arange(4) - 1.5) * (s / 6)  # 4x4 samples in the middle third of a square
    patch = np.stack(np.meshgrid(g, g), axis=-1).reshape(-1, 2)
    last = np.array([(board.cols - 1) * s, (board.rows - 1) * s])
    centres = {"first": np.array([-s / 2, -s / 2]), "last": last + s / 2,
               # two inner squares of opposite colour give the board's contrast
               "a": np.array([s / 2, s / 2]), "b": np.array([s / 2 + s, s / 2])}
    Hh, Ww = gray.shape
    level = {}
    for key, c in centres.items():
        p = cv2.perspectiveTransform((patch + c).reshape(-1, 1, 2), H_img_board).reshape(-1, 2)
        uv = np.rint(p).astype(int)
        inside = (uv[:, 0] >= 0) & (uv[:, 0] < Ww) & (uv[:, 1] >= 0) & (uv[:, 1] < Hh)
        if inside.sum() < len(uv) // 2:
            return None, float("nan")  # a corner square is outside the image
        level[key] = float(np.median(gray[uv[inside, 1], uv[inside, 0]]))
    contrast = abs(level["a"] - level["b"])
    diff = level["last"] - level["first"]  # > 0: the first corner square is the darker one
    ratio = abs(diff) / contrast if contrast > 0 else 0.0
    if ratio < 0.5:
        return None, ratio
    return bool(diff > 0), ratio


def order_evidence(gray: np.ndarray, grid: np.ndarray, board: BoardSpec,
                   uv_pred: np.ndarray | None, order_ratio_max: float = 0.5) -> OrderEvidence:
    """The colours and the prediction of a right-handed grid (rows, cols, 2), px.

    ``uv_pred`` (rows*cols, 2): the predicted corners in object-point order, px, or None.
    """
    first_is_black, colour_ratio = _first_square_is_black(gray, grid, board)
    pred_keep = vote_keep = None
    d_best, d_other = float("nan"), float("nan")
    has_pred = uv_pred is not None and bool(np.all(np.isfinite(uv_pred)))
    if has_pred:
        d_keep = float(np.sqrt(np.mean(np.sum((grid.reshape(-1, 2) - uv_pred) ** 2, axis=1))))
        d_flip = float(np.sqrt(np.mean(np.sum((grid[::-1, ::-1].reshape(-1, 2) - uv_pred) ** 2,
                                              axis=1))))
        d_best, d_other = min(d_keep, d_flip), max(d_keep, d_flip)
        if d_best <= order_ratio_max * d_other:
            pred_keep = d_keep <= d_flip
        if d_best <= VOTE_RATIO_MAX * d_other:
            vote_keep = d_keep <= d_flip
    return OrderEvidence(first_is_black, float(colour_ratio), pred_keep, vote_keep, d_best,
                         d_other, has_pred)


def decide_order(ev: OrderEvidence,
                 origin_square: str | None) -> tuple[bool, str, float, bool | None]:
    """Keep or turn the detected grid, given the board's phase.

    Parameters
    ----------
    ev : OrderEvidence
    origin_square : {'white', 'black'} or None
        The board's phase; None when it is not known (the prediction alone decides).

    Returns
    -------
    keep : bool
        False: the grid is to be turned by 180 degrees (``grid[::-1, ::-1]``).
    source : {'colour', 'prediction'}
    margin : float
        See `CornerDetection.order_margin`.
    colour_agrees : bool or None

    Raises
    ------
    ViewRejected
        ``ORDER_AMBIGUOUS`` when neither rule is clear, or both are and disagree.
    """
    colour_keep = None if ev.first_is_black is None or origin_square is None else \
        ev.first_is_black == (origin_square == "black")
    # The colour of the corner squares is a property of the board itself, so it decides when
    # it is clear; a nominal model far from the truth (the paper's 7.theta ~ 62 deg) makes
    # the prediction ambiguous but must not cost the view.
    if colour_keep is not None:
        if ev.pred_keep is not None and ev.pred_keep != colour_keep:
            raise ViewRejected(RejectReason.ORDER_AMBIGUOUS,
                               f"the corner colours ({origin_square} origin square) and the "
                               f"predicted pose ({ev.d_best:.1f} vs {ev.d_other:.1f} px) give "
                               "opposite orders")
        return colour_keep, "colour", ev.colour_ratio, None if ev.pred_keep is None else True
    if ev.pred_keep is not None:
        return ev.pred_keep, "prediction", ev.d_other / max(ev.d_best, 1e-9), None
    seen = ("the board's phase is not known (board.origin_square: auto)"
            if origin_square is None else
            "a corner square is outside the image" if np.isnan(ev.colour_ratio) else
            f"the corner squares differ by {ev.colour_ratio:.2f} of the contrast")
    pred = ("no predicted pose" if not ev.has_prediction else
            f"predicted corners {ev.d_best:.1f} px from one ordering and {ev.d_other:.1f} px "
            "from the other")
    raise ViewRejected(RejectReason.ORDER_AMBIGUOUS, f"{seen}, and {pred}")

