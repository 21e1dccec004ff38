"""Measuring many views: every view is measured or rejected with its reason, on all cores."""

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

from ..camera import BoardSpec, CameraIntrinsics
from ..geometry import pose_vector
from .detect import detect_corners
from .images import _to_gray_u8, load_image
from .pose import estimate_pose
from .rejections import Rejection, RejectReason, ViewRejected

log = logging.getLogger(__name__)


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
        RMS over the corners of the reprojection error's length, px.
    corners_px : array, shape (M, rows*cols, 2)
        The detected corners, object-point order (e.g. for :func:`calibrate_intrinsics`).
    rejections : tuple of Rejection
        One per view that was not measured, in input order.
    """

    pose_id: np.ndarray
    T_cam_board: np.ndarray
    reproj_rms_px: np.ndarray
    corners_px: np.ndarray
    rejections: tuple[Rejection, ...]

    @property
    def pose_vectors(self) -> np.ndarray:
        """``[tx, ty, tz, rx, ry, rz]`` per measured view, shape (M, 6), m and rotation vector
        (the columns of ``measurements.csv``)."""
        return pose_vector(self.T_cam_board)



@dataclass(frozen=True)
class _Job:
    index: int
    source: object  # np.ndarray or a path
    T_cam_board_pred: np.ndarray | None


def _measure_one(job: _Job, board: BoardSpec, camera: CameraIntrinsics, max_reproj_px: float,
                 detect_kwargs: dict):
    """(index, (T, rms, corners) or None, ViewRejected or None) for one view."""
    try:
        image = job.source if isinstance(job.source, np.ndarray) else load_image(job.source)
        try:
            image = _to_gray_u8(image)
        except ValueError as e:  # e.g. a float or two-channel file: unusable, not a crash
            raise ViewRejected(RejectReason.CORRUPT_IMAGE, str(e)) from None
        if image.shape[:2] != (camera.height, camera.width):
            raise ViewRejected(RejectReason.IMAGE_SIZE,
                               f"{image.shape[1]}x{image.shape[0]}, camera "
                               f"{camera.width}x{camera.height}")
        det = detect_corners(image, board, camera=camera, T_cam_board_pred=job.T_cam_board_pred,
                             **detect_kwargs)
        T, rms = estimate_pose(det.corners_px, board, camera)
        if not rms <= max_reproj_px:
            raise ViewRejected(RejectReason.REPROJECTION,
                               f"rms {rms:.2f} px > {max_reproj_px:.2f} px")
        return job.index, (T, rms, np.asarray(det.corners_px)), None
    except ViewRejected as e:
        return job.index, None, e


def _pool_context() -> multiprocessing.context.BaseContext:
    # forkserver/spawn, not fork: OpenCV's thread pool does not survive a fork. The fork
    # server imports this module (and OpenCV) once, which halves the pool's start-up
    # (a no-op if the server already runs)
    if "forkserver" not in multiprocessing.get_all_start_methods():
        return multiprocessing.get_context("spawn")
    ctx = multiprocessing.get_context("forkserver")
    ctx.set_forkserver_preload([__name__])
    return ctx


def _init_worker() -> None:
    # one OpenCV thread per process: the processes already fill the cores
    cv2.setNumThreads(1)


def measure_views(views: Sequence[np.ndarray | str | os.PathLike], board: BoardSpec,
                  camera: CameraIntrinsics, *, pose_ids: Sequence[int] | None = None,
                  T_cam_board_pred: np.ndarray | None = None, max_reproj_px: float = 1.0,
                  workers: int | None = None, progress: bool = True,
                  **detect_kwargs) -> MeasurementResult:
    """Measure the board pose in every view; every view is either measured or rejected.

    Parameters
    ----------
    views : sequence of (array or path), length N
        Images (as for :func:`detect_corners`) or image files (PNG, ...).
    board : BoardSpec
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
    **detect_kwargs
        Passed to :func:`detect_corners` (``method``, ``coarse_scale``, ``exhaustive``, ...).

    Returns
    -------
    MeasurementResult
        ``len(pose_id) + len(rejections) == N``.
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
    jobs = [_Job(i, v, None if T_cam_board_pred is None or not np.all(
        np.isfinite(T_cam_board_pred[i])) else T_cam_board_pred[i]) for i, v in enumerate(views)]
    workers = max(1, min(int(workers or os.cpu_count() or 1), n))
    outcomes: dict[int, tuple] = {}
    with tqdm(total=n, desc="measure", unit="view", disable=not progress) as bar:
        # starting the processes costs 0.2-0.5 s: a few views are quicker in this process
        # Inside a worker of another pool (a sweep's joblib/loky job) the cores are taken and
        # nested process pools cannot start: measure in this process.
        nested = multiprocessing.current_process().name != "MainProcess"
        if workers == 1 or n <= 8 * workers or nested:
            for job in jobs:
                i, ok, err = _measure_one(job, board, camera, max_reproj_px, detect_kwargs)
                outcomes[i] = (ok, err)
                bar.update()
        else:
            with ProcessPoolExecutor(workers, mp_context=_pool_context(),
                                     initializer=_init_worker) as pool:
                futures = [pool.submit(_measure_one, job, board, camera, max_reproj_px,
                                       detect_kwargs) for job in jobs]
                for fut in as_completed(futures):
                    i, ok, err = fut.result()
                    outcomes[i] = (ok, err)
                    bar.update()

    measured = [i for i in range(n) if outcomes[i][0] is not None]
    rejections = tuple(Rejection(int(ids[i]), outcomes[i][1].reason, outcomes[i][1].detail)
                       for i in range(n) if outcomes[i][0] is None)
    for r in rejections:
        log.info("pose %d rejected: %s%s", r.pose_id, r.reason.value,
                 f" ({r.detail})" if r.detail else "")
    n_c = board.n_corners
    return MeasurementResult(
        pose_id=ids[measured],
        T_cam_board=np.array([outcomes[i][0][0] for i in measured]).reshape(-1, 4, 4),
        reproj_rms_px=np.array([outcomes[i][0][1] for i in measured], dtype=float),
        corners_px=np.array([outcomes[i][0][2] for i in measured]).reshape(-1, n_c, 2),
        rejections=rejections)

