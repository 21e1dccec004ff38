"""rmc.camera_info: the camera of a bag's images from camera_info (region, binning, distortion
model, rectified topics), held against views rendered and reduced independently."""

from __future__ import annotations

import cv2
import numpy as np
import pytest
import yaml

from conftest import load_helper
from rmc.camera import BoardSpec, CameraIntrinsics
from rmc.camera_info import camera_from_info, rectified_topic
from rmc.measure import RejectReason, measure_views

rosbags = pytest.importorskip("rosbags")
from rosbags.typesys import Stores, get_typestore  # noqa: E402

synth = load_helper("rmc/synthetic_chessboard.py")
BOARD = BoardSpec(9, 6, 0.03, origin_square="white")


def info(ros1: bool = False, *, K, D=(), P=None, R=None, model="plumb_bob", size=(1280, 960),
         binning=(0, 0), roi=(0, 0, 0, 0)):
    """A CameraInfo message as rosbags deserialises it (ROS 2 field names, or ROS 1's)."""
    T = get_typestore(Stores.ROS1_NOETIC if ros1 else Stores.ROS2_HUMBLE).types
    K = np.asarray(K, float)
    cal = {"D": np.asarray(D, float), "K": K.ravel(),
           "R": np.ravel(np.eye(3) if R is None else R),
           "P": np.ravel(np.hstack([K, np.zeros((3, 1))]) if P is None else P)}
    if not ros1:
        cal = {k.lower(): v for k, v in cal.items()}
    stamp = T["builtin_interfaces/msg/Time"](sec=1, nanosec=0)
    header = T["std_msgs/msg/Header"](**({"seq": 0} if ros1 else {}), stamp=stamp, frame_id="c")
    x0, y0, w, h = roi
    return T["sensor_msgs/msg/CameraInfo"](
        header=header, height=size[1], width=size[0], distortion_model=model,
        binning_x=binning[0], binning_y=binning[1],
        roi=T["sensor_msgs/msg/RegionOfInterest"](x_offset=x0, y_offset=y0, height=h, width=w,
                                                  do_rectify=False), **cal)


def pose_error(res, T):
    """(position error m (3,), rotation error rad, Mahalanobis^2) of a one-view measurement."""
    Tm = res.T_cam_board[0]
    e = np.concatenate([Tm[:3, 3] - T[:3, 3],
                        cv2.Rodrigues(T[:3, :3].T @ Tm[:3, :3])[0].ravel()])
    return e[:3], float(np.linalg.norm(e[3:])), float(e @ np.linalg.solve(res.covariance[0], e))


