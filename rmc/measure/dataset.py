"""Measure a dataset's images (when it has no measurements.csv yet): the same pipeline for
simulated and real folders."""

from __future__ import annotations

import re
from collections import Counter
from dataclasses import dataclass, replace

import numpy as np

from ..camera import CameraIntrinsics
from ..dataset import LEFT_OUT_REASONS, Corners, Dataset, Measurements
from ..dh import forward_kinematics
from ..exceptions import DatasetError, TooFewPosesError
from ..setup import camera_view
from ..targets import CharucoSpec
from .batch import (
    PhaseUndecided,
    PhaseVote,
    ViewDetection,
    check_pose_fit,
    fit_view_pose,
    measure_views,
)
from .detect import MIN_CORNERS
from .intrinsics import calibrate_intrinsics
from .pose import MAX_POSITION_SIGMA_M
from .rejections import ViewRejected

INTRINSICS = ("dataset", "estimate")

_CAMERA_MODEL = ("the camera model may not fit these images; check camera.K and camera.dist "
                 "(intrinsics=estimate measures them from the views)")
#: What a reason most views share usually means on a real rig (`MeasuredDataset.hint`).
_COMMON_CAUSES = {"reprojection error too large": _CAMERA_MODEL,
                  "pose too uncertain": _CAMERA_MODEL}


#: Reasons a pattern too small in the image gives (`_too_small`).
_NOT_FOUND = ("board not found", "too few corners", "incomplete corner set")
#: Below these sizes in the image (px) a pattern's features are not found reliably: a
#: ChArUco marker's bit (OpenCV decodes markers of a few pixels a bit), a chessboard square.
MIN_MARKER_BIT_PX, MIN_SQUARE_PX = 4.0, 8.0


def _too_small(ds: Dataset, pose_ids: list[int]) -> str | None:
    """What to change when the nominal model puts the pattern's features of these views
    below `MIN_MARKER_BIT_PX` (ChArUco) or `MIN_SQUARE_PX` (chessboard) in the image."""
    if ds.camera is None or ds.board is None or not pose_ids:
        return None
    rows = np.isin(ds.poses.pose_id, pose_ids)
    depth_m = predicted_board_poses(ds)[rows, 2, 3]
    depth_m = depth_m[depth_m > 0]
    if not depth_m.size:
        return None
    f_px = float(np.sqrt(ds.camera.K[0, 0] * ds.camera.K[1, 1]))
    if isinstance(ds.board, CharucoSpec):
        bits = ds.board.cv_board().getDictionary().markerSize + 2   # with the black border
        what, size_m, least = "a marker bit", ds.board.marker_m / bits, MIN_MARKER_BIT_PX
    else:
        what, size_m, least = "a square", ds.board.square_m, MIN_SQUARE_PX
    px = float(np.median(f_px * size_m / depth_m))
    if px >= least:
        return None
    return (f"the nominal model puts the board {np.median(depth_m):.3g} m from the camera in "
            f"them, {px:.2g} px {what} (at least {least:g} are needed): a board with larger "
            "squares or markers, or the camera nearer or with more pixels")


def measurement_hint(ds: Dataset, rejections: list[tuple[int, str]]) -> str | None:
    """When at least half of the views were rejected for a reason that a wrong setting
    usually explains, or because the pattern is too small in the image to be found: one line
    naming the reason and what to change; else None."""
    if not rejections:
        return None
    n_views = len(ds.poses)
    counts = _reason_counts(rejections)
    kind, n = counts.most_common(1)[0]
    if n >= 0.5 * n_views and kind in _COMMON_CAUSES:
        return f"{n} of {n_views} views were rejected as '{kind}': {_COMMON_CAUSES[kind]}"
    lost = [p for p, r in rejections if r.startswith(_NOT_FOUND)]
    cause = _too_small(ds, lost) if len(lost) >= 0.5 * n_views else None
    if cause is None:
        return None
    kinds = ", ".join(f"{k} {counts[k]}" for k in _NOT_FOUND if counts[k])
    return f"{len(lost)} of {n_views} views were rejected ({kinds}): {cause}"


