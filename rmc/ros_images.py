"""ROS image messages as OpenCV arrays: encodings, 16-bit depths, JPEG quality.

``sensor_msgs/Image`` in ``mono8``, ``bgr8``, ``rgb8``, ``bgra8``, ``rgba8`` (the alpha
dropped) or a raw Bayer mosaic (``bayer_rggb8``, ``_bggr8``, ``_gbrg8``, ``_grbg8``: a machine
vision camera's raw output, demosaiced by OpenCV), rows of ``step`` bytes, and
``sensor_msgs/CompressedImage`` (whatever OpenCV decodes). 16-bit images (``mono16``,
``16UC1``, ``bgr16``, ``rgb16``, ``bgra16``, ``rgba16``, ``bayer_*16``, either byte order, or a
16-bit PNG) are scaled to 8 bits by the depth their samples hold, which the message does not
say: ``bits`` (10, 12, 14, 16), or by default each image's own, the smallest that holds its
brightest pixel (`to_8bit`). A JPEG's quality is read from its quantisation table
(`jpeg_quality`; docs/camera.md).
"""

from __future__ import annotations

from functools import lru_cache

import numpy as np

#: Bayer mosaics by the colours of their top-left 2x2 block, as ROS names them, and OpenCV's
#: demosaicing to BGR (OpenCV's own codes name the second row: RGGB is ``BayerBG``).
_BAYER = {f"bayer_{layout}{depth}": f"COLOR_Bayer{layout.upper()}2BGR"
          for layout in ("rggb", "bggr", "gbrg", "grbg") for depth in (8, 16)}
_CHANNELS = {"mono8": 1, "bgr8": 3, "rgb8": 3, "bgra8": 4, "rgba8": 4,
             "mono16": 1, "16uc1": 1, "bgr16": 3, "rgb16": 3, "bgra16": 4, "rgba16": 4,
             **{k: 1 for k in _BAYER}}
IMAGE_ENCODINGS = tuple(k.upper() if k == "16uc1" else k for k in _CHANNELS)
#: the bit depths a 16-bit sample may hold (``image_bits=auto`` takes the smallest that holds
#: an image's brightest pixel)
IMAGE_BITS = (10, 12, 14, 16)
IMAGE_MSG = "sensor_msgs/msg/Image"
COMPRESSED_MSG = "sensor_msgs/msg/CompressedImage"


#: below this JPEG quality (IJG scale) the measured poses' covariances come out optimistic
#: (docs/camera.md: mean Mahalanobis^2 6.6-7.7 for 6 at 50-70, 3.9-5.0 at 80-90 and for PNG)
JPEG_QUALITY_WARN = 70


def _jpeg_luma_table(data: bytes) -> np.ndarray | None:
    """The first quantisation table (Tq = 0, zigzag order) of a JPEG's DQT segments, or None
    when ``data`` is no JPEG or has none."""
    if data[:2] != b"\xff\xd8":
        return None
    i = 2
    while i + 4 <= len(data) and data[i] == 0xFF:
        marker, length = data[i + 1], int.from_bytes(data[i + 2:i + 4], "big")
        if marker == 0xDA:  # start of scan: no table before it
            return None
        if marker == 0xDB:
            j, end = i + 4, i + 2 + length
            while j < end:
                precision, table = data[j] >> 4, data[j] & 0x0F
                size = 128 if precision else 64
                values = np.frombuffer(data[j + 1:j + 1 + size], ">u2" if precision else "u1")
                if table == 0 and values.size == 64:
                    return values.astype(float)
                j += 1 + size
        i += 2 + length
    return None


@lru_cache(maxsize=1)
def _ijg_tables() -> np.ndarray:
    """The luminance tables of the IJG qualities 1..100, shape (100, 64), from OpenCV's own
    encoder (libjpeg's scaling of the standard table)."""
    import cv2

    grey = np.full((8, 8), 128, np.uint8)
    return np.array([_jpeg_luma_table(cv2.imencode(".jpg", grey, [cv2.IMWRITE_JPEG_QUALITY,
                                                                  q])[1].tobytes())
                     for q in range(1, 101)])


def jpeg_quality(data: bytes) -> int | None:
    """The IJG quality (1..100) whose luminance table is nearest a JPEG's, or None for data
    that is no JPEG. A camera's own encoder need not use IJG's tables: the nearest quality is
    then an equivalent, not its setting."""
    table = _jpeg_luma_table(bytes(data))
    if table is None:
        return None
    d = np.abs(np.log(_ijg_tables()) - np.log(np.maximum(table, 1.0))).sum(axis=1)
    return int(np.argmin(d)) + 1


