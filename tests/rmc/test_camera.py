"""The lens models of `rmc.camera` against OpenCV's own (an independent implementation):
plumb_bob against ``cv2.projectPoints``, equidistant against ``cv2.fisheye.projectPoints``,
the inverse against the forward model (with a skew, which OpenCV's undistortion ignores), the
fisheye derivatives against central differences, and a board pose fitted through a fisheye
whose covariance is what its corner noise gives."""

from __future__ import annotations

import cv2
import numpy as np
import pytest

from rmc.camera import (
    CameraIntrinsics,
    equidistant_distort,
    normalised_points,
    pinhole_points,
    project,
)
from rmc.geometry import pose_vector, so3_exp, transform
from rmc.measure.pose import _pose_jacobian, fit_pose
from rmc.targets import BoardSpec

K_SKEW = np.array([[420.0, 0.4, 641.0], [0, 425.0, 478.0], [0, 0, 1]])
FISH_D = np.array([0.05, -0.01, 0.003, -0.0005])
PLUMB_D = np.array([-0.2, 0.05, 0.001, -0.001, 0.01])


def _points(rng, n=200, max_angle_deg=70.0):
    """Camera-frame points up to ``max_angle_deg`` off the axis, 0.3-2 m away."""
    ang = np.deg2rad(rng.uniform(0, max_angle_deg, n))
    az = rng.uniform(0, 2 * np.pi, n)
    d = np.stack([np.sin(ang) * np.cos(az), np.sin(ang) * np.sin(az), np.cos(ang)], axis=1)
    return d * rng.uniform(0.3, 2.0, (n, 1))


def test_equidistant_projection_is_opencvs_fisheye():
    X = _points(np.random.default_rng(0))
    cam = CameraIntrinsics(1280, 960, K_SKEW, FISH_D, "equidistant")
    ours = project(cam, np.eye(4), X)
    cv, _ = cv2.fisheye.projectPoints(X.reshape(-1, 1, 3), np.zeros(3), np.zeros(3), K_SKEW,
                                      FISH_D, alpha=K_SKEW[0, 1] / K_SKEW[0, 0])
    np.testing.assert_allclose(ours, cv.reshape(-1, 2), atol=1e-9)


@pytest.mark.parametrize("dist", [PLUMB_D, np.r_[PLUMB_D, 0.05, -0.02, 0.01]])  # 8: rational
def test_plumb_bob_projection_is_opencvs(dist):
    X = _points(np.random.default_rng(1), max_angle_deg=35.0)
    K = K_SKEW * [[1, 0, 1], [1, 1, 1], [1, 1, 1]]    # cv2.projectPoints has no skew
    cam = CameraIntrinsics(1280, 960, K, dist)
    cv, _ = cv2.projectPoints(X, np.zeros(3), np.zeros(3), K, dist)
    np.testing.assert_allclose(project(cam, np.eye(4), X), cv.reshape(-1, 2), atol=1e-9)


@pytest.mark.parametrize("model,dist,angle", [("equidistant", FISH_D, 70.0),
                                              ("plumb_bob", PLUMB_D, 30.0)])
def test_the_inverse_returns_the_ideal_point_with_a_skewed_K(model, dist, angle):
    """`normalised_points` inverts `project` to 1e-12 (OpenCV's undistortion alone, which
    leaves out ``K[0, 1]``, is 6e-4 off here); `pinhole_points` is the pinhole's pixel."""
    X = _points(np.random.default_rng(2), max_angle_deg=angle)
    cam = CameraIntrinsics(1280, 960, K_SKEW, dist, model)
    uv = project(cam, np.eye(4), X)
    np.testing.assert_allclose(normalised_points(cam, uv), X[:, :2] / X[:, 2:], atol=1e-12)
    np.testing.assert_allclose(pinhole_points(cam, uv),
                               project(CameraIntrinsics(1280, 960, K_SKEW), np.eye(4), X),
                               atol=1e-8)


