"""Measuring many views: every view is measured or rejected with its reason, on all cores.

Detection (the costly part) runs per view in worker processes; the corner order, the board's
phase and the poses are decided here, over all views together:

* ChArUco: the ids order the corners.
* Chessboard with ``origin_square`` white or black: the colours decide, checked against the
  prediction (`rmc.measure.order`).
* Chessboard with ``origin_square: auto``: the phase is decided once per dataset by vote. A
  view votes when both its nominal prediction and its corner colours are clear (the
  prediction clear enough for a vote: `rmc.measure.order.VOTE_RATIO_MAX`): for the colour of
  the square outside corner 0 of the predicted order. The phase with at least twice
  the votes of the other wins (`PhaseVote`); a closer split, or no vote at all, stops with
  `PhaseUndecided` asking for the key ``board.origin_square``. Every view is then ordered with
  that phase, so a view whose clear prediction contradicts it is rejected (``ORDER
  AMBIGUOUS``), never accepted off by the board's diagonal.

The pose (`rmc.measure.pose.fit_pose`) is robust; a chessboard view with more than 10 % of its
corners off the fit is rejected as ``CORNERS HIDDEN``, a ChArUco view keeps the corners that
fit when at least ``min_corners`` of them remain. A view whose pose is less certain than
`rmc.measure.pose.MAX_POSITION_SIGMA_M` along its worst direction is rejected as ``POSE
UNCERTAIN``.

Corners left out inside a measured view are counted, never only logged: per view the corners
the detector found, those the pose used, and the others by reason (`rmc.dataset.CornerCounts`:
``foreign_pixels`` and ``off_plane`` from `rmc.measure.detect.refine_charuco_why`,
``off_pose`` from the robust refit).
"""

from __future__ import annotations

import logging
import multiprocessing
import os
from collections.abc import Sequence
from concurrent.futures import ProcessPoolExecutor, as_completed
from dataclasses import dataclass

import cv2
import numpy as np
from tqdm import tqdm

from ..camera import CameraIntrinsics, project
from ..dataset import LEFT_OUT_REASONS, CornerCounts
from ..exceptions import RmcError
from ..geometry import pose_vector
from ..processes import in_worker, pool_context
from ..targets import CharucoSpec, Target
from .detect import MIN_CORNERS, CornerDetection, GridCandidate, detect_charuco, locate_chessboard
from .images import _blank_std, _to_gray_u8, load_image
from .pose import _OUTLIER_MIN_PX, MAX_POSITION_SIGMA_M, SIGMA_FLOOR_PX, PoseFit, fit_pose
from .rejections import Rejection, RejectReason, ViewRejected

log = logging.getLogger(__name__)

_CHESSBOARD_OUTLIER_SHARE = 0.1   # more corners off the fit: hidden or pulled off
_CHARUCO_OUTLIER_SHARE = 0.5
_VOTE_MARGIN = 2.0                # the winning phase needs this many times the other's votes
# ChArUco corners put by the junction model (rmc.measure.detect.refine_charuco) err by
# 0.009 px median, 0.03-0.06 px p95 on synthetic views, up to 0.23 px next to an occluder:
# 0.03 px keeps every benchmark view within 3 sigma (6 ChArUco conditions x 40 views; 0.02
# left 1 of 40 out; with the edge fits' errors, 0.015 px median, 0.05 px was needed)
_CHARUCO_SIGMA_FLOOR_PX = 0.03
_OFF_POSE = LEFT_OUT_REASONS.index("off_pose")


class PhaseUndecided(RmcError):
    """``origin_square: auto`` and the views cannot decide the board's phase."""


@dataclass(frozen=True)
class PhaseVote:
    """The chessboard's phase for a set of views, and how it was decided.

    Attributes
    ----------
    origin_square : {'white', 'black'}
    source : {'board', 'vote'}
        Given by the board description, or decided by the views' vote.
    votes_white, votes_black : int
        Views whose clear prediction and clear colours imply each phase (counted either way).
    """

    origin_square: str
    source: str
    votes_white: int
    votes_black: int

    def to_mapping(self) -> dict:
        """For calibration.yaml and the report."""
        return {"origin_square": self.origin_square, "source": self.source,
                "votes": {"white": self.votes_white, "black": self.votes_black}}


