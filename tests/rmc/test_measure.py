"""Tests of rmc.measure on exactly rendered synthetic views (no MuJoCo).

Views: 1280x960, vertical field of view 30 deg (fx = fy = 1791 px), the 9x6-corner board with
35 mm squares and a 20 mm white margin, 1.6-2.4 m away (a square spans 26-40 px), grey-level
noise sigma 1. Bounds: corners within 0.1 px RMS of the projected true corners, PnP poses
within 1 mm and 0.05 deg of the true ones (measured: 0.04 px, 0.2 mm, 0.02 deg).
"""

from __future__ import annotations

import cv2
import numpy as np
import pytest

from conftest import load_helper
from rmc.camera import BoardSpec, CameraIntrinsics, project
from rmc.geometry import invert, so3_log
from rmc.measure import (
    RejectReason,
    ViewRejected,
    calibrate_intrinsics,
    detect_corners,
    estimate_pose,
    measure_views,
)

synth = load_helper("rmc/synthetic_chessboard.py")

CAMERA = CameraIntrinsics.from_fovy(1280, 960, 30.0)
BOARD = BoardSpec(9, 6, 0.035, origin_square="white")
X_BOARD = BOARD.object_points()

# (distance m, tilt about x deg, tilt about y deg, spin about the normal deg, centre offset m)
POSES = [
    (2.0, 25.0, -20.0, 5.0, (0.10, -0.05)),
    (1.6, -35.0, 10.0, 120.0, (-0.15, 0.10)),
    (2.4, 10.0, 40.0, -60.0, (0.05, 0.12)),
    (1.8, -20.0, -35.0, 185.0, (-0.05, -0.10)),
    (2.2, 40.0, 5.0, -150.0, (0.15, 0.05)),
    (1.7, 0.0, -40.0, 30.0, (0.0, 0.0)),
]


def _rms_px(a: np.ndarray, b: np.ndarray) -> float:
    return float(np.sqrt(np.mean(np.sum((a - b) ** 2, axis=-1))))


def _perturbed(T: np.ndarray, dp_m: float, dangle_deg: float, seed: int) -> np.ndarray:
    """T with a random translation of dp_m and rotation of dangle_deg (a nominal-model guess)."""
    from rmc.geometry import so3_exp

    rng = np.random.default_rng(seed)
    u, w = rng.normal(size=3), rng.normal(size=3)
    T2 = T.copy()
    T2[:3, 3] += dp_m * u / np.linalg.norm(u)
    T2[:3, :3] = so3_exp(np.deg2rad(dangle_deg) * w / np.linalg.norm(w)) @ T[:3, :3]
    return T2


def _spun_about_centre(T: np.ndarray, angle_deg: float) -> np.ndarray:
    """T with the board turned by angle_deg about its normal through the board's centre."""
    from rmc.geometry import rot_z, transform

    c = np.array([(BOARD.cols - 1) * BOARD.square_m / 2, (BOARD.rows - 1) * BOARD.square_m / 2, 0])
    T_c = transform(np.eye(3), c)
    return T @ T_c @ transform(rot_z(np.deg2rad(angle_deg)), np.zeros(3)) @ invert(T_c)


@pytest.fixture(scope="module")
def views():
    """[(image, T_cam_board_true)] for POSES."""
    out = []
    for k, (d, tx, ty, spin, off) in enumerate(POSES):
        T = synth.board_pose(d, tx, ty, spin, off, BOARD)
        out.append((synth.render_view(CAMERA, BOARD, T, noise_sigma=1.0, seed=k), T))
    return out


def test_renderer_area_samples_the_board_exactly():
    # the fixture itself: pixels near corners against 4096 random points of each pixel (an
    # unbiased area estimate, good to 1.6 grey levels), with the texture convention (square
    # (-1, -1) white) and OpenCV's pixel centres
    T = synth.board_pose(*POSES[0][:4], POSES[0][4], BOARD)
    img = synth.render_view(CAMERA, BOARD, T)
    H_board_img = np.linalg.inv(synth.image_from_board(CAMERA, T))
    uv = project(CAMERA, T, X_BOARD)
    rng = np.random.default_rng(0)
    diffs = []
    for k in rng.integers(0, len(uv), 60):
        u, v = np.rint(uv[k] + rng.uniform(-2, 2, 2)).astype(int)
        U, V = u + rng.uniform(-0.5, 0.5, 4096), v + rng.uniform(-0.5, 0.5, 4096)
        p = H_board_img @ np.stack([U, V, np.ones(U.size)])
        i, j = np.floor(p[0] / p[2] / BOARD.square_m), np.floor(p[1] / p[2] / BOARD.square_m)
        expected = 25 + 200 * np.mean((i + j) % 2 == 0)
        diffs.append(float(img[v, u]) - expected)
    diffs = np.array(diffs)
    # 64 samples a pixel: one is 200/64 = 3 grey levels; no bias
    assert np.abs(diffs).max() < 20.0
    assert np.sqrt(np.mean(diffs**2)) < 5.0
    assert abs(diffs.mean()) < 1.0
    assert np.abs(diffs).max() > 0.0  # the pixels sampled do straddle edges


