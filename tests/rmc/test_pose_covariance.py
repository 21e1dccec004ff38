"""The pose covariance of `rmc.measure.pose.fit_pose` is honest when neighbouring corners err
alike (issue 11: "never an accepted pose that is off by more than its own uncertainty").

Monte Carlo against exactly projected corners of a steep view (9x6 board of 40 mm squares,
1.57 m, tilted 46 deg, the hard_sharp camera: the geometry of the hard_sharp run's view 47,
0.20 mm off in depth against a sigma of 0.053 mm): corner errors drawn from the model the
covariance assumes, white ``a`` plus a share ``b`` correlated as ``exp(-d^2/2)`` over ``d``
squares, and from white noise alone, which must not be inflated."""

from __future__ import annotations

import cv2
import numpy as np
import pytest

from rmc.camera import BoardSpec, CameraIntrinsics, project
from rmc.geometry import pose_vector, so3_exp, transform
from rmc.measure.pose import (
    SIGMA_FLOOR_PX,
    _pose_jacobian,
    corner_noise,
    fit_pose,
    white_noise_covariance,
)

BOARD = BoardSpec(9, 6, 0.04)
CAMERA = CameraIntrinsics.from_fovy(1280, 960, 24.0)
CHI2_6_3SIGMA = 20.06
N_DRAWS = 200


def _steep_view():
    X = BOARD.object_points()
    R = so3_exp(np.deg2rad(46.0) * np.array([0.8, 0.6, 0.0]))
    T = transform(R, np.array([0.02, -0.01, 1.57]) - R @ X.mean(axis=0))
    return X, T, project(CAMERA, T, X)


def _draws(a_px: float, b_px: float, seed: int = 0):
    """Mahalanobis^2 of the fitted pose against the truth, and the fits' (s, sqrt b), per
    draw of corner errors ``a_px`` white plus ``b_px`` correlated over the board."""
    X, T, uv = _steep_view()
    D2 = np.sum(((X[:, None, :2] - X[None, :, :2]) / BOARD.square_m) ** 2, axis=-1)
    L = np.linalg.cholesky(np.exp(-0.5 * D2) + 1e-9 * np.eye(len(X)))
    rng = np.random.default_rng(seed)
    m2, s, sb = [], [], []
    for _ in range(N_DRAWS):
        e = a_px * rng.normal(size=uv.shape) + b_px * (L @ rng.normal(size=uv.shape))
        fit = fit_pose(uv + e, BOARD, CAMERA, robust=False)
        d = pose_vector(fit.T_cam_board) - pose_vector(T)
        m2.append(float(d @ np.linalg.solve(fit.covariance, d)))
        s.append(fit.sigma_px)
        sb.append(fit.correlated_sigma_px)
    return np.array(m2), np.array(s), np.array(sb)


def test_correlated_corner_errors_lie_within_the_covariance():
    # the white-noise covariance s^2 (J^T J)^-1 had 34 % of these draws within 3 sigma
    # (mean Mahalanobis^2 32 for the 6 expected)
    m2, _, sb = _draws(0.01, 0.03)
    assert np.mean(m2 <= CHI2_6_3SIGMA) >= 0.95
    assert 4.5 <= m2.mean() <= 8.5
    assert np.sqrt(np.mean(sb ** 2)) == pytest.approx(0.03, rel=0.1)  # b recovered


def test_white_corner_noise_is_not_inflated():
    # white noise above the floor: the covariance stays the textbook one, Mahalanobis^2 near
    # its chi-square mean 6 (a needless correlated term would push it down)
    m2, s, sb = _draws(0.03, 0.0, seed=1)
    assert 4.5 <= m2.mean() <= 7.5
    assert np.mean(m2 <= CHI2_6_3SIGMA) >= 0.97
    assert np.median(s) == pytest.approx(0.03, rel=0.05)
    assert np.median(sb) <= 0.01


def test_corner_noise_without_shared_part_is_the_white_estimate():
    # a residual whose neighbours err oppositely (its sign alternating from column to column:
    # b clipped at 0) gives a = r^T r / (2k - 6), the estimate before the correlated term, so
    # such views keep their covariance exactly
    X, T, uv = _steep_view()
    rvec = cv2.Rodrigues(T[:3, :3])[0]
    J = _pose_jacobian(X, rvec, T[:3, 3].copy(), CAMERA)
    cols = np.arange(len(X)) % BOARD.cols
    r = (0.02 * np.where(cols % 2 == 0, 1.0, -1.0)[:, None] * np.array([1.0, -0.5])).reshape(-1)
    a, b, C = corner_noise(r, J, X[:, :2] / BOARD.square_m)
    assert b == 0.0
    assert a == pytest.approx(float(r @ r) / (2 * len(X) - 6))
    assert C.shape == (len(X), len(X)) and np.allclose(np.diag(C), 1.0)
    # the same residual with its signs made alike along the rows is read as shared
    r_alike = np.abs(r) * np.sign(np.tile([1.0, -1.0], len(X)))
    assert corner_noise(r_alike, J, X[:, :2] / BOARD.square_m)[1] > 0.0


def test_white_noise_covariance_is_what_fit_pose_states_for_exact_corners():
    """Exact corners leave a residual of zero: fit_pose states the floor's white noise alone,
    which white_noise_covariance gives for the same views (image-free simulations use it)."""
    X, T, uv = _steep_view()
    fit = fit_pose(uv, BOARD, CAMERA)
    assert fit.correlated_sigma_px < 1e-9  # rounding of a zero residual
    np.testing.assert_allclose(white_noise_covariance(T[None], X, CAMERA, SIGMA_FLOOR_PX)[0],
                               fit.covariance, rtol=1e-6, atol=1e-18)
