"""Tests of the measurement on boards, phases and views that the project did not make: the
chessboard's colour phase (given and voted), ChArUco boards partly hidden, hidden chessboard
corners, the robust pose and its covariance. Synthetic views as in test_measure.py (1280x960,
30 deg vertical field of view, boards 1.6-2.4 m away, exact area-sampled rendering)."""

from __future__ import annotations

import numpy as np
import pytest
from scipy.stats import chi2

from conftest import load_helper
from rmc.camera import BoardSpec, CameraIntrinsics, project
from rmc.geometry import invert, so3_exp, so3_log
from rmc.measure import (
    PhaseUndecided,
    RejectReason,
    decide_phase,
    fit_pose,
    measure_views,
)
from rmc.measure.detect import locate_chessboard
from rmc.measure.rejections import ViewRejected
from rmc.targets import CharucoSpec

synth = load_helper("rmc/synthetic_chessboard.py")

CAMERA = CameraIntrinsics.from_fovy(1280, 960, 30.0)
POSES = [
    (2.0, 25.0, -20.0, 5.0, (0.10, -0.05)),
    (1.6, -35.0, 10.0, 120.0, (-0.15, 0.10)),
    (2.4, 10.0, 40.0, -60.0, (0.05, 0.12)),
    (1.8, -20.0, -35.0, 185.0, (-0.05, -0.10)),
]
CHARUCO = CharucoSpec((10, 7), 0.035, 0.026, "DICT_5X5_100")


def _perturbed(T: np.ndarray, dp_m: float, dangle_deg: float, seed: int) -> np.ndarray:
    rng = np.random.default_rng(seed)
    u, w = rng.normal(size=3), rng.normal(size=3)
    T2 = T.copy()
    T2[:3, 3] += dp_m * u / np.linalg.norm(u)
    T2[:3, :3] = so3_exp(np.deg2rad(dangle_deg) * w / np.linalg.norm(w)) @ T[:3, :3]
    return T2


def _turned(T: np.ndarray, board: BoardSpec, angle_rad: float = np.pi) -> np.ndarray:
    """The board pose turned about its normal through its centre (by 180 deg: the order of
    the other phase)."""
    from rmc.geometry import rot_z, transform

    c = np.array([(board.cols - 1) * board.square_m / 2, (board.rows - 1) * board.square_m / 2, 0])
    T_c = transform(np.eye(3), c)
    return T @ T_c @ transform(rot_z(angle_rad), np.zeros(3)) @ invert(T_c)


def _pose_error(T_est: np.ndarray, T: np.ndarray) -> tuple[float, float]:
    """(position error m, angle error deg)."""
    return (float(np.linalg.norm(T_est[:3, 3] - T[:3, 3])),
            float(np.rad2deg(np.linalg.norm(so3_log((invert(T) @ T_est)[:3, :3])))))


@pytest.fixture(scope="module")
def black_views():
    """A chessboard printed in the other phase (black square outside corner 0)."""
    board = BoardSpec(9, 6, 0.035, "black")
    out = []
    for k, (d, tx, ty, spin, off) in enumerate(POSES):
        T = synth.board_pose(d, tx, ty, spin, off, board)
        out.append((synth.render_view(CAMERA, board, T, noise_sigma=1.0, seed=k), T))
    return board, out


# ------------------------------------------------------------------------------- phase
def test_black_phase_board_given_or_voted_gives_the_right_poses(black_views):
    board, views = black_views
    imgs, T_true = [v[0] for v in views], np.array([v[1] for v in views])
    pred = np.array([_perturbed(T, 0.01, 1.0, k) for k, T in enumerate(T_true)])
    for phase, source in (("black", "board"), ("auto", "vote")):
        res = measure_views(imgs, board.with_origin_square(phase), CAMERA, T_cam_board_pred=pred,
                            workers=1, progress=False)
        assert res.rejections == () and list(res.pose_id) == [0, 1, 2, 3]
        assert (res.phase.origin_square, res.phase.source) == ("black", source)
        assert (res.phase.votes_black, res.phase.votes_white) == (4, 0)
        for T_est, T in zip(res.T_cam_board, T_true):
            dp, da = _pose_error(T_est, T)
            assert dp < 1.5e-3 and da < 0.05
    # without predictions the given phase alone orders the corners
    res = measure_views(imgs, board, CAMERA, workers=1, progress=False)
    assert _pose_error(res.T_cam_board[0], T_true[0])[0] < 1.5e-3


