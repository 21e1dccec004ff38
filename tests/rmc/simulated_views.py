"""Synthetic measured views with a known, heteroscedastic noise model (shared by tests)."""

from __future__ import annotations

import numpy as np

from rmc.geometry import pose_from_vector, pose_vector


def view_covariances(rng: np.random.Generator, n: int, lateral_m: float = 5e-5,
                     depth_factor: tuple[float, float] = (5.0, 10.0),
                     rotation_rad: float = 1e-4, scale: tuple[float, float] = (0.5, 2.0)
                     ) -> np.ndarray:
    """Per-view covariances of ``[t (m), r (rad)]`` as at 2 m: depth (camera z) 5-10x less
    certain than lateral position, tilts 3x less certain than the turn about the optical
    axis, lateral position correlated with tilt, and every view at its own scale.

    Returns
    -------
    cov : array, shape (n, 6, 6)
    """
    s = rng.uniform(*scale, n)
    k = rng.uniform(*depth_factor, n)
    sig = np.stack([s * lateral_m, s * lateral_m, s * k * lateral_m,
                    s * rotation_rad, s * rotation_rad, s * rotation_rad / 3.0], axis=1)
    P = np.eye(6)
    P[0, 4] = P[4, 0] = 0.5      # x against a tilt about y
    P[1, 3] = P[3, 1] = -0.5     # y against a tilt about x
    return sig[:, :, None] * P * sig[:, None, :]


def standard_normal(rng: np.random.Generator, n: int, max_chi2: float | None = None
                    ) -> np.ndarray:
    """Standard normal 6-vectors, shape (n, 6); with ``max_chi2`` the rows whose squared norm
    lies beyond it are drawn again (views that are clean by the outlier test's own measure)."""
    xi = rng.standard_normal((n, 6))
    if max_chi2 is not None:
        while (far := np.sum(xi**2, axis=1) > max_chi2).any():
            xi[far] = rng.standard_normal((int(far.sum()), 6))
    return xi


def measured(rng: np.random.Generator, T_true: np.ndarray, cov: np.ndarray,
             max_chi2: float | None = None) -> np.ndarray:
    """Board poses measured with noise ``N(0, cov)`` on ``[t, r]``, shape (n, 4, 4)."""
    L = np.linalg.cholesky(cov)
    xi = standard_normal(rng, len(cov), max_chi2)
    return pose_from_vector(pose_vector(T_true) + np.einsum("nij,nj->ni", L, xi))


def corner_views(rng: np.random.Generator, robot, true_model, camera, target, n: int,
                 noise_px: float = 0.0, true_camera=None):
    """``n`` random poses whose whole board projects into the image, and its corners.

    Parameters
    ----------
    robot : RobotSpec
    true_model : DHTable
        The robot that really stands there.
    camera : CameraIntrinsics
        Nominal camera (recorded in the observations).
    target : BoardSpec
    noise_px : float
        Gaussian noise of each corner coordinate.
    true_camera : CameraIntrinsics, optional
        The camera that really projects (default ``camera``).

    Returns
    -------
    q_rad : array, shape (n, 7)
    T_true : array, shape (n, 4, 4)
    corners : CornerObservations
    """
    from rmc.camera import project
    from rmc.dh import forward_kinematics
    from rmc.pixels import CornerObservations

    cam = camera if true_camera is None else true_camera
    X = target.object_points()
    lo, hi = robot.joint_limits_rad.T
    q_all = rng.uniform(lo, hi, size=(30 * n, lo.size))
    T_all = forward_kinematics(true_model, q_all)
    uv = project(cam, T_all, X)
    inside = np.all(np.isfinite(uv), axis=(1, 2)) & np.all(
        (uv[..., 0] > 10) & (uv[..., 0] < cam.width - 11) & (uv[..., 1] > 10)
        & (uv[..., 1] < cam.height - 11), axis=1)
    rows = np.flatnonzero(inside)[:n]
    assert rows.size == n, "too few random poses see the whole board"
    uv = uv[rows] + rng.normal(0.0, noise_px, uv[rows].shape) if noise_px else uv[rows]
    k = X.shape[0]
    corners = CornerObservations(np.repeat(np.arange(n), k), np.tile(np.arange(k), n),
                                 uv.reshape(-1, 2), X, camera)
    return q_all[rows], T_all[rows], corners