def _reason_counts(rejections: list[tuple[int, str]]) -> Counter:
    """How many views each reason rejected; a reason is "what (details)" or "what: details",
    and the whats are counted."""
    return Counter(re.split(r" \(|: ", reason, maxsplit=1)[0] for _, reason in rejections)


@dataclass(frozen=True)
class MeasuredDataset:
    """A dataset with measurements made from its images, and the views that were rejected.

    Attributes
    ----------
    dataset : Dataset
        With ``measurements`` filled in (poses, RMS, covariance, corners, the corners
        detected, used and left out by reason per view; and ``camera`` replaced when
        estimated).
    rejections : list of (pose_id, reason)
    estimated_camera : CameraIntrinsics or None
        The intrinsics estimated from the views (``intrinsics="estimate"``).
    phase : PhaseVote or None
        A chessboard's phase and the views' vote (for calibration.yaml and the report:
        `PhaseVote.to_mapping`); None for a ChArUco board.
    """

    dataset: Dataset
    rejections: list[tuple[int, str]]
    estimated_camera: CameraIntrinsics | None = None
    phase: PhaseVote | None = None

    def hint(self) -> str | None:
        """`measurement_hint` of this measurement."""
        return measurement_hint(self.dataset, self.rejections)

    def require_some(self) -> None:
        """Raise `TooFewPosesError` when no view could be measured: one line with the count
        per reason and the first view's reason (what to change is usually one setting)."""
        if len(self.dataset.measurements) or not self.rejections:
            return
        kinds = _reason_counts(self.rejections)
        pid, reason = self.rejections[0]
        cause = _COMMON_CAUSES.get(kinds.most_common(1)[0][0])
        raise TooFewPosesError(
            f"{self.dataset.root}: none of the {len(self.dataset.poses)} views could be measured "
            f"({', '.join(f'{k} {n}' for k, n in kinds.most_common())}; the first, pose {pid}: "
            f"{reason})" + (f"; {cause}" if cause else ""))


def predicted_board_poses(ds: Dataset) -> np.ndarray:
    """The camera's view of the board that the nominal chain predicts at each pose of
    poses.csv (either setup), shape (n, 4, 4), m: what orders a chessboard's corners."""
    return camera_view(ds.setup, forward_kinematics(ds.nominal_dh, ds.poses.q_rad))