def test_wrong_phase_is_rejected_never_accepted_off_by_the_diagonal(black_views):
    # the silent flip: a board printed black-first, described as white-first
    board, views = black_views
    imgs, T_true = [v[0] for v in views], np.array([v[1] for v in views])
    pred = np.array([_perturbed(T, 0.01, 1.0, k) for k, T in enumerate(T_true)])
    res = measure_views(imgs, board.with_origin_square("white"), CAMERA, T_cam_board_pred=pred,
                        workers=1, progress=False)
    assert len(res.pose_id) == 0
    assert {r.reason for r in res.rejections} == {RejectReason.ORDER_AMBIGUOUS}
    assert all("opposite orders" in r.detail for r in res.rejections)
    # the flipped pose it would have given is off by the board's diagonal (~30 cm)
    flipped = measure_views(imgs[:1], board.with_origin_square("white"), CAMERA, workers=1,
                            progress=False)
    assert _pose_error(flipped.T_cam_board[0], T_true[0])[0] > 0.1


def test_auto_phase_without_prediction_or_with_a_split_vote_asks_for_the_key(black_views):
    board, views = black_views
    imgs, T_true = [v[0] for v in views], np.array([v[1] for v in views])
    with pytest.raises(PhaseUndecided, match="board.origin_square") as e:
        measure_views(imgs, board.with_origin_square("auto"), CAMERA, workers=1, progress=False)
    assert "no" in str(e.value) and "clear nominal prediction" in str(e.value)
    # two predictions of one phase, two of the other: 2 against 2 decides nothing
    pred = np.array([T if k < 2 else _turned(T, board) for k, T in enumerate(T_true)])
    with pytest.raises(PhaseUndecided, match="split 2 white / 2 black"):
        measure_views(imgs, board.with_origin_square("auto"), CAMERA, T_cam_board_pred=pred,
                      workers=1, progress=False)
    # 3 against 1 decides, and the dissenting view is rejected, not accepted flipped
    pred = np.array([T if k < 3 else _turned(T, board) for k, T in enumerate(T_true)])
    res = measure_views(imgs, board.with_origin_square("auto"), CAMERA, T_cam_board_pred=pred,
                        workers=1, progress=False)
    assert res.phase.origin_square == "black" and res.phase.votes_white == 1
    assert list(res.pose_id) == [0, 1, 2]
    assert [r.reason for r in res.rejections] == [RejectReason.ORDER_AMBIGUOUS]


def test_decide_phase_counts_only_clear_votes(black_views):
    board, views = black_views
    img, T = views[0]
    uv = project(CAMERA, T, board.object_points())
    cand = locate_chessboard(img, board, uv_pred=uv)
    unclear = locate_chessboard(img, board)  # no prediction: no vote
    assert cand.evidence.phase_vote == "black" and unclear.evidence.phase_vote is None
    vote = decide_phase([cand, unclear, cand], "auto")
    assert (vote.origin_square, vote.votes_black, vote.votes_white) == ("black", 2, 0)
    assert vote.to_mapping() == {"origin_square": "black", "source": "vote",
                                 "votes": {"white": 0, "black": 2}}


def test_a_prediction_62_deg_off_votes_but_does_not_order_alone(black_views):
    # the paper's nominal 7.theta is 62 deg off: corners 2 sin(31 deg) vs 2 cos(31 deg) away
    board, views = black_views
    img, T = views[0]
    uv = project(CAMERA, _turned(T, board, np.deg2rad(62.0)), board.object_points())
    ev = locate_chessboard(img, board, uv_pred=uv).evidence
    assert ev.d_best / ev.d_other == pytest.approx(np.tan(np.deg2rad(31.0)), abs=0.08)
    assert ev.pred_keep is None and ev.phase_vote == "black"
    uv = project(CAMERA, _turned(T, board, np.deg2rad(85.0)), board.object_points())
    assert locate_chessboard(img, board, uv_pred=uv).evidence.phase_vote is None


