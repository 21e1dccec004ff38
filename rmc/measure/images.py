"""Loading views: files to 8-bit grey images; missing, corrupt and blank views."""

from __future__ import annotations

import os
from pathlib import Path

import cv2
import numpy as np

from .rejections import RejectReason, ViewRejected


def load_image(path: str | os.PathLike) -> np.ndarray:
    """Read an image file as stored (grey, BGR or BGRA; 8 or 16 bit).

    Raises
    ------
    ViewRejected
        ``FILE_MISSING`` or ``CORRUPT_IMAGE``.
    """
    path = Path(path)
    if path.is_dir():
        raise ViewRejected(RejectReason.FILE_MISSING, f"{path} is a folder, not an image file")
    if not path.is_file():
        raise ViewRejected(RejectReason.FILE_MISSING, str(path))
    data = np.fromfile(path, dtype=np.uint8)
    # imdecode returns None for truncated files and CRC errors (libpng complains on stderr)
    image = cv2.imdecode(data, cv2.IMREAD_UNCHANGED) if data.size else None
    if image is None or image.size == 0:
        raise ViewRejected(RejectReason.CORRUPT_IMAGE, str(path))
    return image


def _to_gray_u8(image: np.ndarray) -> np.ndarray:
    image = np.asarray(image)
    if image.dtype == np.uint16:
        image = (image >> 8).astype(np.uint8)
    if image.dtype != np.uint8:
        raise ValueError(f"image must be uint8 (or uint16), got {image.dtype}")
    if image.ndim == 3 and image.shape[2] == 1:
        image = image[..., 0]
    if image.ndim == 3 and image.shape[2] in (3, 4):
        code = cv2.COLOR_BGR2GRAY if image.shape[2] == 3 else cv2.COLOR_BGRA2GRAY
        image = cv2.cvtColor(image, code)
    if image.ndim != 2:
        raise ValueError(f"image must be (H, W) or (H, W, 3|4), got shape {image.shape}")
    return np.ascontiguousarray(image)


def _blank_std(gray: np.ndarray) -> float:
    # std of a 4x-averaged copy: pixel noise drops 4x, any real structure survives
    small = cv2.resize(gray, None, fx=0.25, fy=0.25, interpolation=cv2.INTER_AREA)
    return float(np.std(small))