@pytest.mark.parametrize("supersample", [4, 8])
def test_renderer_places_an_edge_along_a_pixel_column_to_a_fraction_of_its_grid(supersample):
    # a board square-on: its vertical edges run along pixel columns, where a square grid of
    # S x S samples would put every pixel of an edge at the same multiple of 1/S px. The white
    # share summed along a row across one edge is the edge's distance from the window's end.
    board = BoardSpec(9, 6, 0.035, origin_square="white")
    worst = 0.0
    for shift_m in np.linspace(0.0, 2.0 / 1791.0, 9)[:-1]:  # eight phases across a pixel
        T = synth.board_pose(2.0, 0.0, 0.0, 0.0, (shift_m, 0.0), board)
        img = synth.render_view(CAMERA, board, T, supersample=supersample).astype(float)
        corner = project(CAMERA, T, board.object_points()[[20]])[0]   # corner (2, 2)
        step = project(CAMERA, T, board.object_points()[[21]])[0] - corner
        v = int(np.rint(corner[1] - 0.5 * step[0]))                   # mid-square row
        u_a = int(np.floor(corner[0] - 0.4 * step[0]))
        u_b = int(np.ceil(corner[0] + 0.4 * step[0]))
        white = (img[v, u_a:u_b + 1] - 25.0) / 200.0
        # along that row the square left of the corner's column is white or black
        edge = (u_a - 0.5) + (white.sum() if white[0] > 0.5 else (u_b - u_a + 1) - white.sum())
        worst = max(worst, abs(edge - corner[0]))
    assert worst < 0.5 / supersample**2 + 0.01  # a square grid: up to 1/(2S) px


def test_front_side_has_positive_orientation():
    # the handedness rule of detect_corners: (c1 - c0) x (c_cols - c0) > 0 in pixels
    for d, tx, ty, spin, off in POSES:
        grid = project(CAMERA, synth.board_pose(d, tx, ty, spin, off, BOARD), X_BOARD)
        grid = grid.reshape(BOARD.rows, BOARD.cols, 2)
        ex, ey = grid[0, -1] - grid[0, 0], grid[-1, 0] - grid[0, 0]
        assert ex[0] * ey[1] - ex[1] * ey[0] > 0


def test_corners_accurate_and_in_object_point_order(views):
    for k, (img, T) in enumerate(views):
        truth = project(CAMERA, T, X_BOARD)
        pred = _perturbed(T, 0.01, 1.0, seed=k)  # a nominal model off by 1 cm and 1 deg
        with_pred = detect_corners(img, BOARD, camera=CAMERA, T_cam_board_pred=pred)
        by_colour = detect_corners(img, BOARD)
        # with a prediction the board is found on the rectified canvas, without on the image
        for det, method in ((with_pred, "rectified+subpix"), (by_colour, "sb@0.5+subpix")):
            # the coarse pass alone is 0.1-0.4 px off; a flipped order is 100s of px off
            assert _rms_px(det.corners_px, truth) <= 0.1
            assert np.abs(det.corners_px - truth).max() < 0.35
            assert det.method == method
        # the board's own colours decide; the prediction agrees
        assert with_pred.order_source == "colour" and with_pred.colour_agrees is True
        assert by_colour.order_source == "colour"
        # the renderer's texture has the default origin_square="white" convention
        assert with_pred.colour_agrees is True
        # the colour rule does decide: the other convention gives the other order
        black = detect_corners(img, BOARD, origin_square="black")
        assert _rms_px(black.corners_px[::-1], truth) <= 0.1


def test_mirrored_detector_output_is_turned_right(views, monkeypatch):
    # OpenCV 5.1's detectors return right-handed grids; the guard must still undo a mirror
    import rmc.measure.detect as measure

    real = measure._find_sb

    def mirrored(gray, board, flags):
        c = real(gray, board, flags)
        return None if c is None else c.reshape(board.rows, board.cols, 2)[::-1].reshape(-1, 2)

    monkeypatch.setattr(measure, "_find_sb", mirrored)
    img, T = views[1]
    det = detect_corners(img, BOARD, camera=CAMERA, T_cam_board_pred=T)
    assert _rms_px(det.corners_px, project(CAMERA, T, X_BOARD)) <= 0.1


