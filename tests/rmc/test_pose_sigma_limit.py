"""The "pose too uncertain" limit is a setting (``measure.max_pose_sigma_mm``, rmc-identify's
``max_pose_sigma_mm``) and every pose fit passes it: the first pass and the refit with
intrinsics estimated from the views (`rmc.measure.batch.check_pose_fit`)."""

from __future__ import annotations

import math

import cv2
import numpy as np
import pytest

from conftest import load_helper
from rmc.camera import CameraIntrinsics
from rmc.dataset import Poses, read_dataset, write_dataset
from rmc.exceptions import ConfigError
from rmc.measure import measure_dataset
from rmc.settings import Section, pose_sigma_limit_m
from rmc.targets import CharucoSpec

synth = load_helper("rmc/synthetic_chessboard.py")

CAMERA = CameraIntrinsics.from_fovy(1280, 960, 30.0)
CHARUCO = CharucoSpec((10, 7), 0.035, 0.026, "DICT_5X5_100")


@pytest.fixture(scope="module")
def frontal_dataset(tmp_path_factory, nominal, wam):
    """Four square-on ChArUco views at 1.95-2.1 m: a focal length scaled by s is then absorbed
    exactly by a depth scaled by s (no reprojection error), so only the pose's sigma tells."""
    root = tmp_path_factory.mktemp("sigma") / "ds"
    (root / "images").mkdir(parents=True)
    for k, (z, dx) in enumerate([(1.95, -0.02), (2.0, 0.01), (2.05, 0.0), (2.1, 0.02)]):
        T = synth.board_pose(z, 0.0, 0.0, 3.0 * k, (dx, 0.02), board=None)
        T[:3, 3] -= T[:3, :3] @ CHARUCO.object_points().mean(axis=0)
        img = synth.render_view(CAMERA, CHARUCO, T, noise_sigma=1.0, supersample=2, seed=k)
        cv2.imwrite(str(root / "images" / f"{k}.png"), img)
    write_dataset(root, nominal_dh=nominal, joint_limits_rad=wam.joint_limits_rad,
                  poses=Poses(np.arange(4), np.zeros((4, 7)),
                              tuple(f"images/{k}.png" for k in range(4))),
                  camera=CAMERA, board=CHARUCO)
    return read_dataset(root)


def _sigma_max_m(cov: np.ndarray) -> np.ndarray:
    return np.sqrt(np.linalg.eigvalsh(cov[:, :3, :3])[:, -1])  # tx, ty, tz first


def test_the_limit_rejects_exactly_the_views_above_it(frontal_dataset):
    free = measure_dataset(frontal_dataset, workers=1, progress=False,
                           max_position_sigma_m=math.inf)
    m = free.dataset.measurements
    assert not free.rejections and len(m.pose_id) == 4
    sigma = _sigma_max_m(m.covariance)
    limit = float(np.median(sigma))
    cut = measure_dataset(frontal_dataset, workers=1, progress=False,
                          max_position_sigma_m=limit)
    above = set(m.pose_id[sigma > limit].tolist())
    assert len(above) == 2 and {p for p, _ in cut.rejections} == above
    for _, reason in cut.rejections:
        assert reason.startswith("pose too uncertain: position sigma ")
        assert f"> {limit * 1e3:.3f} mm" in reason
    np.testing.assert_array_equal(cut.dataset.measurements.pose_id, m.pose_id[sigma <= limit])


def test_the_refit_with_estimated_intrinsics_passes_the_same_limit(frontal_dataset,
                                                                   monkeypatch):
    """Intrinsics 'estimated' 1.5x too long: every view refits exactly at 1.5x the depth, with
    1.5x the position sigma. The first pass (the dataset's camera) accepts all four under a
    limit just above their largest sigma; the refit must reject exactly those whose sigma is
    now above it (views whose corner noise is at the floor have alike sigmas; one with a
    shared share of corner noise has more), not keep them."""
    import rmc.measure.dataset as mdataset

    first = measure_dataset(frontal_dataset, workers=1, progress=False,
                            max_position_sigma_m=math.inf).dataset.measurements
    limit = 1.02 * float(_sigma_max_m(first.covariance).max())
    K = CAMERA.K.copy()
    K[0, 0] *= 1.5
    K[1, 1] *= 1.5
    long_lens = CameraIntrinsics(CAMERA.width, CAMERA.height, K, CAMERA.dist)
    monkeypatch.setattr(mdataset, "calibrate_intrinsics", lambda *a, **k: long_lens)
    loose = measure_dataset(frontal_dataset, workers=1, progress=False, intrinsics="estimate",
                            max_position_sigma_m=math.inf).dataset.measurements
    np.testing.assert_allclose(loose.T_cam_board[:, 2, 3], 1.5 * first.T_cam_board[:, 2, 3],
                               rtol=2e-3)
    ratio = _sigma_max_m(loose.covariance) / _sigma_max_m(first.covariance)
    assert (ratio > 1.45).all()
    above = sorted(loose.pose_id[_sigma_max_m(loose.covariance) > limit].tolist())
    assert above
    res = measure_dataset(frontal_dataset, workers=1, progress=False, intrinsics="estimate",
                          max_position_sigma_m=limit)
    assert sorted(p for p, _ in res.rejections) == above
    assert all(r.startswith("pose too uncertain") and r.endswith("(estimated intrinsics)")
               for _, r in res.rejections)
    assert len(res.dataset.measurements.pose_id) == 4 - len(above)


def test_the_setting_in_mm_and_null_for_no_limit():
    assert pose_sigma_limit_m(Section({"max_pose_sigma_mm": 0.6}, "measure")) == 6e-4
    assert pose_sigma_limit_m(Section({"max_pose_sigma_mm": None}, "measure")) == math.inf
    with pytest.raises(ConfigError, match=r"^measure\.max_pose_sigma_mm: expected a positive "):
        pose_sigma_limit_m(Section({"max_pose_sigma_mm": 0}, "measure"))
