"""Lens distortion rendered exactly: an ideal wide view, resampled through OpenCV's model.

MuJoCo renders pinhole views only. A camera with distortion coefficients ``dist`` (OpenCV's
``k1, k2, p1, p2[, k3]``) maps the normalised ideal point ``x = X/Z`` to the pixel

    u = K · d(x),   d(x) = x (1 + k1 r² + k2 r⁴ + k3 r⁶) + tangential(p1, p2),  r = |x|

(`rmc.camera.project`, equal to `cv2.projectPoints`), and a fisheye (``equidistant``, k1..k4)
to ``d(x) = (θ_d / r) x``, ``θ_d = θ (1 + k1 θ² + ... + k4 θ⁸)``, ``θ = atan r`` (equal to
`cv2.fisheye.projectPoints`). So the distorted image is ``I(u) = I_ideal(d⁻¹(K⁻¹ u))``: for
every output pixel centre `rmc.camera.normalised_points` inverts the model (checked by
distorting back, to 1e-6 px), and the ideal view is sampled
there. The ideal view is rendered ``supersample`` times finer than the output, with a field of
view wide enough to hold every ``d⁻¹(K⁻¹ u)``, low-passed by a centred box of one output pixel
(a trapezoid kernel of ``supersample`` source pixels, so no shift) and sampled bilinearly
with weights computed in float64 (`cv2.remap` quantises positions to 1/32 px). Then a true
corner ``X`` lands where ``cv2.projectPoints(X, r, t, K, dist)`` puts it.
"""

from __future__ import annotations

from dataclasses import dataclass

import cv2
import numpy as np

from rmc.camera import CameraIntrinsics, normalised_points, project

#: Source pixels kept beyond the farthest sample (bilinear taps plus the low-pass kernel).
_PAD_PX = 4
_ROUND_TRIP_PX = 1e-6


@dataclass(frozen=True)
class LensResampler:
    """How a distorted camera's image is made from an ideal, supersampled render.

    Attributes
    ----------
    camera : CameraIntrinsics
        The real camera (with ``dist``); the output size is its ``height x width``.
    render_camera : CameraIntrinsics
        The ideal MuJoCo camera that is rendered (``fx = fy = supersample * fy``, centred
        principal point, no distortion).
    supersample : int
    index : array of int64, shape (4, H*W)
        Flat indices into the ideal image of each output pixel's four bilinear taps.
    weight : array of float32, shape (4, H*W)
        Their weights (sum 1 per output pixel; computed in float64).
    """

    camera: CameraIntrinsics
    render_camera: CameraIntrinsics
    supersample: int
    index: np.ndarray
    weight: np.ndarray

    def kernel(self) -> np.ndarray:
        """The low-pass taps: a box of one output pixel on the ideal grid, odd length."""
        s = self.supersample
        if s % 2:
            return np.full(s, 1.0 / s)
        k = np.ones(s + 1)
        k[[0, -1]] = 0.5
        return k / s

    def apply(self, ideal: np.ndarray) -> np.ndarray:
        """The distorted image from an ideal render.

        Parameters
        ----------
        ideal : array of uint8 or float32, shape (H_r, W_r) or (H_r, W_r, 3)
            A view of ``render_camera`` (grey levels 0..255).

        Returns
        -------
        image : array of uint8, shape (H, W) or (H, W, 3)
        """
        src = ideal.astype(np.float32)
        if self.supersample > 1:
            k = self.kernel().astype(np.float32)
            src = cv2.sepFilter2D(src, -1, k, k, borderType=cv2.BORDER_REPLICATE)
        channels = src.reshape(src.shape[0] * src.shape[1], -1)
        out = np.empty((self.index.shape[1], channels.shape[1]), dtype=np.float32)
        for c in range(channels.shape[1]):
            f = channels[:, c]
            w, i = self.weight, self.index
            out[:, c] = w[0] * f[i[0]] + w[1] * f[i[1]] + w[2] * f[i[2]] + w[3] * f[i[3]]
        shape = (self.camera.height, self.camera.width) + ideal.shape[2:]
        return np.clip(np.rint(out), 0, 255).astype(np.uint8).reshape(shape)