@dataclass(frozen=True)
class MeasurementResult:
    """Board poses measured from a set of views.

    Attributes
    ----------
    pose_id : array, shape (M,), int
        Ids of the measured views, in input order.
    T_cam_board : array, shape (M, 4, 4)
        Board pose in the camera frame (``X_cam = R X_board + t``), m.
    reproj_rms_px : array, shape (M,)
        RMS over the corners used of the reprojection error's length, px.
    corners_px : array, shape (M, n_corners, 2)
        The corners each view gave, by corner id (object-point order), NaN for corners not
        seen or left out of the pose (e.g. for :func:`calibrate_intrinsics`), px.
    covariance : array, shape (M, 6, 6)
        Of ``[tx, ty, tz, rx, ry, rz]`` per view (`rmc.measure.pose`), m^2, m rad, rad^2.
    rejections : tuple of Rejection
        One per view that was not measured, in input order.
    phase : PhaseVote or None
        The chessboard's phase (None for ChArUco, or when no board was found).
    corner_counts : CornerCounts or None
        Per measured view (M), the corners detected, used by its pose (the finite rows of
        ``corners_px``) and left out by reason (`rmc.dataset.LEFT_OUT_REASONS`).
    """

    pose_id: np.ndarray
    T_cam_board: np.ndarray
    reproj_rms_px: np.ndarray
    corners_px: np.ndarray
    rejections: tuple[Rejection, ...]
    covariance: np.ndarray | None = None
    phase: PhaseVote | None = None
    corner_counts: CornerCounts | None = None

    @property
    def pose_vectors(self) -> np.ndarray:
        """``[tx, ty, tz, rx, ry, rz]`` per measured view, shape (M, 6), m and rotation vector
        (the columns of ``measurements.csv``)."""
        return pose_vector(self.T_cam_board)


@dataclass(frozen=True)
class ViewDetection:
    """What one view shows before the decisions made over all views (a chessboard's phase,
    then each pose): exactly one of the two attributes is set.

    Attributes
    ----------
    found : GridCandidate or CornerDetection or None
        A whole chessboard, not yet ordered, or a ChArUco board's corners by id.
    rejected : ViewRejected or None
        Why the view cannot be measured (missing, corrupt, wrongly sized or blank file, no
        board, ...).
    """

    found: GridCandidate | CornerDetection | None
    rejected: ViewRejected | None = None


def detect_view(view: np.ndarray | str | os.PathLike, board: Target, camera: CameraIntrinsics,
                T_cam_board_pred: np.ndarray | None = None, *, min_corners: int = MIN_CORNERS,
                **detect_kwargs) -> ViewDetection:
    """Load and detect one view: the per-view step of `measure_views` (any process).

    Parameters
    ----------
    view : array or path
        An image (as for :func:`detect_corners`) or an image file.
    board : BoardSpec or CharucoSpec
    camera : CameraIntrinsics
        The view must be ``camera.width x camera.height``.
    T_cam_board_pred : array, shape (4, 4), optional
        The nominal prediction of the board pose, m; None or NaN entries: no prediction.
    min_corners : int
        ChArUco: fewest corners the view must give.
    **detect_kwargs
        As for `measure_views` (``origin_square`` is decided over all views, not here).

    Returns
    -------
    ViewDetection
    """
    if T_cam_board_pred is not None and not np.all(np.isfinite(T_cam_board_pred)):
        T_cam_board_pred = None
    try:
        image = view if isinstance(view, np.ndarray) else load_image(view)
        try:
            gray = _to_gray_u8(image)
        except ValueError as e:  # e.g. a float or two-channel file: unusable, not a crash
            raise ViewRejected(RejectReason.CORRUPT_IMAGE, str(e)) from None
        if gray.shape[:2] != (camera.height, camera.width):
            raise ViewRejected(RejectReason.IMAGE_SIZE,
                               f"{gray.shape[1]}x{gray.shape[0]}, camera "
                               f"{camera.width}x{camera.height}")
        kw = dict(detect_kwargs)
        blank_std = kw.pop("blank_std", 2.0)
        std = _blank_std(gray)
        if std < blank_std:
            raise ViewRejected(RejectReason.BLANK_IMAGE,
                               f"grey-level std {std:.2f} < {blank_std}")
        if isinstance(board, CharucoSpec):
            return ViewDetection(detect_charuco(gray, board, min_corners=min_corners,
                                                camera=camera))
        kw.pop("origin_square", None)
        uv_pred = None if T_cam_board_pred is None else project(
            camera, T_cam_board_pred, board.object_points())
        return ViewDetection(locate_chessboard(gray, board, uv_pred=uv_pred, **kw))
    except ViewRejected as e:
        return ViewDetection(None, e)