def test_sb_accuracy_method_agrees(views):
    img, T = views[0]
    det = detect_corners(img, BOARD, method="sb_accuracy")
    assert det.method == "sb-accuracy"
    assert _rms_px(det.corners_px, project(CAMERA, T, X_BOARD)) <= 0.15


def test_pose_from_detected_corners(views):
    # at 1.6-2.4 m, corners within 0.04 px give poses within 0.2 mm and 0.02 deg here;
    # the bounds leave a margin of 5 and 2.5
    for img, T in views:
        det = detect_corners(img, BOARD)
        T_est, rms = estimate_pose(det.corners_px, BOARD, CAMERA)
        dT = invert(T) @ T_est
        assert np.linalg.norm(T_est[:3, 3] - T[:3, 3]) < 1.0e-3  # m
        assert np.rad2deg(np.linalg.norm(so3_log(dT[:3, :3]))) < 0.05  # deg
        assert 0.003 < rms < 0.12  # px: the residual of real noise, not zero, not a misfit


def test_pose_exact_with_distortion():
    cam = CameraIntrinsics(1280, 960, CAMERA.K, [-0.2, 0.05, 1e-3, -5e-4, 0.01])
    T = synth.board_pose(2.0, 30.0, -25.0, 40.0, (0.2, -0.1), BOARD)
    T_est, rms = estimate_pose(project(cam, T, X_BOARD), BOARD, cam)
    assert np.abs(T_est - T).max() < 1e-8
    assert rms < 1e-6
    # the distortion is used: read as a pinhole's, the same pixels put the board 17 mm off
    T_pinhole, _ = estimate_pose(project(cam, T, X_BOARD), BOARD, CAMERA)
    assert np.linalg.norm(T_pinhole[:3, 3] - T[:3, 3]) > 5e-3


def test_board_turned_180_deg_in_plane_gets_the_right_order():
    T = synth.board_pose(2.0, 15.0, -25.0, 185.0, (0.05, 0.05), BOARD)
    img = synth.render_view(CAMERA, BOARD, T, noise_sigma=1.0, seed=7)
    truth = project(CAMERA, T, X_BOARD)
    det = detect_corners(img, BOARD, camera=CAMERA, T_cam_board_pred=_perturbed(T, 0.01, 2.0, 1))
    assert _rms_px(det.corners_px, truth) <= 0.1
    T_est, _ = estimate_pose(det.corners_px, BOARD, CAMERA)
    assert np.linalg.norm(T_est[:3, 3] - T[:3, 3]) < 1.5e-3
    assert det.order_source == "colour" and det.colour_agrees is True
    # a prediction that clearly contradicts the corner colours (a mirrored or turned texture,
    # a wrong mount) rejects the view instead of returning a pose off by the board's diagonal
    with pytest.raises(ViewRejected) as e:
        detect_corners(img, BOARD, camera=CAMERA, T_cam_board_pred=_spun_about_centre(T, 180.0))
    assert e.value.reason is RejectReason.ORDER_AMBIGUOUS and "opposite orders" in str(e.value)


def test_ambiguous_prediction_leaves_the_order_to_the_colours():
    T = synth.board_pose(2.0, 0.0, 0.0, 0.0, (0.0, 0.0), BOARD)
    img = synth.render_view(CAMERA, BOARD, T, noise_sigma=1.0)
    # a quarter turn (a nominal model far off, as with the paper's 7.theta ~ 62 deg): both
    # orderings are equally far from the predicted corners, the colours still decide
    det = detect_corners(img, BOARD, camera=CAMERA, T_cam_board_pred=_spun_about_centre(T, 90.0))
    assert det.order_source == "colour" and det.colour_agrees is None
    assert _rms_px(det.corners_px, project(CAMERA, T, X_BOARD)) <= 0.1


def test_partial_board_with_prediction_says_outside():
    T = synth.board_pose(2.0, 10.0, -10.0, 5.0, (0.62, 0.0), BOARD)
    img = synth.render_view(CAMERA, BOARD, T, noise_sigma=1.0)
    with pytest.raises(ViewRejected) as e:
        detect_corners(img, BOARD, camera=CAMERA, T_cam_board_pred=T)
    assert e.value.reason is RejectReason.OUTSIDE_FRAME
    assert "predicted corners outside" in e.value.detail