# ------------------------------------------------------------------------------- ChArUco
@pytest.mark.parametrize("squares, legacy", [((10, 7), False), ((6, 8), True), ((5, 5), False)])
def test_charuco_object_points_are_opencvs(squares, legacy):
    spec = CharucoSpec(squares, 0.04, 0.03, "DICT_4X4_50", legacy)
    X_cv = np.asarray(spec.cv_board().getChessboardCorners(), dtype=float)
    np.testing.assert_allclose(spec.object_points(), X_cv, atol=1e-7)  # OpenCV's float32


def test_charuco_measured_whole_and_partly_hidden():
    T = synth.board_pose(2.0, 20.0, -25.0, 10.0, (0.05, -0.05))
    truth = project(CAMERA, T, CHARUCO.object_points())
    whole = synth.render_view(CAMERA, CHARUCO, T, noise_sigma=1.0, supersample=4)
    # an "arm" over the right 45 % of the board
    right = truth[:, 0] > np.quantile(truth[:, 0], 0.55)
    x_cut = truth[right, 0].min() - 8
    arm = np.array([[x_cut, 0], [1280, 0], [1280, 960], [x_cut, 960]])
    hidden = synth.render_view(CAMERA, CHARUCO, T, noise_sigma=1.0, supersample=4,
                               occluders=[arm], seed=1)
    res = measure_views([whole, hidden], CHARUCO, CAMERA, workers=1, progress=False)
    assert list(res.pose_id) == [0, 1] and res.rejections == ()
    seen = np.isfinite(res.corners_px).all(axis=-1)
    assert seen[0].sum() == CHARUCO.n_corners
    assert 12 <= seen[1].sum() <= 0.6 * CHARUCO.n_corners
    assert not seen[1][right].any()  # no corner under the arm
    for k in (0, 1):
        e = np.linalg.norm(res.corners_px[k][seen[k]] - truth[seen[k]], axis=1)
        assert np.median(e) < 0.15 and e.max() < 0.5  # px: the ids put them in order
        dp, da = _pose_error(res.T_cam_board[k], T)
        assert dp < 2e-3 and da < 0.1
    # fewer corners, a larger covariance
    assert np.trace(res.covariance[1][:3, :3]) > 1.2 * np.trace(res.covariance[0][:3, :3])


def test_charuco_below_min_corners_is_too_few():
    T = synth.board_pose(2.0, 20.0, -25.0, 10.0, (0.05, -0.05))
    truth = project(CAMERA, T, CHARUCO.object_points())
    x_cut = np.quantile(truth[:, 0], 0.25)
    arm = np.array([[x_cut, 0], [1280, 0], [1280, 960], [x_cut, 960]])
    img = synth.render_view(CAMERA, CHARUCO, T, noise_sigma=1.0, supersample=4, occluders=[arm])
    res = measure_views([img], CHARUCO, CAMERA, workers=1, progress=False, min_corners=30)
    (r,) = res.rejections
    assert r.reason is RejectReason.TOO_FEW_CORNERS and "at least 30 needed" in r.detail
    assert r.reason == "too few corners"


# ------------------------------------------------------------------------------- hidden corners
def _occluded_chessboard(seed: int):
    board = BoardSpec(9, 6, 0.035, "white")
    T = synth.board_pose(2.0, 15.0, -20.0, 5.0, (0.0, 0.0), board)
    uv = project(CAMERA, T, board.object_points())
    c = uv[4 * 9 + 2]
    # an edge of the arm ending right at a corner: the grid is still found
    bar = np.array([[c[0] - 3, c[1]], [c[0] + 3, c[1]], [c[0] + 33, 960], [c[0] + 27, 960]])
    return board, T, synth.render_view(CAMERA, board, T, noise_sigma=1.0, occluders=[bar],
                                       seed=seed)


def test_chessboard_with_a_hidden_corner_is_rejected_as_corners_hidden():
    board, T, img = _occluded_chessboard(0)
    res = measure_views([img], board, CAMERA, T_cam_board_pred=T[None], workers=1,
                        progress=False)
    (r,) = res.rejections
    assert r.reason is RejectReason.CORNERS_HIDDEN and r.reason == "corners hidden"
    assert "not a clear chessboard junction" in r.detail
    # without the junction test the robust pose leaves the pulled corner out, and the pose
    # stays within its uncertainty; the one-shot fit would not see it as hidden
    res = measure_views([img], board, CAMERA, T_cam_board_pred=T[None], workers=1,
                        progress=False, check_junctions=False)
    assert len(res.pose_id) == 1
    assert np.isnan(res.corners_px[0]).any(axis=-1).sum() >= 1
    assert _pose_error(res.T_cam_board[0], T)[0] < 1e-3


