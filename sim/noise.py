"""Robot and image noise of a simulated measurement, all drawn from a seeded Generator."""

from __future__ import annotations

from dataclasses import dataclass

import cv2
import numpy as np


@dataclass(frozen=True)
class NoiseSpec:
    """What corrupts a simulated view (configs/noise/*.yaml).

    Attributes
    ----------
    joint_sigma_rad : float
        Joint repeatability: actual angle = commanded + N(0, sigma), rad.
    pixel_sigma : float
        Gaussian image noise, grey levels (0..255).
    blur_sigma_px : float
        Gaussian blur of the image, px; 0 for none.
    light_jitter : float
        Relative change of the light intensities per view, uniform in +-jitter.
    """

    joint_sigma_rad: float = 0.0
    pixel_sigma: float = 0.0
    blur_sigma_px: float = 0.0
    light_jitter: float = 0.0

    def __post_init__(self) -> None:
        for name in ("joint_sigma_rad", "pixel_sigma", "blur_sigma_px", "light_jitter"):
            if not getattr(self, name) >= 0:
                raise ValueError(f"noise {name} must be >= 0, got {getattr(self, name)}")
        if self.light_jitter >= 1:
            raise ValueError("noise light_jitter must be < 1 (a relative change)")

    @classmethod
    def none(cls) -> NoiseSpec:
        """No noise at all."""
        return cls()


def actual_joints(q_cmd_rad: np.ndarray, noise: NoiseSpec, rng: np.random.Generator
                  ) -> np.ndarray:
    """Where the joints really are: commanded + N(0, joint_sigma_rad), shape as ``q_cmd_rad``."""
    q = np.asarray(q_cmd_rad, dtype=float)
    if noise.joint_sigma_rad == 0:
        return q.copy()
    return q + rng.normal(0.0, noise.joint_sigma_rad, q.shape)


def light_scales(n_views: int, noise: NoiseSpec, rng: np.random.Generator) -> np.ndarray:
    """Relative light intensity of each view, uniform in ``1 +- light_jitter``, shape (n,)."""
    if noise.light_jitter == 0:
        return np.ones(n_views)
    return 1.0 + rng.uniform(-noise.light_jitter, noise.light_jitter, n_views)


def corrupt_image(image: np.ndarray, noise: NoiseSpec, rng: np.random.Generator) -> np.ndarray:
    """Blur, then add Gaussian grey-level noise; uint8 in, uint8 out (same shape)."""
    if noise.blur_sigma_px == 0 and noise.pixel_sigma == 0:
        return image
    out = image.astype(np.float32)
    if noise.blur_sigma_px > 0:
        out = cv2.GaussianBlur(out, (0, 0), noise.blur_sigma_px)
    if noise.pixel_sigma > 0:
        # drawn in blocks of rows (the generator fills them in the same order as one draw of
        # the whole image: the same values), so no full-size float64 array is held
        rows = max(1, _NOISE_BLOCK // max(1, out[0].size))
        for r in range(0, out.shape[0], rows):
            block = out[r:r + rows]
            block += rng.normal(0.0, noise.pixel_sigma, block.shape).astype(np.float32)
    np.rint(out, out=out)
    np.clip(out, 0, 255, out=out)
    return out.astype(np.uint8)


#: Grey-level noise values drawn at a time by `corrupt_image`.
_NOISE_BLOCK = 1 << 16
