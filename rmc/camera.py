"""Pinhole camera geometry (OpenCV conventions: z forward, y down, pixels
from the centre of the top-left pixel)."""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from .targets import BoardSpec, CharucoSpec, Target  # noqa: F401  (re-exported)


@dataclass(frozen=True)
class CameraIntrinsics:
    """A calibrated camera.

    Attributes
    ----------
    width, height : int
        Image size, px.
    K : array, shape (3, 3)
        Camera matrix, px.
    dist : array, shape (n,)
        OpenCV distortion coefficients ``k1, k2, p1, p2[, k3]`` (n = 0, 4 or 5).
    """

    width: int
    height: int
    K: np.ndarray
    dist: np.ndarray = field(default_factory=lambda: np.zeros(0))

    def __post_init__(self) -> None:
        K = np.array(self.K, dtype=float)
        dist = np.array(self.dist, dtype=float).reshape(-1)
        if K.shape != (3, 3):
            raise ValueError(f"camera K must be 3x3, got shape {K.shape}")
        if dist.size not in (0, 4, 5, 8):
            raise ValueError(f"camera dist must have 0, 4, 5 or 8 coefficients, got {dist.size}")
        if int(self.width) <= 0 or int(self.height) <= 0:
            raise ValueError("camera width and height must be positive")
        for name, v in (("K", K), ("dist", dist)):
            v.setflags(write=False)
            object.__setattr__(self, name, v)
        object.__setattr__(self, "width", int(self.width))
        object.__setattr__(self, "height", int(self.height))

    @classmethod
    def from_fovy(cls, width: int, height: int, fovy_deg: float) -> CameraIntrinsics:
        """The intrinsics of a MuJoCo camera (docs/method.md §9): ``fx = fy = (H/2)/tan(fovy/2)``,
        principal point ``((W-1)/2, (H-1)/2)``."""
        f = (height / 2.0) / np.tan(np.deg2rad(fovy_deg) / 2.0)
        K = np.array([[f, 0.0, (width - 1) / 2.0], [0.0, f, (height - 1) / 2.0], [0, 0, 1.0]])
        return cls(width, height, K, np.zeros(5))


def project(camera: CameraIntrinsics, T_cam_obj: np.ndarray, X_obj: np.ndarray) -> np.ndarray:
    """Project points into the image with OpenCV's distortion model.

    Parameters
    ----------
    camera : CameraIntrinsics
    T_cam_obj : array, shape (..., 4, 4)
    X_obj : array, shape (n_points, 3)

    Returns
    -------
    uv_px : array, shape (..., n_points, 2)
        Pixel coordinates; points behind the camera come out NaN.
    """
    X = np.einsum("...ij,nj->...ni", T_cam_obj[..., :3, :3], X_obj) + T_cam_obj[..., None, :3, 3]
    z = X[..., 2]
    zs = np.where(z > 0, z, np.nan)
    x, y = X[..., 0] / zs, X[..., 1] / zs
    d = np.zeros(8)
    d[: camera.dist.size] = camera.dist
    k1, k2, p1, p2, k3 = d[:5]
    r2 = x * x + y * y
    radial = 1 + k1 * r2 + k2 * r2**2 + k3 * r2**3
    if camera.dist.size == 8:
        radial = radial / (1 + d[5] * r2 + d[6] * r2**2 + d[7] * r2**3)
    xd = x * radial + 2 * p1 * x * y + p2 * (r2 + 2 * x * x)
    yd = y * radial + p1 * (r2 + 2 * y * y) + 2 * p2 * x * y
    K = camera.K
    return np.stack([K[0, 0] * xd + K[0, 1] * yd + K[0, 2], K[1, 1] * yd + K[1, 2]], axis=-1)