def _detect_one(index: int, view, board: Target, camera: CameraIntrinsics,
                T_cam_board_pred: np.ndarray | None, detect_kwargs: dict
                ) -> tuple[int, ViewDetection]:
    return index, detect_view(view, board, camera, T_cam_board_pred, **detect_kwargs)


def decide_phase(candidates: Sequence[GridCandidate], origin_square: str) -> PhaseVote:
    """The chessboard's phase: given, or by the candidates' vote (module docstring).

    Raises
    ------
    PhaseUndecided
        ``auto`` with a split vote or no vote.
    """
    votes = [c.evidence.phase_vote for c in candidates]
    white, black = votes.count("white"), votes.count("black")
    if origin_square in ("white", "black"):
        return PhaseVote(origin_square, "board", white, black)
    hint = ("set board.origin_square to white or black in dataset.yaml (the colour of the "
            "square diagonally outside corner 0, the first inner corner of the board frame)")
    if white + black == 0:
        raise PhaseUndecided(f"board.origin_square is auto, but none of the {len(candidates)} "
                             f"views with a whole board has a clear nominal prediction: {hint}; "
                             "when every view's board is found and none matches its prediction, "
                             "board.cols and board.rows may be swapped (cols: the inner corners "
                             "along the board's x-axis) or the nominal placement far off")
    if max(white, black) < _VOTE_MARGIN * min(white, black):
        raise PhaseUndecided(f"board.origin_square is auto, but the views' nominal predictions "
                             f"split {white} white / {black} black: {hint}")
    return PhaseVote("white" if white > black else "black", "vote", white, black)


def _pose_of(det: CornerDetection, board: Target, camera: CameraIntrinsics,
             max_reproj_px: float, min_corners: int,
             max_position_sigma_m: float = MAX_POSITION_SIGMA_M) -> PoseFit:
    return check_pose_fit(fit_view_pose(det.corners_px, board, camera), board, max_reproj_px,
                          min_corners, max_position_sigma_m)


def fit_view_pose(corners_px: np.ndarray, board: Target, camera: CameraIntrinsics) -> PoseFit:
    """The robust pose fit of one view's ordered corners with the target's settings (the
    share of corners it may leave out, the pixel-noise floor of its covariance): the fit
    every measurement makes, `rmc.measure.pose.fit_pose`.

    Parameters
    ----------
    corners_px : array, shape (n_corners, 2)
        In the board's corner order, px; NaN rows for corners not seen.
    """
    charuco = isinstance(board, CharucoSpec)
    return fit_pose(corners_px, board, camera,
                    max_outlier_share=_CHARUCO_OUTLIER_SHARE if charuco
                    else _CHESSBOARD_OUTLIER_SHARE,
                    sigma_floor_px=_CHARUCO_SIGMA_FLOOR_PX if charuco else SIGMA_FLOOR_PX)


def check_pose_fit(fit: PoseFit, board: Target, max_reproj_px: float, min_corners: int,
                   max_position_sigma_m: float = MAX_POSITION_SIGMA_M) -> PoseFit:
    """Accept a view's pose fit, or reject the view with its reason.

    The same tests for every fit a measurement makes (the first pass, and the refit with
    estimated intrinsics): the robust refit converged (else ``CORNERS_HIDDEN`` for a
    chessboard, ``TOO_FEW_CORNERS`` for ChArUco), a ChArUco board keeps ``min_corners``, the
    reprojection RMS is at most ``max_reproj_px`` px, and the position sigma along the pose
    covariance's least certain direction at most ``max_position_sigma_m`` m.

    Returns
    -------
    PoseFit
        ``fit`` itself, when it passes.

    Raises
    ------
    ViewRejected
        With the first test that fails and its figures.
    """
    charuco = isinstance(board, CharucoSpec)
    if not fit.robust_ok:
        off = fit.residual_px > max(_OUTLIER_MIN_PX,
                                    6 * 1.4826 * float(np.median(fit.residual_px)))
        raise ViewRejected(RejectReason.CORNERS_HIDDEN if not charuco else
                           RejectReason.TOO_FEW_CORNERS,
                           f"{int(off.sum())} of {len(fit.used)} corners off the fitted pose by "
                           f"more than {_OUTLIER_MIN_PX} px and 6 robust sigmas (hidden or "
                           "pulled off)")
    if charuco and int(fit.used.sum()) < min_corners:
        raise ViewRejected(RejectReason.TOO_FEW_CORNERS,
                           f"{int(fit.used.sum())} corners fit the pose (at least {min_corners} "
                           "needed)")
    if not fit.reproj_rms_px <= max_reproj_px:
        raise ViewRejected(RejectReason.REPROJECTION,
                           f"rms {fit.reproj_rms_px:.2f} px > {max_reproj_px:.2f} px")
    if not fit.position_sigma_max_m <= max_position_sigma_m:
        raise ViewRejected(RejectReason.POSE_UNCERTAIN,
                           f"position sigma {fit.position_sigma_max_m * 1e3:.3f} mm along its "
                           f"least certain direction > {max_position_sigma_m * 1e3:.3f} mm "
                           f"({int(fit.used.sum())} corners)")
    return fit


