"""Rigid-body helpers on arrays: SO(3) exp/log, rotation vectors, homogeneous transforms.

All functions broadcast over leading dimensions. Rotation vectors follow OpenCV's
convention (axis times angle, rad).
"""

from __future__ import annotations

import numpy as np

_SMALL = 1e-8


def skew(v: np.ndarray) -> np.ndarray:
    """``[v]x``, shape (..., 3, 3), such that ``[v]x w = v x w``."""
    v = np.asarray(v, dtype=float)
    S = np.zeros(v.shape[:-1] + (3, 3))
    S[..., 0, 1], S[..., 0, 2] = -v[..., 2], v[..., 1]
    S[..., 1, 0], S[..., 1, 2] = v[..., 2], -v[..., 0]
    S[..., 2, 0], S[..., 2, 1] = -v[..., 1], v[..., 0]
    return S


def so3_exp(phi: np.ndarray) -> np.ndarray:
    """Rotation matrices from rotation vectors ``phi``, shape (..., 3) -> (..., 3, 3)."""
    phi = np.asarray(phi, dtype=float)
    th = np.linalg.norm(phi, axis=-1)[..., None, None]
    K = skew(phi)
    small = th < _SMALL
    ths = np.where(small, 1.0, th)
    a = np.where(small, 1.0 - th**2 / 6.0, np.sin(ths) / ths)
    b = np.where(small, 0.5 - th**2 / 24.0, (1.0 - np.cos(ths)) / ths**2)
    return np.eye(3) + a * K + b * (K @ K)


def so3_log(R: np.ndarray) -> np.ndarray:
    """Rotation vectors of rotation matrices, shape (..., 3, 3) -> (..., 3); angle in [0, pi].

    Accurate near 0 and near pi (where the antisymmetric part vanishes, the axis is taken
    from the symmetric part).
    """
    R = np.asarray(R, dtype=float)
    w = np.stack([R[..., 2, 1] - R[..., 1, 2],
                  R[..., 0, 2] - R[..., 2, 0],
                  R[..., 1, 0] - R[..., 0, 1]], axis=-1)  # 2 sin(th) axis
    cos_th = np.clip((np.trace(R, axis1=-2, axis2=-1) - 1.0) / 2.0, -1.0, 1.0)
    sin_th = 0.5 * np.linalg.norm(w, axis=-1)
    th = np.arctan2(sin_th, cos_th)
    small = th < 1e-6
    factor = np.where(small, 0.5 + th**2 / 12.0, th / (2.0 * np.where(small, 1.0, np.sin(th))))
    phi = factor[..., None] * w
    near_pi = th > np.pi - 1e-4
    if np.any(near_pi):
        # R + I = 2 a a^T (1 - cos) / ... : take the axis from the largest column of R + R^T + ...
        Rn = R[near_pi]
        B = (Rn + np.swapaxes(Rn, -1, -2)) / 2.0 - cos_th[near_pi][..., None, None] * np.eye(3)
        col = np.argmax(np.einsum("...ii->...i", B), axis=-1)
        axis = np.take_along_axis(B, col[..., None, None].repeat(3, -1), axis=-1)[..., 0]
        axis /= np.linalg.norm(axis, axis=-1, keepdims=True)
        # sign from the antisymmetric part (exact at pi - eps, arbitrary at pi itself)
        sign = np.sign(np.einsum("...i,...i->...", axis, w[near_pi]))
        sign = np.where(sign == 0, 1.0, sign)
        phi[near_pi] = (sign * th[near_pi])[..., None] * axis
    return phi


def so3_left_jacobian_inv(phi: np.ndarray) -> np.ndarray:
    """Inverse left Jacobian of SO(3): ``log(exp(eps) exp(phi)) = phi + Jl^-1(phi) eps + O(eps^2)``.

    Shape (..., 3) -> (..., 3, 3).
    """
    phi = np.asarray(phi, dtype=float)
    th = np.linalg.norm(phi, axis=-1)[..., None, None]
    K = skew(phi)
    small = th < 1e-5
    ths = np.where(small, 1.0, th)
    c = np.where(small, 1.0 / 12.0 + th**2 / 720.0,
                 1.0 / ths**2 - (1.0 + np.cos(ths)) / (2.0 * ths * np.sin(ths)))
    return np.eye(3) - 0.5 * K + c * (K @ K)