def to_8bit(img: np.ndarray, bits: int | None = None) -> tuple[np.ndarray, int]:
    """A 16-bit image as 8 bits: ``round(x * 255 / (2^bits - 1))``.

    A 16-bit sample holds 10, 12, 14 or 16 bits of a sensor, and the message does not say
    which. With ``bits`` None, each image's own: the smallest of `IMAGE_BITS` that holds its
    brightest pixel. A saturated pixel (``2^bits - 1``) stays saturated (255), which the
    glare rule of the measurement reads as washed out; contrast scaling does not move corners.

    Returns
    -------
    img8 : array, uint8, the shape of ``img``
    bits : int
        The depth taken.
    """
    x = np.asarray(img)
    peak = int(x.max()) if x.size else 0
    if bits is None:
        bits = next(b for b in IMAGE_BITS if peak < 2 ** b)
    elif peak >= 2 ** bits:
        raise ValueError(f"a pixel of {peak} does not fit image_bits={bits} (at most "
                         f"{2 ** bits - 1}; give a larger image_bits, or auto)")
    scale = 255.0 / (2 ** bits - 1)
    return np.clip(np.rint(x * scale), 0, 255).astype(np.uint8), int(bits)


def decode_image(msg, msgtype: str, bits: int | None = None) -> tuple[np.ndarray, int]:
    """An image message as a grey (H, W) or BGR (H, W, 3) uint8 array.

    Parameters
    ----------
    msg : sensor_msgs Image or CompressedImage
    msgtype : str
    bits : int, optional
        For 16-bit images: the bits a sample holds (`to_8bit`); None: each image's own.

    Returns
    -------
    img : array, uint8
    bits : int
        8 for 8-bit images, else the depth `to_8bit` took.

    Raises
    ------
    ValueError
        An encoding not in `IMAGE_ENCODINGS`, or data that does not decode.
    """
    import cv2

    if msgtype == COMPRESSED_MSG:
        img = cv2.imdecode(np.frombuffer(bytes(msg.data), np.uint8), cv2.IMREAD_UNCHANGED)
        if img is None:
            raise ValueError(f"compressed image ({msg.format!r}) does not decode")
        if img.dtype == np.uint16:
            if img.ndim == 3 and img.shape[2] == 4:
                img = cv2.cvtColor(img, cv2.COLOR_BGRA2BGR)
            return to_8bit(img, bits)
        if img.dtype != np.uint8:
            raise ValueError(f"compressed image ({msg.format!r}) is {img.dtype}, not 8 or 16 "
                             "bit")
        return img, 8
    enc = str(msg.encoding).lower()
    if enc not in _CHANNELS:
        raise ValueError(f"image encoding {msg.encoding!r} is not supported (expected "
                         f"{', '.join(IMAGE_ENCODINGS)})")
    ch = _CHANNELS[enc]
    wide = enc.endswith("16") or enc == "16uc1"
    bpp = ch * (2 if wide else 1)
    h, w, step = int(msg.height), int(msg.width), int(msg.step)
    data = np.frombuffer(bytes(msg.data), np.uint8)
    if step < w * bpp or data.size < h * step:
        raise ValueError(f"image data of {data.size} bytes is short for {w}x{h} {enc} "
                         f"(step {step})")
    rows = np.ascontiguousarray(data[:h * step].reshape(h, step)[:, :w * bpp])
    if wide:
        rows = rows.view(">u2" if int(getattr(msg, "is_bigendian", 0)) else "<u2")
        rows = rows.astype(np.uint16)
    img = rows.reshape((h, w) if ch == 1 else (h, w, ch))
    if enc in _BAYER:
        if h < 2 or w < 2:
            raise ValueError(f"a {w}x{h} {enc} mosaic is too small to demosaic")
        img = cv2.cvtColor(img, getattr(cv2, _BAYER[enc]))
    else:
        convert = {3: cv2.COLOR_RGB2BGR, 4: cv2.COLOR_RGBA2BGR}.get(ch) \
            if enc.startswith("rgb") else {4: cv2.COLOR_BGRA2BGR}.get(ch)
        img = cv2.cvtColor(img, convert) if convert is not None else img.copy()
    return to_8bit(img, bits) if wide else (img, 8)


def encode_png(img: np.ndarray) -> bytes:
    import cv2

    ok, buf = cv2.imencode(".png", img)
    if not ok:
        raise RuntimeError("PNG encoding failed")
    return buf.tobytes()


# ----------------------------------------------------------------------------- the import


__all__ = ["COMPRESSED_MSG", "IMAGE_BITS", "IMAGE_ENCODINGS", "IMAGE_MSG", "JPEG_QUALITY_WARN",
           "decode_image", "encode_png", "jpeg_quality", "to_8bit"]