def ideal_coordinates(camera: CameraIntrinsics) -> np.ndarray:
    """Normalised ideal coordinates ``d⁻¹(K⁻¹ u)`` of every output pixel centre.

    Returns
    -------
    xy : array, shape (H, W, 2)

    Raises
    ------
    ValueError
        When the model cannot be inverted over the image (a distortion that folds over).
    """
    W, H = camera.width, camera.height
    u, v = np.meshgrid(np.arange(W, dtype=np.float64), np.arange(H, dtype=np.float64))
    return _undistort(camera, np.stack([u.ravel(), v.ravel()], axis=1)).reshape(H, W, 2)


def _border_pixels(camera: CameraIntrinsics) -> np.ndarray:
    """Pixel centres along the image border, shape (n, 2)."""
    W, H = camera.width, camera.height
    u, v = np.arange(W, dtype=np.float64), np.arange(H, dtype=np.float64)
    return np.concatenate([np.column_stack([u, np.zeros(W)]),
                           np.column_stack([u, np.full(W, H - 1.0)]),
                           np.column_stack([np.zeros(H), v]),
                           np.column_stack([np.full(H, W - 1.0), v])])


def _undistort(camera: CameraIntrinsics, uv: np.ndarray) -> np.ndarray:
    """``d⁻¹(K⁻¹ u)`` of pixels ``uv`` (n, 2), checked by distorting back; shape (n, 2)."""
    xy = normalised_points(camera, uv)
    back = project(camera, np.eye(4), np.column_stack([xy, np.ones(len(xy))]))
    err = float(np.max(np.linalg.norm(back - uv, axis=1))) if len(uv) else 0.0
    if not np.all(np.isfinite(xy)) or not err <= _ROUND_TRIP_PX:
        raise ValueError(f"camera.dist {np.asarray(camera.dist).tolist()}: the distortion "
                         f"cannot be inverted over the {camera.width}x{camera.height} image "
                         f"(round trip {err:.2g} px)")
    return xy


def render_camera(camera: CameraIntrinsics, supersample: int = 2) -> CameraIntrinsics:
    """The ideal MuJoCo camera whose view holds every output pixel's ideal point.

    ``fx = fy = supersample * fy`` of the camera; the size covers the ideal points of the
    image border (where a lens that does not fold over has its extremes) with a margin.
    """
    s = int(supersample)
    if s < 1:
        raise ValueError(f"camera.supersample must be >= 1, got {supersample}")
    f_r = s * float(camera.K[1, 1])
    xy = _undistort(camera, _border_pixels(camera))
    # pixel centres run from -(n-1)/2 to (n-1)/2 about the optical axis
    half = np.abs(xy).max(axis=0) * f_r + _PAD_PX + s
    W_r, H_r = (int(np.ceil(2 * h)) + 1 for h in half)
    fovy = float(np.rad2deg(2.0 * np.arctan((H_r / 2.0) / f_r)))
    return CameraIntrinsics.from_fovy(W_r, H_r, fovy)


def lens_resampler(camera: CameraIntrinsics, supersample: int = 2) -> LensResampler:
    """The ideal render camera and the sampling of a distorted camera's image.

    Parameters
    ----------
    camera : CameraIntrinsics
        A MuJoCo camera's intrinsics (``fx = fy``, centred principal point) with ``dist``.
    supersample : int
        Resolution of the ideal render relative to the output, >= 1.

    Returns
    -------
    resampler : LensResampler
    """
    render = render_camera(camera, supersample)
    W_r, H_r = render.width, render.height
    xy = ideal_coordinates(camera)
    Kr = render.K
    px = xy[..., 0].ravel() * Kr[0, 0] + Kr[0, 2]
    py = xy[..., 1].ravel() * Kr[1, 1] + Kr[1, 2]
    if px.min() < 1 or py.min() < 1 or px.max() > W_r - 2 or py.max() > H_r - 2:
        raise ValueError(f"camera.dist {np.asarray(camera.dist).tolist()}: the ideal view of "
                         "the image's inside reaches beyond its border's (a lens that folds)")
    x0, y0 = np.floor(px), np.floor(py)
    fx, fy = px - x0, py - y0
    x0 = np.clip(x0.astype(np.int64), 0, W_r - 2)
    y0 = np.clip(y0.astype(np.int64), 0, H_r - 2)
    base = y0 * W_r + x0
    index = np.stack([base, base + 1, base + W_r, base + W_r + 1])
    weight = np.stack([(1 - fx) * (1 - fy), fx * (1 - fy), (1 - fx) * fy, fx * fy]
                      ).astype(np.float32)
    return LensResampler(camera, render, int(supersample), index, weight)


__all__ = ["LensResampler", "ideal_coordinates", "lens_resampler",
           "render_camera"]