def test_many_corners_off_the_fit_is_corners_hidden():
    board = BoardSpec(9, 6, 0.035, "white")
    T = synth.board_pose(2.0, 15.0, -20.0, 5.0, (0.0, 0.0), board)
    uv = project(CAMERA, T, board.object_points())
    img = synth.render_view(CAMERA, board, T, noise_sigma=1.0)
    import rmc.measure.batch as batch

    cand = locate_chessboard(img, board, uv_pred=uv)
    rng = np.random.default_rng(0)
    bad = np.array(cand.ordered("white").corners_px, dtype=float)
    bad[rng.choice(54, 8, replace=False)] += rng.normal(0, 3.0, (8, 2))  # 15 % of corners
    from rmc.measure.detect import CornerDetection

    with pytest.raises(batch.ViewRejected) as e:
        batch._pose_of(CornerDetection(bad, "test", "colour", 1.0), board, CAMERA, 1.0, 12)
    assert e.value.reason is RejectReason.CORNERS_HIDDEN


# ------------------------------------------------------------------------------- a square off
def _view_predicted_a_square_off(exposure: float, hide_column: int | None = None):
    """A steep view whose nominal prediction is 1.3 squares off along the board's x-axis (a
    wrist camera's nominal model is off by that much): the rectified canvas cuts the board's
    last column, SB finds the other 48 corners, and rounding their lattice labels puts them a
    square off. ``exposure`` > 1 clips the print's white at 255; ``hide_column``: a grey bar
    (the arm) over that column of corners. The view, the board, the true pose and corners and
    the prediction."""
    board = BoardSpec(9, 6, 0.035, "white")
    T = synth.board_pose(2.5, -20.0, 35.0, -60.0, (0.0, 0.0), board)
    uv = project(CAMERA, T, board.object_points())
    T_pred = T.copy()
    T_pred[:3, 3] -= 1.3 * board.square_m * T[:3, 0]
    occluders = []
    if hide_column is not None:
        a, b = uv[hide_column::board.cols][[0, -1]]
        along = (b - a) / np.linalg.norm(b - a)
        across = 10.0 * np.array([-along[1], along[0]])
        occluders = [np.array([a - 20 * along + across, b + 20 * along + across,
                               b + 20 * along - across, a - 20 * along - across])]
    img = synth.render_view(CAMERA, board, T, noise_sigma=1.0, seed=0, occluders=occluders)
    img = np.clip(img * exposure, 0, 255).astype(np.uint8)
    return img, board, T, uv, T_pred


@pytest.mark.parametrize("exposure", [1.0, 1.4], ids=["plain", "white_clipped"])
def test_a_partial_grid_is_placed_on_the_board_by_the_image_not_the_prediction(exposure):
    # before: the prediction's labels, a column off. Plain, the completed column (on the
    # plate's margin) is no junction: rejected, a good view lost. With the white clipped that
    # margin looked like washed-out print: its 6 "corners" left out as glare and the other 48
    # measured a square (35 mm) off, with a reprojection RMS of 0.01 px (eye-in-hand seed 2)
    img, board, T, uv, T_pred = _view_predicted_a_square_off(exposure)
    res = measure_views([img], board, CAMERA, T_cam_board_pred=T_pred[None], workers=1,
                        progress=False)
    assert not res.rejections and res.corner_counts.left_out[0].sum() == 0
    assert np.abs(res.corners_px[0] - uv).max() < 0.05
    assert _pose_error(res.T_cam_board[0], T)[0] < 0.2e-3


def test_a_partial_grid_that_fits_the_board_at_two_shifts_is_not_placed():
    # the arm over the column SB missed: at the true place those corners are hidden, at the
    # prediction's they lie on the margin, and neither is a junction
    from rmc.measure.detect import _choose_placement, _find_rectified

    img, board, T, uv, T_pred = _view_predicted_a_square_off(1.4, hide_column=8)
    corners, completion = _find_rectified(img, board, project(CAMERA, T_pred,
                                                              board.object_points()))
    assert len(completion.placements) == 2
    with pytest.raises(ViewRejected, match="2 placements a whole square apart") as e:
        _choose_placement(img, board, completion, 30)
    assert e.value.reason is RejectReason.INCOMPLETE_CORNERS


