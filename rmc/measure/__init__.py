"""Board poses from target images: loading, corner detection, corner order, PnP, batches,
intrinsics, and the measurement of a dataset folder — one module per stage.

The pipeline per view:

1. `images`: the file is read as an 8-bit grey image (`load_image`); missing, corrupt,
   wrongly sized and blank views are rejected.
2. `detect`: the target's corners are found (`detect_corners` for a chessboard).
3. `order`: the corners are put in the target's corner-id order (`BoardSpec.object_points`).
4. `pose`: PnP (IPPE, then Levenberg-Marquardt) gives ``T_cam_board`` and the view's
   reprojection RMS (`estimate_pose`).
5. `batch`: `measure_views` runs 1-4 over many views on all cores and returns the poses and,
   for every view it could not measure, a `Rejection` with its reason. No view is dropped
   silently.

`intrinsics` estimates the camera from the views (`calibrate_intrinsics`); `dataset` measures
a dataset folder (`measure_dataset`).
"""

from .batch import MeasurementResult, measure_views
from .dataset import INTRINSICS, MeasuredDataset, measure_dataset
from .detect import CornerDetection, detect_corners
from .images import load_image
from .intrinsics import calibrate_intrinsics
from .pose import estimate_pose
from .rejections import Rejection, RejectReason, ViewRejected

__all__ = [
    "CornerDetection", "INTRINSICS", "MeasuredDataset", "MeasurementResult", "Rejection",
    "RejectReason", "ViewRejected", "calibrate_intrinsics", "detect_corners", "estimate_pose",
    "load_image", "measure_dataset", "measure_views",
]
