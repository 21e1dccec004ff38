"""The measurement's answers to issue 11's hard views, on exact synthetic renders: the
rectified search, the quick rejection of a partly hidden board, the ChArUco refinement in the
markers' clean window and the smoothed cornerSubPix."""

from __future__ import annotations

import numpy as np
import pytest

from conftest import load_helper
from rmc.camera import BoardSpec, CameraIntrinsics, project
from rmc.measure import RejectReason, ViewRejected, detect_corners
from rmc.measure.detect import _charuco_detector, refine_charuco, subpix_smoothing_px
from rmc.targets import CharucoSpec

synth = load_helper("rmc/synthetic_chessboard.py")
CAMERA = CameraIntrinsics.from_fovy(1280, 960, 24.0)
BOARD = BoardSpec(9, 6, 0.04, "white")


def _shifted(T: np.ndarray, dx_m: float) -> np.ndarray:
    T = T.copy()
    T[0, 3] += dx_m
    return T


@pytest.mark.parametrize("tilt_deg", [20.0, 68.0])
def test_rectified_search_with_a_prediction_and_the_image_search_without(tilt_deg):
    T = synth.board_pose(2.0, tilt_deg, -10.0, 5.0, (0.02, -0.03), BOARD)
    img = synth.render_view(CAMERA, BOARD, T, noise_sigma=1.0, supersample=4)
    truth = project(CAMERA, T, BOARD.object_points())
    near = detect_corners(img, BOARD, camera=CAMERA, T_cam_board_pred=_shifted(T, 0.008))
    assert near.method == "rectified+subpix"
    # a prediction three squares off: the canvas shows part of the board, which is placed on
    # it by the image (`_choose_placement`), or the image search finds it
    off = detect_corners(img, BOARD, camera=CAMERA, T_cam_board_pred=_shifted(T, 0.12))
    assert off.method.split("+")[0] in ("rectified-completed", "sb@0.5")
    # ten squares off: the canvas misses the board, the image search finds it
    far = detect_corners(img, BOARD, camera=CAMERA, T_cam_board_pred=_shifted(T, 0.35))
    assert far.method.split("+")[0] in ("sb@0.5", "classic@0.5", "sb@1")
    for det in (near, off, far):
        assert np.abs(det.corners_px - truth).max() < 0.2


def test_partly_hidden_board_is_rejected_on_the_canvas():
    T = synth.board_pose(2.0, 15.0, -10.0, 5.0, (0.0, 0.0), BOARD)
    c = project(CAMERA, T, BOARD.object_points()[[22]])[0]  # a bar over an inner corner
    bar = [np.array([c + (-30, -400), c + (30, -400), c + (30, 400), c + (-30, 400)])]
    img = synth.render_view(CAMERA, BOARD, T, noise_sigma=1.0, supersample=4, occluders=bar)
    with pytest.raises(ViewRejected) as e:
        detect_corners(img, BOARD, camera=CAMERA, T_cam_board_pred=_shifted(T, 0.006))
    assert e.value.reason is RejectReason.INCOMPLETE_CORNERS
    assert "where the nominal prediction puts the board" in e.value.detail


def test_smoothing_is_a_quarter_of_the_half_window_in_half_pixels():
    assert subpix_smoothing_px(np.array([1, 2, 3, 4, 5, 6, 20])).tolist() == \
        [0.0, 0.5, 0.5, 1.0, 1.0, 1.5, 1.5]


def test_charuco_corners_refined_in_the_clean_window_are_closer_to_the_truth():
    board = CharucoSpec((10, 7), 0.04, 0.028, "DICT_5X5_100")
    _, detector = _charuco_detector(board)
    raw, refined = [], []
    for k, (tx, ty) in enumerate([(30, -20), (-40, 15), (10, 45), (-25, -35)]):
        T = synth.board_pose(2.0, tx, ty, 10.0 + 40 * k, (0.0, 0.0))
        img = synth.render_view(CAMERA, board, T, noise_sigma=1.5, blur_sigma_px=0.6,
                                supersample=4, seed=k)
        uv, ids, _, _ = detector.detectBoard(img)
        ids = ids.reshape(-1)
        uv = uv.reshape(-1, 2).astype(float)
        truth = project(CAMERA, T, board.object_points()[ids])
        raw += np.linalg.norm(uv - truth, axis=1).tolist()
        refined += np.linalg.norm(refine_charuco(img, board, ids, uv) - truth, axis=1).tolist()
    assert len(raw) >= 150
    assert np.quantile(refined, 0.95) < 0.8 * np.quantile(raw, 0.95)
    assert np.quantile(refined, 0.95) <= 0.1


def test_charuco_corners_are_unbiased_where_the_clean_paper_is_a_few_pixels():
    """At 2 m the default ChArUco board (30 mm squares, 22 mm markers) leaves 4 mm of clean
    paper between a square edge and its marker, 3-4 px: the edges' gradient centroid in a
    strip that narrow followed the pixel rows it held and spread these 10 random views'
    corners by +54 +- 14 ppm about their centre (median error 0.029 px). The X-junction model
    puts them at +5 +- 4 ppm and 0.010 px (exact area-sampled renders, 1 grey level of
    noise)."""
    board = CharucoSpec((12, 9), 0.030, 0.022, "DICT_5X5_100")
    camera = CameraIntrinsics.from_fovy(1280, 960, 30.0)
    _, detector = _charuco_detector(board)
    X = board.object_points()
    rng = np.random.default_rng(0)
    scale_ppm, err = [], []
    for k in range(10):
        T = synth.board_pose(2.0, rng.uniform(-35, 35), rng.uniform(-35, 35),
                             rng.uniform(-180, 180), tuple(rng.uniform(-0.25, 0.25, 2)))
        T[:3, 3] -= T[:3, :3] @ np.r_[X[:, :2].mean(axis=0), 0.0]
        img = synth.render_view(camera, board, T, supersample=4, noise_sigma=1.0, seed=k)
        uv, ids, _, _ = detector.detectBoard(img)
        ids = ids.reshape(-1)
        got = refine_charuco(img, board, ids, uv.reshape(-1, 2).astype(float), camera)
        ok = np.isfinite(got).all(axis=1)
        truth = project(camera, T, X[ids[ok]])
        d = truth - truth.mean(axis=0)           # the corners' spread about their centre
        e = got[ok] - truth
        scale_ppm.append(1e6 * np.sum(e * d) / np.sum(d * d))
        err += np.linalg.norm(e, axis=1).tolist()
    assert len(err) >= 700
    assert abs(np.mean(scale_ppm)) <= 15.0
    assert np.sqrt(np.mean(np.square(err))) <= 0.025 and np.median(err) <= 0.014