def _pool_context() -> multiprocessing.context.BaseContext:
    return pool_context(__name__)


def _init_worker() -> None:
    # one OpenCV thread per process: the processes already fill the cores
    cv2.setNumThreads(1)


def measure_views(views: Sequence[np.ndarray | str | os.PathLike], board: Target,
                  camera: CameraIntrinsics, *, pose_ids: Sequence[int] | None = None,
                  T_cam_board_pred: np.ndarray | None = None, max_reproj_px: float = 1.0,
                  workers: int | None = None, progress: bool = True,
                  min_corners: int = MIN_CORNERS,
                  max_position_sigma_m: float = MAX_POSITION_SIGMA_M,
                  detections: Sequence[ViewDetection] | None = None,
                  **detect_kwargs) -> MeasurementResult:
    """Measure the board pose in every view; every view is either measured or rejected.

    Parameters
    ----------
    views : sequence of (array or path), length N
        Images (as for :func:`detect_corners`) or image files (PNG, ...).
    board : BoardSpec or CharucoSpec
        A chessboard's ``origin_square`` (or ``detect_kwargs["origin_square"]``) gives its
        phase; ``auto`` decides it by vote (module docstring).
    camera : CameraIntrinsics
        Views must be ``camera.width x camera.height``.
    pose_ids : sequence of int, length N, optional
        Defaults to ``0..N-1``.
    T_cam_board_pred : array, shape (N, 4, 4), optional
        Predicted board poses (nominal model), m; they fix the corner order. A row with NaN
        means no prediction for that view (the colour rule orders it).
    max_reproj_px : float
        Views whose reprojection RMS exceeds this are rejected, px.
    workers : int, optional
        Processes; default ``os.cpu_count()``. With ``1``, or no more than 8 views per
        worker, the views are measured in this process (with OpenCV's own threads).
        Processes use one OpenCV thread each; over 100 views on 2 cores they took 36 ms a
        view, against 42 ms for one process with 2 OpenCV threads and 52 ms with one.
    progress : bool
        Show a tqdm progress bar.
    min_corners : int
        ChArUco: fewest corners a view must give (and keep in its pose).
    max_position_sigma_m : float
        Views whose position is less certain than this along its worst direction (the
        pose covariance's) are rejected as ``POSE_UNCERTAIN``, m.
    detections : sequence of ViewDetection, length N, optional
        The views' detections, made already by `detect_view` with this board, camera,
        predictions and keywords (the render workers of `sim.stream` detect each view on the
        very array they write, which a lossless PNG gives back): the views are then not read.
    **detect_kwargs
        Passed to the detection (``method``, ``coarse_scale``, ``exhaustive``,
        ``origin_square``, ``check_junctions``, ...; see :func:`detect_corners`).

    Returns
    -------
    MeasurementResult
        ``len(pose_id) + len(rejections) == N``.

    Raises
    ------
    PhaseUndecided
        A chessboard with ``origin_square: auto`` whose views do not decide the phase.
    """
    n = len(views)
    ids = np.arange(n) if pose_ids is None else np.asarray(pose_ids, dtype=int).reshape(-1)
    if ids.shape != (n,):
        raise ValueError(f"{ids.size} pose ids for {n} views")
    if T_cam_board_pred is not None:
        T_cam_board_pred = np.asarray(T_cam_board_pred, dtype=float)
        if T_cam_board_pred.shape != (n, 4, 4):
            raise ValueError(f"T_cam_board_pred must be ({n}, 4, 4), "
                             f"got {T_cam_board_pred.shape}")
    origin_square = detect_kwargs.get("origin_square") or board.origin_square
    if origin_square not in ("white", "black", "auto"):
        raise ValueError(f"origin_square must be 'black', 'white' or 'auto', got "
                         f"{origin_square!r}")
    if detections is not None:
        if len(detections) != n:
            raise ValueError(f"{len(detections)} detections for {n} views")
        found = dict(enumerate(detections))
    else:
        found = _detect_all(views, board, camera, T_cam_board_pred,
                            {**detect_kwargs, "min_corners": min_corners}, workers, progress)
    return _measure_detected(found, ids, board, camera, origin_square, max_reproj_px,
                             min_corners, max_position_sigma_m)


