"""Corners under a specular highlight (issue 11): a smooth field added to the print, clipped
at 255. cornerSubPix moves such a corner by a fraction of a pixel (the field's gradient over
the junction's second derivative); the junction model with an additive background and
censored saturated pixels (`rmc.measure.detect.fit_junctions`) puts it back, and a corner it
cannot put is left out with the reason ``glare``. Exact synthetic views
(`synthetic_chessboard.py`) give the truth."""

from __future__ import annotations

import numpy as np
import pytest

from conftest import load_helper
from rmc.camera import BoardSpec, CameraIntrinsics, project
from rmc.dataset import LEFT_OUT_REASONS
from rmc.geometry import pose_vector
from rmc.measure import measure_views
from rmc.measure.detect import _refine_subpix, fit_junctions
from rmc.targets import CharucoSpec

synth = load_helper("rmc/synthetic_chessboard.py")

CAMERA = CameraIntrinsics.from_fovy(1280, 960, 30.0)
CHESSBOARD = BoardSpec(9, 6, 0.035, "white")
CHARUCO = CharucoSpec((10, 7), 0.035, 0.026, "DICT_5X5_100")
GLARE = LEFT_OUT_REASONS.index("glare")
CHI2_6_3SIGMA = 20.06  # chi-square quantile, 6 dof, 0.9973


def _lit_view(board, lit_point_m, peak: float, semi_axes_px=(40.0, 28.0), seed: int = 3):
    """A view 2 m away, tilted, with a highlight centred on board point ``lit_point_m`` (x, y);
    the view, its true pose and the true corners (n_corners, 2) px."""
    X = board.object_points()
    T = synth.board_pose(2.0, 20.0, -15.0, 10.0, (0.02, -0.01))
    T[:3, 3] -= T[:3, :3] @ X.mean(axis=0)
    img = synth.render_view(CAMERA, board, T, supersample=4, noise_sigma=1.0, seed=seed)
    centre = project(CAMERA, T, np.array([[*lit_point_m, 0.0]]))[0]
    return synth.add_highlight(img, centre, semi_axes_px, 0.6, peak), T, project(CAMERA, T, X)


def test_fit_junctions_puts_lit_corners_that_cornersubpix_moves():
    # the highlight's flank over corners (3..5, 2..3): strong gradients, white squares clipped
    s = CHESSBOARD.square_m
    img, _, uv = _lit_view(CHESSBOARD, (4.3 * s, 2.4 * s), peak=170.0)
    grid = uv.reshape(CHESSBOARD.rows, CHESSBOARD.cols, 2)
    ids = np.array([r * CHESSBOARD.cols + c for r in (2, 3) for c in (3, 4, 5)])
    start = uv[ids] + 0.3                                   # a start off by 0.42 px
    half = np.full(len(ids), 10)
    subpix = _refine_subpix(img, start, half)
    e_c = (grid[:, 1:] - grid[:, :-1]).reshape(-1, 2)[0:1].repeat(len(ids), axis=0)
    e_r = (grid[1:] - grid[:-1]).reshape(-1, 2)[0:1].repeat(len(ids), axis=0)
    fit = fit_junctions(img, start, e_c, e_r, half)
    err_subpix = np.linalg.norm(subpix - uv[ids], axis=1)
    err_fit = np.linalg.norm(fit.corners_px - uv[ids], axis=1)
    assert err_subpix.max() > 0.2        # the effect is there: cornerSubPix is pulled off
    assert fit.converged.all()
    assert err_fit.max() < 0.08
    # its own uncertainty is of the size of its error, not orders below
    assert (fit.sigma_px < 0.03).all() and (fit.sigma_px > 0.001).all()