def test_white_margin_where_the_grid_expects_print_is_no_highlight():
    # the same view without a prediction: the whole-image search (SB) returns a grid a square
    # off, its last column on the plate's white margin. With the print's white clipped, white
    # where black print should be looked like a saturating highlight: those 6 "corners" were
    # left out as glare and the other 48 measured a square (35 mm) off. A highlight fades out
    # into lit print; this margin borders on unlit print only: the view is rejected for the
    # corners that are no junctions
    img, board, T, uv, T_pred = _view_predicted_a_square_off(1.4, hide_column=8)
    assert locate_chessboard(img, board, check_junctions=False).method.startswith("sb@1")
    res = measure_views([img], board, CAMERA, workers=1, progress=False)
    assert len(res.pose_id) == 0
    (r,) = res.rejections
    assert r.reason is RejectReason.CORNERS_HIDDEN and "6 of 54" in r.detail
    # with the prediction the canvas finds the 48 and cannot place them
    res = measure_views([img], board, CAMERA, T_cam_board_pred=T_pred[None], workers=1,
                        progress=False)
    assert [r.reason for r in res.rejections] == [RejectReason.INCOMPLETE_CORNERS]


def test_a_view_is_detected_alike_whatever_opencv_drew_before():
    # findChessboardCornersSB draws from OpenCV's global random generator: on this view (the
    # arm across the board) the canvas gave 9 corners or none, and then the image 12,
    # depending on the generator's state, i.e.
    # on the views the process had detected before it, and a simulated run's measured views
    # changed from one run to the next. Every SB call now starts from one seed
    import cv2

    board = BoardSpec(9, 6, 0.035, "white")
    X = board.object_points()
    rng = np.random.default_rng(0)
    for _ in range(10):  # the tenth of a seeded series of views with the arm across
        a, tilt = rng.uniform(0, 2 * np.pi), 40.0 * np.sqrt(rng.uniform())
        T = synth.board_pose(rng.uniform(1.6, 2.4), tilt * np.cos(a), tilt * np.sin(a),
                             rng.uniform(-180, 180), tuple(rng.uniform(-0.15, 0.15, 2)))
        T[:3, 3] -= T[:3, :3] @ X.mean(axis=0)
        c = project(CAMERA, T, X[rng.integers(len(X))][None])[0]
        w, ang = rng.uniform(50, 90), rng.uniform(0, np.pi)
    d = np.array([np.cos(ang), np.sin(ang)])
    n = np.array([-d[1], d[0]]) * w / 2
    img = synth.render_view(CAMERA, board, T, supersample=4, black=25, white=225,
                            background=110, noise_sigma=1.0, seed=9,
                            occluders=[np.array([c - 2000 * d - n, c - 2000 * d + n, c + n,
                                                 c - n])])
    uv = project(CAMERA, T, X)
    outcomes = set()
    for seed in range(4):
        cv2.setRNGSeed(seed)
        try:
            outcomes.add(locate_chessboard(img, board, uv_pred=uv).method)
        except ViewRejected as e:
            outcomes.add(str(e))
    assert len(outcomes) == 1, outcomes


def test_a_placement_beyond_the_frame_is_judged_not_a_crash():
    # the board 23 px from the image's left edge, the arm over its last column: one placement
    # of the 48 corners found puts the missing column a square beyond the frame, where
    # cornerSubPix raised "initial corner is outside the image" and the run stopped
    board = BoardSpec(9, 6, 0.035, "white")
    T = synth.board_pose(2.0, 10.0, -10.0, 0.0, (-0.54, 0.0), board)
    uv = project(CAMERA, T, board.object_points())
    assert 0 < uv[:, 0].min() < 30
    a, b = uv[8::board.cols][[0, -1]]
    along = (b - a) / np.linalg.norm(b - a)
    across = 12.0 * np.array([-along[1], along[0]])
    bar = np.array([a - 30 * along + across, b + 30 * along + across,
                    b + 30 * along - across, a - 30 * along - across])
    img = synth.render_view(CAMERA, board, T, noise_sigma=1.0, seed=0, occluders=[bar])
    res = measure_views([img], board, CAMERA, T_cam_board_pred=T[None], workers=1,
                        progress=False)
    assert len(res.pose_id) == 0
    (r,) = res.rejections
    assert r.reason in (RejectReason.INCOMPLETE_CORNERS, RejectReason.CORNERS_HIDDEN)