def test_equidistant_derivatives_against_central_differences():
    rng = np.random.default_rng(3)
    X = _points(rng, 100)
    x = np.r_[X[:, 0] / X[:, 2], 0.0, 3e-9]      # the axis and next to it: the limits
    y = np.r_[X[:, 1] / X[:, 2], 0.0, -2e-9]
    _, _, Dd, Dk = equidistant_distort(x, y, FISH_D, derivatives=True)
    h = 1e-7
    for j, (dx, dy) in enumerate([(h, 0.0), (0.0, h)]):
        fd = (np.stack(equidistant_distort(x + dx, y + dy, FISH_D))
              - np.stack(equidistant_distort(x - dx, y - dy, FISH_D))) / (2 * h)
        np.testing.assert_allclose(Dd[:, :, j], fd.T, atol=1e-8)
    for i in range(4):
        step = np.eye(4)[i] * h
        fd = (np.stack(equidistant_distort(x, y, FISH_D + step))
              - np.stack(equidistant_distort(x, y, FISH_D - step))) / (2 * h)
        np.testing.assert_allclose(Dk[:, :, i], fd.T, atol=1e-8)
    # on the axis the map is the identity, and its slope (1 + 3 k1 theta^2 ...) is 1
    np.testing.assert_allclose(Dd[-2], np.eye(2), atol=1e-15)


def test_a_lens_model_refuses_coefficients_it_does_not_have():
    with pytest.raises(ValueError, match="equidistant lens must have 4 coefficients, got 5"):
        CameraIntrinsics(640, 480, K_SKEW, PLUMB_D, "equidistant")
    with pytest.raises(ValueError, match="distortion_model must be one of plumb_bob, "
                                         "equidistant, got 'kannala'"):
        CameraIntrinsics(640, 480, K_SKEW, FISH_D, "kannala")
    # no coefficients is still a fisheye: not the pinhole of K
    cam = CameraIntrinsics(1280, 960, K_SKEW, np.zeros(4), "equidistant")
    assert cam.distorted and not CameraIntrinsics(1280, 960, K_SKEW, np.zeros(5)).distorted


BOARD = BoardSpec(9, 6, 0.03)
FISHEYE = CameraIntrinsics(1280, 960, np.array([[420.0, 0, 639.5], [0, 420.0, 479.5], [0, 0, 1]]),
                           FISH_D, "equidistant")


def test_the_fisheye_pose_jacobian_is_the_projections():
    """`_pose_jacobian` (OpenCV's fisheye Jacobian) against central differences of
    `rmc.camera.project` in ``[t, r]``."""
    X = BOARD.object_points()
    r, t = np.array([0.4, -0.3, 0.2]), np.array([0.1, -0.05, 0.5])
    J = _pose_jacobian(X, r, t, FISHEYE)
    h = 1e-7
    fd = np.empty_like(J)
    for k in range(6):
        d = np.eye(6)[k] * h
        up = project(FISHEYE, transform(so3_exp(r + d[3:]), t + d[:3]), X)
        dn = project(FISHEYE, transform(so3_exp(r - d[3:]), t - d[:3]), X)
        fd[:, k] = ((up - dn) / (2 * h)).reshape(-1)
    np.testing.assert_allclose(J, fd, rtol=1e-6, atol=1e-5)


def test_a_pose_through_a_fisheye_is_as_certain_as_its_covariance_says():
    """200 views, 0.1 px corner noise, boards 0.4-0.7 m away anywhere in a 150-degree
    fisheye's image: the fit is the pixel least squares (mean Mahalanobis^2 of the pose
    against the truth 6, within its spread 0.25 over 200 draws), the noise estimated."""
    rng = np.random.default_rng(0)
    X = BOARD.object_points()
    m2, s = [], []
    for _ in range(200):
        T = transform(so3_exp(rng.normal(0, 0.4, 3)),
                      np.r_[rng.uniform(-0.25, 0.25, 2), rng.uniform(0.4, 0.7)])
        fit = fit_pose(project(FISHEYE, T, X) + rng.normal(0, 0.1, (len(X), 2)), BOARD,
                       FISHEYE, sigma_floor_px=0.0)
        d = pose_vector(fit.T_cam_board) - pose_vector(T)
        m2.append(d @ np.linalg.solve(fit.covariance, d))
        s.append(fit.sigma_px)
    assert 5.3 < np.mean(m2) < 6.7 and np.median(s) == pytest.approx(0.1, rel=0.05)


def _noisy_views(camera, rng, n, lateral_m, depth_m):
    """``n`` views (k, 2) of the board's corners through ``camera`` with 0.1 px noise, tilted
    by N(0, 0.5 rad), ``lateral_m`` and ``depth_m`` (lo, hi) from the camera."""
    X = BOARD.object_points()
    views = []
    for _ in range(n):
        T = transform(so3_exp(rng.normal(0, 0.5, 3)),
                      np.r_[rng.uniform(-lateral_m, lateral_m, 2), rng.uniform(*depth_m)])
        views.append(project(camera, T, X) + rng.normal(0, 0.1, (len(X), 2)))
    return views