@pytest.mark.parametrize("board", [CHESSBOARD, CHARUCO], ids=["chessboard", "charuco"])
def test_a_view_under_glare_is_measured_to_its_clean_accuracy(board):
    X = board.object_points()
    lit = X[len(X) // 2 + 2, :2] + 0.3 * board.square_m
    img, T, uv = _lit_view(board, lit, peak=190.0)
    measured = board if isinstance(board, CharucoSpec) else board.with_origin_square("auto")
    res = measure_views([img], measured, CAMERA, T_cam_board_pred=T[None], workers=1,
                        progress=False)
    assert not res.rejections and len(res.pose_id) == 1
    corners = res.corners_px[0]
    seen = np.isfinite(corners).all(axis=1)
    err = np.linalg.norm(corners[seen] - uv[seen], axis=1)
    assert err.max() < 0.1                # today's cornerSubPix: up to 0.5 px here
    # every corner the detector found is either used or counted by its reason
    counts = res.corner_counts
    assert counts.used[0] == seen.sum()
    assert counts.used[0] + counts.left_out[0].sum() == counts.detected[0]
    assert counts.left_out[0, GLARE] <= 6
    e = pose_vector(res.T_cam_board[0]) - pose_vector(T)
    assert np.linalg.norm(e[:3]) < 0.5e-3
    assert e @ np.linalg.solve(res.covariance[0], e) <= CHI2_6_3SIGMA


def test_a_highlight_that_defeats_the_grid_detector_leaves_only_its_core_out():
    # a saturating highlight over a square: SB finds only part of the grid on the rectified
    # canvas; the grid is completed from the lattice of the corners found, the lit ones are
    # put by the junction model and those under the saturated core left out as glare (before:
    # "incomplete corner set", the view lost)
    s = CHESSBOARD.square_m
    img, T, uv = _lit_view(CHESSBOARD, (4 * s, 2 * s), peak=500.0, semi_axes_px=(25.0, 18.0))
    res = measure_views([img], CHESSBOARD.with_origin_square("auto"), CAMERA,
                        T_cam_board_pred=T[None], workers=1, progress=False)
    assert not res.rejections
    corners = res.corners_px[0]
    seen = np.isfinite(corners).all(axis=1)
    assert np.linalg.norm(corners[seen] - uv[seen], axis=1).max() < 0.1
    assert 1 <= res.corner_counts.left_out[0, GLARE] == (~seen).sum() <= 6
    # the corners left out lie under the saturated core
    gone = np.rint(uv[~seen]).astype(int)
    assert (img[gone[:, 1], gone[:, 0]] >= 250).all()
    e = pose_vector(res.T_cam_board[0]) - pose_vector(T)
    assert np.linalg.norm(e[:3]) < 0.5e-3
    assert e @ np.linalg.solve(res.covariance[0], e) <= CHI2_6_3SIGMA


def test_the_arm_over_a_board_whose_white_clips_is_no_highlight():
    """An exposure that clips the white squares everywhere puts saturated pixels next to every
    corner, the arm's too. A grey bar over a corner is then still the arm: the corner is not
    left out as glare (the junction check rejects the view for it), and a real highlight on
    the same clipped board still is."""
    import rmc.measure.detect as detect

    X = CHESSBOARD.object_points()
    T = synth.board_pose(2.0, 20.0, -15.0, 10.0, (0.02, -0.01))
    T[:3, 3] -= T[:3, :3] @ X.mean(axis=0)
    uv = project(CAMERA, T, X)
    grid = uv.reshape(CHESSBOARD.rows, CHESSBOARD.cols, 2)
    hidden = 2 * CHESSBOARD.cols + 4                      # an inner corner
    c, n = uv[hidden], np.array([9.0, 0.0])
    d = np.array([0.0, 1.0])
    bar = [np.array([c - 400 * d - n, c - 400 * d + n, c + 9 * d + n, c + 9 * d - n])]
    img = synth.render_view(CAMERA, CHESSBOARD, T, supersample=4, noise_sigma=1.0, seed=5,
                            black=12.0, white=262.0, occluders=bar, occluder_grey=60.0)
    assert np.median(img[img > 128]) == 255              # the print's white is clipped
    half = np.full(CHESSBOARD.n_corners, 5)
    _, _, out = detect._refine_glare(img, grid, half)
    assert not out.any()
    ok, _ = detect.junction_check(img, grid)
    assert not ok.reshape(-1)[hidden]
    res = measure_views([img], CHESSBOARD, CAMERA, workers=1, progress=False)
    assert len(res.pose_id) == 0 and res.rejections[0].reason.value in (
        "corners hidden", "incomplete corner set")
    # a highlight saturating the black print about another corner is still handled as one
    lit = synth.add_highlight(img, uv[CHESSBOARD.cols + 1], (30.0, 24.0), 0.6, 250.0)
    fitted, ok, out = detect._refine_glare(lit, grid, half)
    assert (ok | out).reshape(-1)[CHESSBOARD.cols + 1] and not out.reshape(-1)[hidden]
    put = ok.reshape(-1)
    assert np.abs(fitted.reshape(-1, 2)[put] - uv[put]).max() < 0.15  # 0.12 px: both clip