def _detect_all(views: Sequence, board: Target, camera: CameraIntrinsics,
                T_cam_board_pred: np.ndarray | None, detect_kwargs: dict,
                workers: int | None, progress: bool) -> dict[int, ViewDetection]:
    """`detect_view` of every view, by index, in this process or a pool (`measure_views`)."""
    n = len(views)
    preds = [None if T_cam_board_pred is None else T_cam_board_pred[i] for i in range(n)]
    workers = max(1, min(int(workers or os.cpu_count() or 1), n))
    found: dict[int, ViewDetection] = {}
    with tqdm(total=n, desc="measure", unit="view", disable=not progress) as bar:
        # starting the processes costs 0.2-0.5 s: a few views are quicker in this process
        # Inside a worker of another pool (a sweep's joblib/loky job) the cores are taken and
        # nested process pools cannot start: measure in this process.
        nested = in_worker()
        if workers == 1 or n <= 8 * workers or nested:
            for i, v in enumerate(views):
                found[i] = detect_view(v, board, camera, preds[i], **detect_kwargs)
                bar.update()
        else:
            with ProcessPoolExecutor(workers, mp_context=_pool_context(),
                                     initializer=_init_worker) as pool:
                futures = [pool.submit(_detect_one, i, v, board, camera, preds[i],
                                       detect_kwargs) for i, v in enumerate(views)]
                for fut in as_completed(futures):
                    i, det = fut.result()
                    found[i] = det
                    bar.update()
    return found


def _measure_detected(found: dict[int, ViewDetection], ids: np.ndarray, board: Target,
                      camera: CameraIntrinsics, origin_square: str, max_reproj_px: float,
                      min_corners: int, max_position_sigma_m: float) -> MeasurementResult:
    """The phase, each view's order and pose from the views' detections (`measure_views`)."""
    n = len(ids)
    phase = None
    candidates = [found[i].found for i in range(n) if isinstance(found[i].found, GridCandidate)]
    if candidates:
        phase = decide_phase(candidates, origin_square)
        log.info("board phase: %s origin square (%s; votes %d white, %d black)",
                 phase.origin_square, phase.source, phase.votes_white, phase.votes_black)
    outcomes: dict[int, tuple] = {}
    for i in range(n):
        det, err = found[i].found, found[i].rejected
        if det is None:
            outcomes[i] = (None, err)
            continue
        try:
            if isinstance(det, GridCandidate):
                det = det.ordered(phase.origin_square)
            fit = _pose_of(det, board, camera, max_reproj_px, min_corners,
                           max_position_sigma_m)
            corners = np.array(det.corners_px, dtype=float)
            corners[fit.corner_ids[~fit.used]] = np.nan
            left_out = det.left_out_counts.copy()
            left_out[_OFF_POSE] += fit.n_left_out
            outcomes[i] = ((fit, corners, (det.n_detected, int(fit.used.sum()), left_out)),
                           None)
        except ViewRejected as e:
            outcomes[i] = (None, e)

    measured = [i for i in range(n) if outcomes[i][0] is not None]
    rejections = tuple(Rejection(int(ids[i]), outcomes[i][1].reason, outcomes[i][1].detail)
                       for i in range(n) if outcomes[i][0] is None)
    for r in rejections:
        log.info("pose %d rejected: %s%s", r.pose_id, r.reason.value,
                 f" ({r.detail})" if r.detail else "")
    fits = [outcomes[i][0][0] for i in measured]
    return MeasurementResult(
        pose_id=ids[measured],
        T_cam_board=np.array([f.T_cam_board for f in fits]).reshape(-1, 4, 4),
        reproj_rms_px=np.array([f.reproj_rms_px for f in fits], dtype=float),
        corners_px=np.array([outcomes[i][0][1] for i in measured]).reshape(
            -1, board.n_corners, 2),
        rejections=rejections,
        covariance=np.array([f.covariance for f in fits]).reshape(-1, 6, 6),
        phase=phase,
        corner_counts=CornerCounts.stack(*zip(*[outcomes[i][0][2] for i in measured])) if
        measured else CornerCounts.stack([], [], []))
