"""Camera geometry (OpenCV conventions: z forward, y down, pixels from the centre of the
top-left pixel), for the two lens models a ROS ``camera_info`` names for real rigs.

``plumb_bob`` (OpenCV's standard model, ``cv2.projectPoints``): ``(x, y) = (X/Z, Y/Z)``,
``r^2 = x^2 + y^2``, ``x_d = x (1 + k1 r^2 + k2 r^4 + k3 r^6) / (1 + k4 r^2 + k5 r^4 + k6 r^6)
+ 2 p1 x y + p2 (r^2 + 2 x^2)`` and ``y_d`` likewise, with 0, 4 (k1, k2, p1, p2), 5 (and k3)
or 8 (and k4..k6, ROS's ``rational_polynomial``) coefficients.

``equidistant`` (a fisheye, OpenCV's ``cv::fisheye``, 4 coefficients k1..k4): the angle from
the axis ``theta = atan(r)`` is mapped to ``theta_d = theta (1 + k1 theta^2 + k2 theta^4 +
k3 theta^6 + k4 theta^8)`` and ``(x_d, y_d) = (theta_d / r) (x, y)``. With no coefficients it is
still not the pinhole: ``theta_d = theta`` (the image radius grows with the angle, not its
tangent), so an equidistant camera always carries its four.

Either way ``u = fx x_d + s y_d + cx``, ``v = fy y_d + cy`` (``s = K[0, 1]``, fixed).
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from .targets import BoardSpec, CharucoSpec, Target  # noqa: F401  (re-exported)

#: The lens models (ROS ``camera_info.distortion_model`` names) and their coefficient counts.
DISTORTION_MODELS = {"plumb_bob": (0, 4, 5, 8), "equidistant": (4,)}
#: Below this ``r = |(X/Z, Y/Z)|`` the equidistant map is taken at its limit (``theta_d / r ->
#: 1``); its relative error there is below 1e-16.
_SMALL_R = 1e-8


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
        Distortion coefficients of ``distortion_model`` (module docstring): ``k1, k2, p1,
        p2[, k3[, k4, k5, k6]]`` (n = 0, 4, 5 or 8) for ``plumb_bob``, ``k1..k4`` for
        ``equidistant``.
    distortion_model : {'plumb_bob', 'equidistant'}
    """

    width: int
    height: int
    K: np.ndarray
    dist: np.ndarray = field(default_factory=lambda: np.zeros(0))
    distortion_model: str = "plumb_bob"

    def __post_init__(self) -> None:
        K = np.array(self.K, dtype=float)
        dist = np.array(self.dist, dtype=float).reshape(-1)
        if K.shape != (3, 3):
            raise ValueError(f"camera K must be 3x3, got shape {K.shape}")
        counts = DISTORTION_MODELS.get(self.distortion_model)
        if counts is None:
            raise ValueError(f"camera distortion_model must be one of "
                             f"{', '.join(DISTORTION_MODELS)}, got {self.distortion_model!r}")
        if dist.size not in counts:
            raise ValueError(f"camera dist of a {self.distortion_model} lens must have "
                             f"{' or '.join(map(str, counts))} coefficients, got {dist.size}")
        if int(self.width) <= 0 or int(self.height) <= 0:
            raise ValueError("camera width and height must be positive")
        for name, v in (("K", K), ("dist", dist)):
            v.setflags(write=False)
            object.__setattr__(self, name, v)
        object.__setattr__(self, "width", int(self.width))
        object.__setattr__(self, "height", int(self.height))

    @property
    def equidistant(self) -> bool:
        """Whether the lens is a fisheye (`equidistant` model)."""
        return self.distortion_model == "equidistant"

    @property
    def distorted(self) -> bool:
        """Whether the image differs from the pinhole's of ``K`` (an equidistant lens always
        does)."""
        return self.equidistant or bool(np.any(self.dist != 0))

    @classmethod
    def from_fovy(cls, width: int, height: int, fovy_deg: float) -> CameraIntrinsics:
        """The intrinsics of a MuJoCo camera (docs/method.md §9): ``fx = fy = (H/2)/tan(fovy/2)``,
        principal point ``((W-1)/2, (H-1)/2)``."""
        f = (height / 2.0) / np.tan(np.deg2rad(fovy_deg) / 2.0)
        K = np.array([[f, 0.0, (width - 1) / 2.0], [0.0, f, (height - 1) / 2.0], [0, 0, 1.0]])
        return cls(width, height, K, np.zeros(5))


