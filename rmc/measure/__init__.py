"""Board poses from target images: loading, corner detection, corner order, PnP, batches,
intrinsics, and the measurement of a dataset folder — one module per stage.

The pipeline per view:

1. `images`: the file is read as an 8-bit grey image (`load_image`); missing, corrupt,
   wrongly sized and blank views are rejected.
2. `detect`: the target's corners are found and checked (a chessboard's whole grid, each
   corner a real X-junction; a ChArUco board's corners by id, as many as are seen).
3. `order`: a chessboard's corners are put in corner-id order (`BoardSpec.object_points`)
   from its colour phase and the nominal prediction; ``origin_square: auto`` is decided once
   for all views by vote (`batch`).
4. `pose`: PnP from any subset of corners (IPPE, then Levenberg-Marquardt), refitted without
   corners off the fit, gives ``T_cam_board``, the view's reprojection RMS and the pose's
   6x6 covariance (`fit_pose`).
5. `batch`: `measure_views` runs 1-4 over many views on all cores and returns the poses and,
   for every view it could not measure, a `Rejection` with its reason. No view is dropped
   silently, and the corners a measured view left out are counted by reason
   (`rmc.dataset.CornerCounts`).

`intrinsics` estimates the camera from the views (`calibrate_intrinsics`); `dataset` measures
a dataset folder (`measure_dataset`).
"""

from .batch import MeasurementResult, PhaseUndecided, PhaseVote, decide_phase, measure_views
from .dataset import INTRINSICS, MeasuredDataset, measure_dataset
from .detect import MIN_CORNERS, CornerDetection, detect_charuco, detect_corners
from .images import load_image
from .intrinsics import calibrate_intrinsics
from .pose import PoseFit, estimate_pose, fit_pose
from .rejections import Rejection, RejectReason, ViewRejected

__all__ = [
    "CornerDetection", "INTRINSICS", "MIN_CORNERS", "MeasuredDataset", "MeasurementResult",
    "PhaseUndecided", "PhaseVote", "PoseFit", "Rejection", "RejectReason", "ViewRejected",
    "calibrate_intrinsics", "decide_phase", "detect_charuco", "detect_corners", "estimate_pose",
    "fit_pose", "load_image", "measure_dataset", "measure_views",
]