def test_a_binned_region_puts_the_board_where_it_is():
    """Binning is averaging b x b pixels: a full-resolution render, cropped to the region and
    block-averaged, measured with the reduced camera, gives the rendered pose. ROS's
    image_geometry convention (cx' = (cx - x0) / b, without (b - 1)/2) puts it 0.4 mm off."""
    K = np.array([[1600.0, 0, 639.5], [0, 1600.0, 479.5], [0, 0, 1]])
    x0, y0, w, h, b = 200, 120, 800, 600, 2
    for ros1 in (False, True):
        cam = camera_from_info(info(ros1, K=K, D=np.zeros(5), binning=(b, b),
                                    roi=(x0, y0, w, h)), rectified=False)
        assert cam.bag_size == (400, 300)
        np.testing.assert_allclose(cam.camera.K, [[800, 0, 219.5], [0, 800, 179.5], [0, 0, 1]])
    ros_K = np.diag([1 / b, 1 / b, 1]) @ (K - np.array([[0, 0, x0], [0, 0, y0], [0, 0, 0]]))
    full = CameraIntrinsics(1280, 960, K)
    for k, (tx, ty, off) in enumerate([(20, -15, (0.0, 0.0)), (25, 10, (-0.01, -0.01))]):
        T = synth.board_pose(1.2, tx, ty)
        T[:2, 3] += off
        img = synth.render_view(full, BOARD, T, supersample=4, noise_sigma=1.0, seed=k)
        binned = img[y0:y0 + h, x0:x0 + w].astype(float).reshape(h // b, b, w // b, b)
        binned = np.rint(binned.mean(axis=(1, 3))).astype(np.uint8)
        dp, dr, d2 = pose_error(measure_views([binned], BOARD, cam.camera, workers=1,
                                              progress=False), T)
        assert np.abs(dp[:2]).max() < 2e-5 and abs(dp[2]) < 1e-4 and d2 < 25, (dp, d2)
        dp_ros, _, d2_ros = pose_error(measure_views(
            [binned], BOARD, CameraIntrinsics(400, 300, ros_K), workers=1, progress=False), T)
        assert np.abs(dp_ros[:2]).min() > 3e-4 and d2_ros > 1000  # 0.38-0.39 mm, d2 1e4


# a fisheye of about 150 degrees across (f 420 px at 1280x960); P a 380 px pinhole, which
# the import rectified to before it measured through the lens itself
FISH_K = np.array([[420.0, 0, 639.5], [0, 420.0, 479.5], [0, 0, 1]])
FISH_D = np.array([0.05, -0.01, 0.003, -0.0005])
FISH_P = np.hstack([np.array([[380.0, 0, 640], [0, 380, 480], [0, 0, 1]]), np.zeros((3, 1))])


def test_fisheye_views_are_measured_through_their_own_lens():
    """An equidistant lens's raw views (rendered through OpenCV's fisheye model by the test's
    own renderer) are measured as they are, through `rmc.camera`'s equidistant model, to the
    rendered pose; closer than when rectified to the pinhole P first (what the import did
    before); and read as plumb_bob (4 coefficients taken for k1, k2, p1, p2) no view measures."""
    cam = camera_from_info(info(K=FISH_K, D=FISH_D, P=FISH_P, model="equidistant"),
                           rectified=False)
    assert cam.camera.equidistant and cam.info["images"] == "raw"
    np.testing.assert_array_equal(cam.camera.K, FISH_K)
    np.testing.assert_array_equal(cam.camera.dist, FISH_D)
    pinhole = CameraIntrinsics(1280, 960, FISH_P[:, :3])
    maps = cv2.fisheye.initUndistortRectifyMap(FISH_K, FISH_D, np.eye(3), pinhole.K,
                                               (1280, 960), cv2.CV_32FC1)
    native, rectified = [], []
    for k, (dist, tx, ty, off) in enumerate([(0.5, 20, -15, (0.0, 0.0)),
                                             (0.45, 35, 10, (-0.2, -0.1)),
                                             (0.65, 5, 35, (0.2, 0.15))]):
        T = synth.board_pose(dist, tx, ty)
        T[:2, 3] += off
        raw = synth.render_view(CameraIntrinsics(1280, 960, FISH_K), BOARD, T, fisheye=FISH_D,
                                supersample=4, noise_sigma=1.0, seed=k)
        dp, dr, d2 = pose_error(measure_views([raw], BOARD, cam.camera, workers=1,
                                              progress=False), T)
        assert np.linalg.norm(dp) < 4e-5 and np.rad2deg(dr) < 0.03 and d2 < 16.8, (dp, dr, d2)
        native.append(np.linalg.norm(dp))
        rect = cv2.remap(raw, maps[0], maps[1], cv2.INTER_LANCZOS4)
        rectified.append(np.linalg.norm(pose_error(measure_views(
            [rect], BOARD, pinhole, workers=1, progress=False), T)[0]))
        wrong = measure_views([raw], BOARD, CameraIntrinsics(1280, 960, FISH_K, FISH_D),
                              workers=1, progress=False)
        assert len(wrong.pose_id) == 0
        assert wrong.rejections[0].reason in (RejectReason.REPROJECTION,
                                              RejectReason.POSE_UNCERTAIN)
    # 0.013, 0.021, 0.032 mm against 0.021, 0.023, 0.036 (30 views: median 0.031 against
    # 0.050 mm, docs/camera.md)
    assert all(n < r for n, r in zip(native, rectified)), (native, rectified)


def test_rectified_images_take_P_and_raw_ones_K_and_D():
    K = np.array([[500.0, 0, 320], [0, 505, 240], [0, 0, 1]])
    P = np.array([[480.0, 0, 322, 0], [0, 482, 238, 0], [0, 0, 1, 0]])
    D = [-0.2, 0.05, 0.001, -0.001, 0.0]
    msg = info(K=K, D=D, P=P, size=(640, 480))
    rect = camera_from_info(msg, rectified=True)
    np.testing.assert_array_equal(rect.camera.K, P[:, :3])
    assert rect.camera.dist.size == 0 and rect.info["camera"] == "P"
    raw = camera_from_info(msg, rectified=False)
    np.testing.assert_array_equal(raw.camera.K, K)
    np.testing.assert_array_equal(raw.camera.dist, D)
    rat = camera_from_info(info(K=K, D=np.arange(8) * 1e-3, model="rational_polynomial",
                                size=(640, 480)), rectified=False)
    assert rat.camera.dist.size == 8
    assert rectified_topic("/camera/image_rect") and rectified_topic("/cam/image_rect_color/")
    assert not rectified_topic("/camera/image_raw") and not rectified_topic("/rect/image")


@pytest.mark.parametrize("kw,rectified,message", [
    ({"model": "kannala_brandt", "D": [0.1, 0, 0, 0]}, False,
     "distortion_model 'kannala_brandt' is not one rmc reads (expected plumb_bob, "
     "rational_polynomial, equidistant)"),
    ({"model": "equidistant", "D": [0.1, 0, 0, 0, 0]}, False,
     "distortion_model equidistant with 5 coefficients in D (expected 4)"),
    ({"model": "", "D": [0.1, 0, 0, 0, 0]}, False, "distortion_model '' is not one rmc reads"),
    ({"roi": (1000, 0, 400, 300)}, False,
     "roi 400x300 at (1000, 0) does not lie in the calibrated 1280x960 image"),
    ({"P": np.zeros((3, 4))}, True, "P is zero or not 3x4, and rectified images need it"),
    ({"K": np.zeros((3, 3))}, False, "K is all zero (the camera is not calibrated)"),
])
def test_a_camera_info_rmc_cannot_read_says_why(kw, rectified, message):
    kw = {"K": FISH_K, **kw}
    with pytest.raises(ValueError) as exc:
        camera_from_info(info(**kw), rectified=rectified)
    assert message in str(exc.value) and "\n" not in str(exc.value)


def test_a_fisheye_bag_imports_with_its_own_lens(tmp_path):
    """Through rmc-import's function: the written image is the bag's image as it was, the
    dataset's camera the equidistant K and D, and dataset.yaml says how it was taken."""
    from bagfiles import WAM_JOINTS, stop_and_go, write_bag

    from rmc.bag import import_bag
    from rmc.dataset import read_dataset
    from rmc.dh import DHTable

    K = np.array([[30.0, 0, 15.5], [0, 30, 11.5], [0, 0, 1]])
    P = np.array([[25.0, 0, 16, 0], [0, 25, 12, 0], [0, 0, 1, 0]])
    D = np.array([0.1, -0.02, 0.0, 0.0])
    rng = np.random.default_rng(3)
    stills = [rng.integers(0, 256, (24, 32), dtype=np.uint8) for _ in range(3)]
    rec = stop_and_go(rng.uniform(-1, 1, (3, 7)))
    write_bag(tmp_path / "b", "db3", rec, still_image=lambda k: stills[k],
              moving_image=np.zeros((24, 32), np.uint8), K=K, dist=D, encoding="mono8",
              camera_info={"distortion_model": "equidistant", "P": P})
    res = import_bag(tmp_path / "b", tmp_path / "ds", joint_names=WAM_JOINTS,
                     nominal_dh=DHTable(np.eye(9, 4)), joint_limits_rad=np.tile([-2.0, 2], (7, 1)),
                     board=BOARD)
    assert res.camera_how == "raw images: camera_info's K and D (equidistant)"
    ds = read_dataset(tmp_path / "ds")
    assert ds.camera.distortion_model == "equidistant"
    np.testing.assert_array_equal(ds.camera.K, K)
    np.testing.assert_array_equal(ds.camera.dist, D)
    for k, name in enumerate(ds.poses.image):
        np.testing.assert_array_equal(
            cv2.imread(str(tmp_path / "ds" / name), cv2.IMREAD_UNCHANGED), stills[k])
    meta = yaml.safe_load((tmp_path / "ds/dataset.yaml").read_text())
    assert meta["camera"]["distortion_model"] == "equidistant"
    assert meta["camera_info"] == {"distortion_model": "equidistant", "binning": [1, 1],
                                   "roi": [0, 0, 32, 24], "calibrated_size": [32, 24],
                                   "images": "raw", "camera": "K, D"}