# ------------------------------------------------------------------------------- robust pose
def test_robust_pose_leaves_out_pulled_corners_and_fits_any_subset():
    board = BoardSpec(9, 6, 0.035, "white")
    T = synth.board_pose(2.0, 30.0, -25.0, 40.0, (0.2, -0.1), board)
    rng = np.random.default_rng(3)
    uv = project(CAMERA, T, board.object_points()) + rng.normal(0, 0.05, (54, 2))
    uv_bad = uv.copy()
    uv_bad[[7, 30]] += [[4.0, -3.0], [0.0, 6.0]]
    fit = fit_pose(uv_bad, board, CAMERA)
    assert list(np.flatnonzero(~fit.used)) == [7, 30]
    clean = fit_pose(np.delete(uv, [7, 30], axis=0), board, CAMERA,
                     corner_ids=np.delete(np.arange(54), [7, 30]))
    np.testing.assert_allclose(fit.T_cam_board, clean.T_cam_board, atol=1e-7)  # LM tolerance
    # NaN rows and explicit ids are the same subset
    uv_nan = uv.copy()
    uv_nan[[7, 30]] = np.nan
    same = fit_pose(uv_nan, board, CAMERA)
    np.testing.assert_allclose(same.T_cam_board, clean.T_cam_board, atol=1e-12)
    assert np.all(fit.residual_px[fit.used] <= 0.5)


def test_covariance_matches_monte_carlo_and_depth_dominates():
    # second route to the covariance: the spread of poses fitted to noisy exact corners
    board = BoardSpec(9, 6, 0.035, "white")
    T = synth.board_pose(2.0, 20.0, -15.0, 30.0, (0.1, 0.05), board)
    uv = project(CAMERA, T, board.object_points())
    rng = np.random.default_rng(0)
    sigma = 0.2
    x = []
    for _ in range(400):
        f = fit_pose(uv + rng.normal(0, sigma, uv.shape), board, CAMERA, robust=False)
        x.append(np.concatenate([f.T_cam_board[:3, 3], so3_log(f.T_cam_board[:3, :3])]))
    emp = np.cov(np.array(x).T)
    exact = fit_pose(uv, board, CAMERA, sigma_floor_px=sigma)  # s = the floor = the truth
    assert exact.sigma_px == pytest.approx(sigma)
    d = np.sqrt(np.diag(exact.covariance))
    np.testing.assert_allclose(np.sqrt(np.diag(emp)), d, rtol=0.15)
    # at 2 m the depth along the ray is many times less certain than across it
    C_t = exact.covariance[:3, :3]
    ray = T[:3, 3] / np.linalg.norm(T[:3, 3])
    depth_std = np.sqrt(ray @ C_t @ ray)
    P = np.eye(3) - np.outer(ray, ray)
    lateral_std = np.sqrt(np.linalg.eigvalsh(P @ C_t @ P)[-1])
    assert depth_std > 5 * lateral_std


def test_rendered_views_lie_within_their_own_covariance():
    # seeded noisy renders at random poses: the normalised pose error e^T C^-1 e against the
    # true pose is chi-square(6) distributed if the covariance is honest
    board = BoardSpec(9, 6, 0.035, "white")
    rng = np.random.default_rng(7)
    views, truths = [], []
    for k in range(24):
        T = synth.board_pose(rng.uniform(1.6, 2.4), rng.uniform(-35, 35), rng.uniform(-35, 35),
                             rng.uniform(-180, 180), tuple(rng.uniform(-0.15, 0.15, 2)), board)
        views.append(synth.render_view(CAMERA, board, T, noise_sigma=2.0, seed=k,
                                       supersample=4))
        truths.append(T)
    truths = np.array(truths)
    res = measure_views(views, board, CAMERA, T_cam_board_pred=truths, workers=1,
                        progress=False)
    assert len(res.pose_id) == 24
    from rmc.geometry import pose_vector

    e = pose_vector(res.T_cam_board) - pose_vector(truths)
    d2 = np.einsum("ni,nij,nj->n", e, np.linalg.inv(res.covariance), e)
    within = np.mean(d2 <= chi2.ppf(0.9973, 6))
    assert within >= 0.95
    assert 1.0 < np.median(d2) < 15.0  # chi2(6) median 5.3: neither far too wide nor too narrow