def so3_right_jacobian(phi: np.ndarray) -> np.ndarray:
    """Right Jacobian of SO(3): ``exp(phi + d) = exp(phi) exp(Jr(phi) d) + O(d^2)``.

    ``Jr(phi) = I - (1 - cos t)/t^2 [phi]x + (t - sin t)/t^3 [phi]x^2``, ``t = |phi|``;
    shape (..., 3) -> (..., 3, 3).
    """
    phi = np.asarray(phi, dtype=float)
    th = np.linalg.norm(phi, axis=-1)[..., None, None]
    K = skew(phi)
    small = th < 1e-5
    ths = np.where(small, 1.0, th)
    b = np.where(small, 0.5 - th**2 / 24.0, (1.0 - np.cos(ths)) / ths**2)
    c = np.where(small, 1.0 / 6.0 - th**2 / 120.0, (ths - np.sin(ths)) / ths**3)
    return np.eye(3) - b * K + c * (K @ K)


def transform(R: np.ndarray, t: np.ndarray) -> np.ndarray:
    """Homogeneous transforms from rotations (..., 3, 3) and translations (..., 3)."""
    R = np.asarray(R, dtype=float)
    t = np.asarray(t, dtype=float)
    T = np.zeros(np.broadcast_shapes(R.shape[:-2], t.shape[:-1]) + (4, 4))
    T[..., :3, :3] = R
    T[..., :3, 3] = t
    T[..., 3, 3] = 1.0
    return T


def invert(T: np.ndarray) -> np.ndarray:
    """Inverse of homogeneous transforms, shape (..., 4, 4)."""
    R = T[..., :3, :3]
    Rt = np.swapaxes(R, -1, -2)
    return transform(Rt, -np.einsum("...ij,...j->...i", Rt, T[..., :3, 3]))


def pose_vector(T: np.ndarray) -> np.ndarray:
    """``[tx, ty, tz, rx, ry, rz]`` (m, rotation vector) of transforms (..., 4, 4) -> (..., 6)."""
    return np.concatenate([T[..., :3, 3], so3_log(T[..., :3, :3])], axis=-1)


def pose_from_vector(x: np.ndarray) -> np.ndarray:
    """Transforms (..., 4, 4) from ``[tx, ty, tz, rx, ry, rz]`` (..., 6)."""
    x = np.asarray(x, dtype=float)
    return transform(so3_exp(x[..., 3:]), x[..., :3])


def rot_x(angle_rad: float) -> np.ndarray:
    c, s = np.cos(angle_rad), np.sin(angle_rad)
    return np.array([[1.0, 0, 0], [0, c, -s], [0, s, c]])


def rot_z(angle_rad: float) -> np.ndarray:
    c, s = np.cos(angle_rad), np.sin(angle_rad)
    return np.array([[c, -s, 0], [s, c, 0], [0, 0, 1.0]])


def look_at(eye: np.ndarray, target: np.ndarray, up: np.ndarray = (0.0, 0.0, 1.0)) -> np.ndarray:
    """Pose of an OpenCV camera (z forward, y down) at ``eye`` looking at ``target``.

    Parameters
    ----------
    eye, target, up : array, shape (3,)
        In the parent frame (e.g. the robot base), metres.

    Returns
    -------
    T_parent_cam : array, shape (4, 4)
    """
    eye, target, up = (np.asarray(v, dtype=float) for v in (eye, target, up))
    z = target - eye
    z /= np.linalg.norm(z)
    x = np.cross(z, up)
    if np.linalg.norm(x) < 1e-9:
        raise ValueError("camera view direction is parallel to its up vector")
    x /= np.linalg.norm(x)
    y = np.cross(z, x)
    return transform(np.stack([x, y, z], axis=1), eye)