def test_fisheye_intrinsics_from_the_views():
    """`calibrate_intrinsics` from an equidistant guess (focal lengths 3% off, the centre 8 px,
    k zero) calibrates the fisheye (cv2.fisheye.calibrate): it ends where it ends from the
    truth, and its lens explains the views to the corners' 0.1 px noise (the guess: 0.98 px
    RMS); f and k1 trade off, so f alone is up to 1.5 px off with 12 views."""
    from rmc.measure.intrinsics import calibrate_intrinsics

    views = _noisy_views(FISHEYE, np.random.default_rng(5), 12, 0.2, (0.35, 0.6))
    K0 = FISHEYE.K * [[1.03, 1, 1], [1, 0.97, 1], [1, 1, 1]] + [[0, 0, 8], [0, 0, -6], [0, 0, 0]]
    guess = CameraIntrinsics(1280, 960, K0, np.zeros(4), "equidistant")
    got = calibrate_intrinsics(views, BOARD, (1280, 960), camera_guess=guess)
    from_truth = calibrate_intrinsics(views, BOARD, (1280, 960), camera_guess=FISHEYE)
    assert got.equidistant
    np.testing.assert_allclose(got.K, from_truth.K, atol=1e-6)
    np.testing.assert_allclose(got.dist, from_truth.dist, atol=1e-9)
    rms = [fit_pose(v, BOARD, got, robust=False).reproj_rms_px for v in views]
    assert 0.12 < np.mean(rms) < 0.145    # 0.134: |e| of 0.1 px a coordinate, less the fit's
    off = [fit_pose(v, BOARD, guess, robust=False).reproj_rms_px for v in views]
    assert np.mean(off) > 0.9              # 0.98 px


def test_a_skewed_plumb_bob_camera_is_fitted_with_its_skew():
    """OpenCV's PnP ignores ``K[0, 1]``; `fit_pose` takes it out of the corners first, so
    exact corners of a camera with a 0.4 px skew give the exact pose (without that: 0.046 px
    RMS, 0.35 mm in depth and 1.1e-3 rad off), and the pose Jacobian is the projection's."""
    cam = CameraIntrinsics(1280, 960, K_SKEW, PLUMB_D)
    X = BOARD.object_points()
    r, t = np.array([0.3, -0.25, 0.1]), np.array([0.05, -0.04, 0.45])
    T = transform(so3_exp(r), t)
    fit = fit_pose(project(cam, T, X), BOARD, cam, robust=False)
    np.testing.assert_allclose(pose_vector(fit.T_cam_board), pose_vector(T), atol=1e-9)
    assert fit.reproj_rms_px < 1e-5
    J = _pose_jacobian(X, r, t, cam)
    h = 1e-7
    for k in range(6):
        d = np.eye(6)[k] * h
        fd = (project(cam, transform(so3_exp(r + d[3:]), t + d[:3]), X)
              - project(cam, transform(so3_exp(r - d[3:]), t - d[:3]), X)) / (2 * h)
        np.testing.assert_allclose(J[:, k], fd.reshape(-1), rtol=1e-6, atol=1e-5)


def test_rational_intrinsics_from_the_views_keep_their_model():
    """A rational_polynomial guess (8 coefficients) is calibrated as one
    (CALIB_RATIONAL_MODEL): 8 coefficients back (before, the last three were dropped for a
    5-coefficient model), and the views explained to their 0.1 px noise."""
    from rmc.measure.intrinsics import calibrate_intrinsics

    K = CameraIntrinsics.from_fovy(1280, 960, 50.0).K
    true = CameraIntrinsics(1280, 960, K, [-0.1, 0.05, 5e-4, -3e-4, 0.01, 0.05, -0.02, 0.01])
    views = _noisy_views(true, np.random.default_rng(6), 15, 0.15, (0.4, 0.7))
    guess = CameraIntrinsics(1280, 960, K * [[1.02, 1, 1], [1, 0.98, 1], [1, 1, 1]],
                             np.zeros(8))
    got = calibrate_intrinsics(views, BOARD, (1280, 960), camera_guess=guess)
    assert got.dist.size == 8 and not got.equidistant
    assert abs(got.K[0, 0] / K[0, 0] - 1) < 0.01
    rms = [fit_pose(v, BOARD, got, robust=False).reproj_rms_px for v in views]
    assert 0.12 < np.mean(rms) < 0.145