def test_measure_views_rejects_with_reasons(views, tmp_path):
    good_img, T_good = views[0]
    good_png = tmp_path / "good.png"
    cv2.imwrite(str(good_png), good_img)
    corrupt = tmp_path / "corrupt.png"
    corrupt.write_bytes(good_png.read_bytes()[:2000])  # truncated in its image data
    T_half = synth.board_pose(2.0, 10.0, -10.0, 5.0, (0.62, 0.0), BOARD)  # 9 of 54 outside
    half = synth.render_view(CAMERA, BOARD, T_half, noise_sigma=1.0)
    blank = np.full((960, 1280), 128, np.uint8) + np.random.default_rng(0).integers(
        0, 3, (960, 1280), dtype=np.uint8)
    inputs = [good_png, blank, corrupt, tmp_path / "missing.png", half,
              synth.clutter_view(CAMERA, seed=3), good_img[:480], good_img]
    ids = [10, 11, 12, 13, 14, 15, 16, 17]
    res = measure_views(inputs, BOARD, CAMERA, pose_ids=ids, workers=1, progress=False)
    reasons = {r.pose_id: r.reason for r in res.rejections}
    assert reasons == {11: RejectReason.BLANK_IMAGE, 12: RejectReason.CORRUPT_IMAGE,
                       13: RejectReason.FILE_MISSING, 14: RejectReason.OUTSIDE_FRAME,
                       15: RejectReason.BOARD_NOT_FOUND, 16: RejectReason.IMAGE_SIZE}
    assert reasons[11] == "blank image"  # the reason reads as text too
    (folder := tmp_path / "a_folder.png").mkdir()    # an image path that is a folder
    (r,) = measure_views([folder], BOARD, CAMERA, workers=1, progress=False).rejections
    assert r.reason is RejectReason.FILE_MISSING and r.detail == \
        f"{folder} is a folder, not an image file"
    assert list(res.pose_id) == [10, 17]
    assert res.T_cam_board.shape == (2, 4, 4) and res.corners_px.shape == (2, 54, 2)
    assert np.linalg.norm(res.T_cam_board[0, :3, 3] - T_good[:3, 3]) < 1.5e-3
    # the PNG round trip is lossless: file and array give the same pose
    assert np.allclose(res.T_cam_board[0], res.T_cam_board[1], atol=1e-12)
    assert np.allclose(res.pose_vectors[:, :3], res.T_cam_board[:, :3, 3])

    strict = measure_views([good_img], BOARD, CAMERA, max_reproj_px=0.01, workers=1,
                           progress=False)
    assert len(strict.pose_id) == 0
    (r,) = strict.rejections
    assert r.pose_id == 0 and r.reason is RejectReason.REPROJECTION and "> 0.01 px" in r.detail


def test_measure_views_in_processes(views, tmp_path):
    # 17 views (> 8 per worker: a process pool): the 6 files, each listed up to 3 times
    paths = []
    for k, (img, _) in enumerate(views):
        paths.append(tmp_path / f"{k}.png")
        cv2.imwrite(str(paths[-1]), img)
    pick = [k % len(views) for k in range(17)]
    T_pred = np.array([_perturbed(views[k][1], 0.01, 1.0, k) for k in pick])
    T_pred[3] = np.nan  # no prediction for one view: ordered by colour
    inputs = [paths[k] for k in pick]
    pooled = measure_views(inputs, BOARD, CAMERA, T_cam_board_pred=T_pred, workers=2,
                           progress=False)
    assert list(pooled.pose_id) == list(range(17)) and pooled.rejections == ()
    truth = np.array([views[k][1] for k in pick])
    assert np.abs(pooled.T_cam_board[:, :3, 3] - truth[:, :3, 3]).max() < 1.0e-3
    # the same file gives the same pose in whichever process measured it
    assert np.allclose(pooled.T_cam_board[0], pooled.T_cam_board[6], atol=1e-12)
    assert np.allclose(pooled.T_cam_board[1], pooled.T_cam_board[13], atol=1e-12)


def test_calibrate_intrinsics_from_the_views(views):
    corners = [detect_corners(img, BOARD).corners_px for img, _ in views]
    cam = calibrate_intrinsics(corners, BOARD, (1280, 960), n_dist=0, fix_aspect_ratio=True)
    K = CAMERA.K
    # fx = 1791 px, found within 0.1 %; the principal point within 3 px
    assert abs(cam.K[0, 0] / K[0, 0] - 1) < 0.005
    assert abs(cam.K[1, 1] / K[1, 1] - 1) < 0.005
    assert np.abs(cam.K[:2, 2] - K[:2, 2]).max() < 6.0
    assert np.all(cam.dist == 0)
