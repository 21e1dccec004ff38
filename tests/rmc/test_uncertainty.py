"""The per-pose noise model of rmc.uncertainty against dense, textbook computations."""

import numpy as np
import pytest

from conftest import random_q
from rmc.dh import N_PARAMS, forward_kinematics
from rmc.geometry import pose_from_vector
from rmc.identify import identifiable_columns
from rmc.residuals import errors_and_jacobian, pair_indices
from rmc.uncertainty import noise_moment_equations, pose_covariance


def _problem(nominal, wam, mode, pairs, seed=0, n=25):
    rng = np.random.default_rng(seed)
    q = random_q(wam, n, rng)
    true = nominal + rng.normal(0, 1e-3, N_PARAMS)
    T_meas = forward_kinematics(true, q) @ pose_from_vector(
        np.hstack([rng.normal(0, 2e-4, (n, 3)), rng.normal(0, 5e-5, (n, 3))]))
    e, J = errors_and_jacobian(true, q, T_meas, mode, pairs)
    keep, _ = identifiable_columns(J)
    ij = pair_indices(n, pairs) if mode == "relative" else None
    return J[:, keep], e, T_meas, ij


def _dense_D(T_meas, ij, n):
    """e = D n: the noise map as a dense (m, 6n) matrix, built pose by pose."""
    if ij is None:
        return np.eye(6 * n)
    R = T_meas[:, :3, :3]
    D = np.zeros((6 * len(ij), 6 * n))
    for k, (i, j) in enumerate(ij):
        Q = R[i].T @ R[j]
        D[6 * k:6 * k + 3, 6 * j:6 * j + 3] = np.eye(3)
        D[6 * k:6 * k + 3, 6 * i:6 * i + 3] = -np.eye(3)
        D[6 * k + 3:6 * k + 6, 6 * j + 3:6 * j + 6] = np.eye(3)
        D[6 * k + 3:6 * k + 6, 6 * i + 3:6 * i + 6] = -Q.T
    return D


def test_absolute_equal_variances_is_the_textbook_covariance(nominal, wam):
    J, e, T, _ = _problem(nominal, wam, "absolute", "consecutive")
    s2 = 1.7e-8
    textbook = s2 * np.linalg.inv(J.T @ J)  # (J^T J)^-1 squares kappa: compare at 1e-6
    np.testing.assert_allclose(pose_covariance(J, s2, s2, T, None), textbook, rtol=1e-6,
                               atol=1e-6 * np.abs(textbook).max())


@pytest.mark.parametrize("mode,pairs", [("absolute", "consecutive"), ("relative", "consecutive"),
                                        ("relative", "star")])
def test_covariance_and_moment_equations_equal_the_dense_computation(nominal, wam, mode, pairs):
    J, e, T, ij = _problem(nominal, wam, mode, pairs)
    n = len(T)
    D = _dense_D(T, ij, n)
    var_p, var_r = 4e-8, 2.5e-9
    Sigma = np.diag(np.tile([var_p] * 3 + [var_r] * 3, n))
    Jp = np.linalg.pinv(J)
    np.testing.assert_allclose(pose_covariance(J, var_p, var_r, T, ij),
                               Jp @ D @ Sigma @ D.T @ Jp.T, rtol=1e-8, atol=1e-25)
    # moment equations: A[y, x] = |P_y (I - H) D_x|_F^2, b[y] = |P_y (I - H) e|^2
    m = J.shape[0]
    M = np.eye(m) - J @ Jp
    rows_p = np.zeros(m, bool)
    rows_p.reshape(-1, 6)[:, :3] = True
    cols_p = np.zeros(6 * n, bool)
    cols_p.reshape(-1, 6)[:, :3] = True
    A_dense = np.array([[np.sum((M @ D[:, cx])[ry] ** 2) for cx in (cols_p, ~cols_p)]
                        for ry in (rows_p, ~rows_p)])
    b_dense = np.array([np.sum((M @ e)[ry] ** 2) for ry in (rows_p, ~rows_p)])
    A, b = noise_moment_equations(J, e, T, ij)
    np.testing.assert_allclose(A, A_dense, rtol=1e-9, atol=1e-9)
    np.testing.assert_allclose(b, b_dense, rtol=1e-9, atol=1e-30)