def measure_dataset(ds: Dataset, *, workers: int | None = None, max_reproj_px: float = 1.0,
                    progress: bool = True, intrinsics: str = "dataset",
                    min_corners: int = MIN_CORNERS,
                    max_position_sigma_m: float = MAX_POSITION_SIGMA_M,
                    detections: list[ViewDetection] | None = None) -> MeasuredDataset:
    """Detect the board in every image of ``poses.csv`` and estimate its pose.

    The corner order comes from the target: ChArUco ids, or a chessboard's colours in the
    phase ``board.origin_square`` (``auto``: decided by the views whose nominal prediction,
    the pose the nominal model predicts at the reported joints, is clear; `rmc.measure.batch`),
    checked against that prediction. Intrinsics come from dataset.yaml, or, with
    ``intrinsics="estimate"``, from ``cv2.calibrateCamera`` on the detected corners of the
    views themselves (dataset.yaml's camera, when there is one, is the starting guess); the
    poses are then estimated with those.

    ``detections`` (one per row of poses.csv) are the views' detections made already, as
    this function would make them (`rmc.measure.batch.detect_view` with the dataset's board,
    camera, `predicted_board_poses` and ``min_corners``): the streamed renders detect each
    view as they write it (`sim.stream`), so the images are not read back.

    Raises
    ------
    DatasetError
        When the dataset has no images, no camera or no board in dataset.yaml, or
        ``board.origin_square: auto`` cannot be decided from the views.
    """
    poses_csv, yaml_file = ds.root / "poses.csv", ds.root / "dataset.yaml"
    if ds.poses.image is None:
        raise DatasetError(f"{poses_csv}: no 'image' column, and measurements.csv is missing "
                           f"(expected one of the two)")
    if ds.camera is None:
        raise DatasetError(f"{yaml_file}: field 'camera' is missing (needed to measure images)")
    if ds.board is None:
        raise DatasetError(f"{yaml_file}: field 'board' is missing (needed to measure images)")
    paths = [ds.root / p for p in ds.poses.image]
    T_pred = predicted_board_poses(ds)
    if intrinsics not in INTRINSICS:
        raise ValueError(f"intrinsics must be one of {INTRINSICS}, got {intrinsics!r}")
    # With estimated intrinsics the first pass only detects: its poses, made with the
    # guessed camera, are replaced, so it must not reject views for their reprojection.
    try:
        res = measure_views(paths, ds.board, ds.camera, pose_ids=ds.poses.pose_id.tolist(),
                            T_cam_board_pred=T_pred,
                            max_reproj_px=max_reproj_px if intrinsics == "dataset" else np.inf,
                            workers=workers, progress=progress, min_corners=min_corners,
                            max_position_sigma_m=max_position_sigma_m, detections=detections)
    except PhaseUndecided as exc:
        raise DatasetError(f"{yaml_file}: field 'board.origin_square': {exc}") from None
    rejections = [(int(r.pose_id), r.reason.value + (f": {r.detail}" if r.detail else ""))
                  for r in res.rejections]
    pose_id, T, rms, cov = np.asarray(res.pose_id, dtype=np.int64), res.T_cam_board, \
        res.reproj_rms_px, res.covariance
    corners_px, counts = res.corners_px, res.corner_counts
    camera = None
    if intrinsics == "estimate":
        camera = calibrate_intrinsics(list(res.corners_px), ds.board,
                                      (ds.camera.width, ds.camera.height), camera_guess=ds.camera)
        # every refit passes the first pass's tests (fit_view_pose, check_pose_fit)
        fits, keep = [], np.ones(len(pose_id), dtype=bool)
        for k, (pid, c) in enumerate(zip(pose_id, res.corners_px)):
            fit = fit_view_pose(c, ds.board, camera)
            try:
                check_pose_fit(fit, ds.board, max_reproj_px, min_corners, max_position_sigma_m)
            except ViewRejected as exc:
                keep[k] = False
                rejections.append((int(pid), f"{exc} (estimated intrinsics)"))
            fits.append(fit)
        T = np.array([f.T_cam_board for f in fits]).reshape(-1, 4, 4)
        rms = np.array([f.reproj_rms_px for f in fits])
        cov = np.array([f.covariance for f in fits]).reshape(-1, 6, 6)
        corners_px = res.corners_px.copy()
        for k, f in enumerate(fits):
            corners_px[k, f.corner_ids[~f.used]] = np.nan
        if counts is not None:
            # the refit with the estimated camera may leave out more corners off its pose
            left_out = counts.left_out.copy()
            left_out[:, LEFT_OUT_REASONS.index("off_pose")] += [f.n_left_out for f in fits]
            counts = replace(counts, used=np.array([int(f.used.sum()) for f in fits],
                                                   dtype=np.int64).reshape(-1),
                             left_out=left_out)
        pose_id, T, rms, cov, corners_px = pose_id[keep], T[keep], rms[keep], cov[keep], \
            corners_px[keep]
        counts = None if counts is None else counts.select(keep)
        ds = replace(ds, camera=camera)
    ids = [np.flatnonzero(np.isfinite(c).all(axis=1)) for c in corners_px]
    corners = Corners.from_views(pose_id, ids, [c[i] for c, i in zip(corners_px, ids)])
    meas = Measurements(pose_id, T, rms, corners, cov, counts)
    return MeasuredDataset(replace(ds, measurements=meas), rejections, camera, res.phase)