def test_undecided_phase_of_a_dataset_names_the_key(tmp_path, monkeypatch, nominal, wam):
    import rmc.measure.dataset as mdataset
    from rmc.dataset import Poses, read_dataset, write_dataset
    from rmc.exceptions import DatasetError

    write_dataset(tmp_path, nominal_dh=nominal, joint_limits_rad=wam.joint_limits_rad,
                  poses=Poses(np.arange(2), np.zeros((2, 7)), ("images/0.png", "images/1.png")),
                  camera=CAMERA, board=BoardSpec(9, 6, 0.035))

    def undecided(*args, **kwargs):
        raise PhaseUndecided("board.origin_square is auto, but ... split 3 white / 2 black")

    monkeypatch.setattr(mdataset, "measure_views", undecided)
    with pytest.raises(DatasetError) as e:
        mdataset.measure_dataset(read_dataset(tmp_path), workers=1, progress=False)
    msg = str(e.value)
    assert msg.startswith(f"{tmp_path / 'dataset.yaml'}: field 'board.origin_square': ")
    assert "split 3 white / 2 black" in msg and "\n" not in msg


def test_charuco_corners_all_on_one_line_are_too_few(monkeypatch):
    # a long board whose only seen corners are one row: enough of them, but no pose
    import rmc.measure.detect as detect

    spec = CharucoSpec((16, 5), 0.03, 0.022, "DICT_5X5_100")
    T = synth.board_pose(2.0, 10.0, -10.0, 0.0, (0.0, 0.0))
    row = np.arange(spec.cols)  # ids 0..14: the first row of corners
    uv = project(CAMERA, T, spec.object_points()[row]).astype(np.float32)

    class OneRow:
        def detectBoard(self, gray):
            return uv.reshape(-1, 1, 2), row.reshape(-1, 1), None, np.arange(7).reshape(-1, 1)

    monkeypatch.setattr(detect, "_charuco_detector", lambda board: (None, OneRow()))
    # the corners as given (no refinement on the image), so that the pose must be exact
    monkeypatch.setattr(detect, "refine_charuco_why",
                        lambda gray, board, ids, uv, cam: (uv, np.full(len(ids), -1)))
    img = synth.render_view(CAMERA, spec, T, noise_sigma=1.0, supersample=2)
    res = measure_views([img], spec, CAMERA, workers=1, progress=False)
    (r,) = res.rejections
    assert r.reason is RejectReason.TOO_FEW_CORNERS and "lie on one line" in r.detail
    # the same corners with the next row added are measured
    two = np.concatenate([row, row + spec.cols])
    uv = project(CAMERA, T, spec.object_points()[two]).astype(np.float32)
    row = two
    # (two rows of a long board 2 m away: 1 mm sigma, beyond the default limit; no limit here)
    res = measure_views([img], spec, CAMERA, workers=1, progress=False,
                        max_position_sigma_m=np.inf)
    assert list(res.pose_id) == [0]
    assert _pose_error(res.T_cam_board[0], T)[0] < 1e-6  # exact corners, exact pose


def _charuco_strip_view(rows_shown: int, distance_m: float = 2.4):
    """A ChArUco view at ``distance_m`` with everything but the first ``rows_shown`` rows of
    squares hidden by a bar (the arm), its true pose and the bar."""
    T = synth.board_pose(distance_m, 20.0, -15.0, 5.0, (0.0, 0.0))
    X = CHARUCO.object_points()
    y_cut = (rows_shown + 0.1) * CHARUCO.square_m  # board y beyond which the bar hides it
    far = project(CAMERA, T, np.array([[-0.1, y_cut, 0.0], [0.5, y_cut, 0.0],
                                       [0.5, 0.5, 0.0], [-0.1, 0.5, 0.0]]))
    img = synth.render_view(CAMERA, CHARUCO, T, noise_sigma=1.0, supersample=4, seed=3,
                            occluders=[far])
    return img, T, X