def equidistant_distort(x: np.ndarray, y: np.ndarray, k: np.ndarray, derivatives: bool = False):
    """The equidistant map of normalised points (module docstring).

    Parameters
    ----------
    x, y : array, shape (...)
        ``X/Z``, ``Y/Z``.
    k : array, shape (4,)
        k1..k4.
    derivatives : bool
        Also return ``d(x_d, y_d)/d(x, y)`` (..., 2, 2) and ``d(x_d, y_d)/d(k1..k4)``
        (..., 2, 4).

    Returns
    -------
    xd, yd : array, shape (...)
        (and the two Jacobians when asked)
    """
    k1, k2, k3, k4 = (float(v) for v in k)
    r = np.hypot(x, y)
    small = r < _SMALL_R
    rs = np.where(small, 1.0, r)
    th = np.arctan(r)
    t2 = th * th
    poly = 1 + t2 * (k1 + t2 * (k2 + t2 * (k3 + t2 * k4)))
    # s = theta_d / r, -> 1 as r -> 0 (theta = r - r^3/3 ..., theta_d = theta (1 + k1 r^2 ...))
    s = np.where(small, 1.0, th * poly / rs)
    xd, yd = s * x, s * y
    if not derivatives:
        return xd, yd
    dthd_dth = 1 + t2 * (3 * k1 + t2 * (5 * k2 + t2 * (7 * k3 + t2 * 9 * k4)))
    # ds/dr / r = (theta_d'(theta) theta'(r) r - theta_d) / r^3, -> 2 (k1 - 1/3) at r = 0
    ds_r = np.where(small, 2.0 * (k1 - 1.0 / 3.0),
                    (dthd_dth * rs / (1 + rs * rs) - th * poly) / rs**3)
    Dd = np.empty(x.shape + (2, 2))
    Dd[..., 0, 0] = s + ds_r * x * x
    Dd[..., 0, 1] = Dd[..., 1, 0] = ds_r * x * y
    Dd[..., 1, 1] = s + ds_r * y * y
    # d theta_d / d k_i = theta^(2i+1); (x_d, y_d) = theta_d (x, y) / r
    pw = np.where(small, 0.0, th / rs)[..., None] * t2[..., None] ** np.arange(1, 5)
    Dk = np.stack([x[..., None] * pw, y[..., None] * pw], axis=-2)
    return xd, yd, Dd, Dk


def project(camera: CameraIntrinsics, T_cam_obj: np.ndarray, X_obj: np.ndarray) -> np.ndarray:
    """Project points into the image through the camera's lens model (module docstring).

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
    if camera.equidistant:
        xd, yd = equidistant_distort(x, y, camera.dist)
    else:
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


#: Undistortion's iterations: to 1e-12 in normalised coordinates (1e-9 px at f = 1000 px).
_UNDISTORT_CRITERIA = (3, 100, 1e-14)   # cv2.TERM_CRITERIA_COUNT | EPS


def normalised_points(camera: CameraIntrinsics, uv_px: np.ndarray) -> np.ndarray:
    """The lens model inverted: pixels to ideal normalised points ``(X/Z, Y/Z)``.

    ``cv2.undistortPoints`` (plumb_bob) or ``cv2.fisheye.undistortPoints`` (equidistant) of
    the distorted normalised points (the skew taken out here: OpenCV's ignores it), iterated
    to 1e-14 (`project` of the result returns the pixel to about 1e-9 px where the
    model is invertible).

    Parameters
    ----------
    camera : CameraIntrinsics
    uv_px : array, shape (k, 2)

    Returns
    -------
    xy : array, shape (k, 2)
    """
    import cv2

    uv = np.asarray(uv_px, dtype=np.float64).reshape(-1, 2)
    K = camera.K
    # to distorted normalised points here: OpenCV's undistortion leaves out the skew K[0, 1]
    yd = (uv[:, 1] - K[1, 2]) / K[1, 1]
    xd = (uv[:, 0] - K[0, 2] - K[0, 1] * yd) / K[0, 0]
    pts = np.stack([xd, yd], axis=1).reshape(-1, 1, 2)
    if camera.equidistant:
        xy = cv2.fisheye.undistortPoints(pts, np.eye(3), camera.dist, None, None, None,
                                         _UNDISTORT_CRITERIA)
    elif camera.dist.size:
        xy = cv2.undistortPoints(pts, np.eye(3), camera.dist, None, None, None,
                                 _UNDISTORT_CRITERIA)
    else:
        xy = pts
    return xy.reshape(-1, 2)


def pinhole_points(camera: CameraIntrinsics, uv_px: np.ndarray) -> np.ndarray:
    """Pixels (k, 2) undistorted and mapped back by the camera's ``K``: where a pinhole of the
    same ``K`` would have seen them (a plane's points lie on a homography there). Unchanged
    for an undistorted camera."""
    uv = np.asarray(uv_px, dtype=np.float64).reshape(-1, 2)
    if not camera.distorted:
        return uv
    xy = normalised_points(camera, uv)
    K = camera.K
    return np.stack([K[0, 0] * xy[:, 0] + K[0, 1] * xy[:, 1] + K[0, 2],
                     K[1, 1] * xy[:, 1] + K[1, 2]], axis=1)


__all__ = ["CameraIntrinsics", "DISTORTION_MODELS", "project", "equidistant_distort",
           "normalised_points", "pinhole_points", "BoardSpec", "CharucoSpec", "Target"]