def test_a_view_less_certain_than_the_limit_is_rejected_with_its_sigma():
    # the same pose 2.4 m away, the whole board against a strip of three rows of squares (two
    # rows of corners): the strip's depth is far less certain, beyond the
    # default limit, and is rejected with its sigma; the whole board is measured
    from rmc.measure.pose import MAX_POSITION_SIGMA_M

    whole, T, _ = _charuco_strip_view(7)
    res = measure_views([whole], CHARUCO, CAMERA, workers=1, progress=False, min_corners=4)
    (k,) = np.flatnonzero(res.pose_id == 0)
    sigma_whole = np.sqrt(np.linalg.eigvalsh(res.covariance[k][:3, :3])[-1])
    assert sigma_whole < MAX_POSITION_SIGMA_M
    # the limit is the stated sigma's: just above it the view is measured, just below rejected
    kept = measure_views([whole], CHARUCO, CAMERA, workers=1, progress=False,
                         max_position_sigma_m=1.01 * sigma_whole)
    assert list(kept.pose_id) == [0]
    lost = measure_views([whole], CHARUCO, CAMERA, workers=1, progress=False,
                         max_position_sigma_m=0.99 * sigma_whole)
    (r,) = lost.rejections
    assert r.reason is RejectReason.POSE_UNCERTAIN and r.reason == "pose too uncertain"
    assert f"position sigma {sigma_whole * 1e3:.3f} mm" in r.detail
    strip, _, _ = _charuco_strip_view(3)
    res = measure_views([strip], CHARUCO, CAMERA, workers=1, progress=False, min_corners=4)
    (r,) = res.rejections
    assert r.reason is RejectReason.POSE_UNCERTAIN
    sigma_strip = float(r.detail.split("position sigma ")[1].split(" mm")[0]) * 1e-3
    assert sigma_strip > MAX_POSITION_SIGMA_M
    assert sigma_strip > 2 * sigma_whole


def test_charuco_corners_next_to_the_arm_are_exact_or_left_out():
    # a bar across the board (the arm, brighter than the black squares, darker than the white):
    # every corner given lies on its true projection, corners whose windows the bar enters
    # are left out rather than pulled, and the pose lies within its own covariance
    from rmc.geometry import pose_vector

    T = synth.board_pose(2.0, 25.0, -10.0, 20.0, (0.0, 0.0))
    X = CHARUCO.object_points()
    c = project(CAMERA, T, X[[22]])[0]
    d = np.array([np.cos(0.4), np.sin(0.4)])
    n = np.array([-d[1], d[0]]) * 30
    bar = [np.array([c - 600 * d - n, c - 600 * d + n, c + 600 * d + n, c + 600 * d - n])]
    img = synth.render_view(CAMERA, CHARUCO, T, noise_sigma=1.0, supersample=4, seed=5,
                            occluders=bar)
    res = measure_views([img], CHARUCO, CAMERA, workers=1, progress=False)
    assert list(res.pose_id) == [0]
    seen = np.isfinite(res.corners_px[0]).all(axis=1)
    err = np.linalg.norm(res.corners_px[0][seen] - project(CAMERA, T, X[seen]), axis=1)
    assert 12 <= seen.sum() < CHARUCO.n_corners
    assert err.max() < 0.1
    # none within a third of a square of the bar's edges is among them: their windows
    # reach under the bar
    uv = project(CAMERA, T, X)
    dist_to_bar = np.abs((uv - c) @ (n / 30)) - 30
    square_px = np.median(np.linalg.norm(np.diff(uv.reshape(CHARUCO.rows, CHARUCO.cols, 2),
                                                 axis=1), axis=-1))
    assert not np.any(seen & (dist_to_bar < square_px / 3))
    assert np.any(~seen & (dist_to_bar > 0))  # and some such corners, visible, were left out
    e = pose_vector(res.T_cam_board[0]) - pose_vector(T)
    assert e @ np.linalg.solve(res.covariance[0], e) <= chi2.ppf(0.9973, 6)
    assert np.linalg.norm(e[:3]) < 0.5e-3
