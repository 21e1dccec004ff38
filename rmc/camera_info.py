"""The camera of the images a ROS bag holds, from their ``sensor_msgs/CameraInfo`` (REP 104).

camera_info describes the camera at the resolution it was calibrated at (``width``, ``height``,
``K``, ``D``, ``R``, ``P``). The images may be a region of it (``roi``, in full-resolution
pixels; all zero: the whole) read out with binning (``binning_x``, ``binning_y``; 0 means 1).
With OpenCV's pixel centres at integer coordinates, pixel ``u'`` of the reduced image covers
the full-resolution pixels ``x0 + b u' .. x0 + b u' + b - 1``, so its centre is
``u = x0 + b u' + (b - 1) / 2`` and

    K' = S K,   P' = S P,   S = [[1/bx, 0, -(x0 + (bx - 1)/2) / bx],
                                 [0, 1/by, -(y0 + (by - 1)/2) / by],
                                 [0, 0, 1]].

(ROS's ``image_geometry`` leaves out the ``(b - 1)/2``: a quarter pixel at 2x2 binning.) The
distortion acts on normalised coordinates and is the same for every region and binning.

Which camera the images have:

- **raw images** (``image_raw``, ``image``, ``image_color``) through a ``plumb_bob`` lens
  (``D`` = k1, k2, p1, p2, k3), a ``rational_polynomial`` one (k1, k2, p1, p2, k3, k4, k5,
  k6) or an ``equidistant`` one (a fisheye: k1..k4 of OpenCV's ``cv::fisheye``): ``K'`` and
  ``D`` with that model (`rmc.camera`), which rmc measures with, the images as they are (a
  fisheye is not resampled: rectified, its views were 1.6 times further from the truth,
  docs/camera.md);
- **rectified images** (``image_rect``, ``image_rect_color``: ``image_proc`` has removed the
  distortion already): ``P'[:, :3]`` without distortion.

A rectified camera's frame is the raw one turned by ``R`` (identity for one camera, and ``P``'s
fourth column is zero but for the right camera of a stereo pair). Both are constant, so the
base row (or, eye-in-hand, row ``n``) takes them up like any other camera placement.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from .camera import CameraIntrinsics

#: ROS's distortion models (``distortion_model``): rmc's lens model for each
#: (`rmc.camera.DISTORTION_MODELS`) and the numbers of coefficients ``D`` may have
ROS_DISTORTION_MODELS = {"plumb_bob": ("plumb_bob", (4, 5)),
                         "rational_polynomial": ("plumb_bob", (8,)),
                         "equidistant": ("equidistant", (4,))}


@dataclass(frozen=True)
class ImageCamera:
    """The camera of the images an import writes.

    Attributes
    ----------
    camera : CameraIntrinsics
        Of the written images (their size, K, distortion).
    bag_size : tuple of 2 int
        ``(width, height)`` of the bag's images, px.
    how : str
        What was taken, one line (for the printout).
    info : dict
        The same for dataset.yaml (``camera_info``).
    """

    camera: CameraIntrinsics
    bag_size: tuple[int, int]
    how: str = ""
    info: dict = field(default_factory=dict)


def rectified_topic(topic: str) -> bool:
    """Whether an image topic carries rectified images by ROS's names (``image_rect*``)."""
    return topic.rstrip("/").rsplit("/", 1)[-1].startswith("image_rect")


def _field(msg, name: str):
    """A CameraInfo field by its ROS 2 (lower-case) or ROS 1 (upper-case) name."""
    v = getattr(msg, name, None)
    return getattr(msg, name.upper(), None) if v is None else v


def camera_info_fields(msg) -> dict[str, np.ndarray]:
    """The fields of a camera_info that fix the camera of its images, by name (K, D, R, P, the
    size, the model, binning and roi), for telling whether two messages describe one camera."""
    roi = getattr(msg, "roi", None)
    return {"K": np.asarray(_field(msg, "k"), float), "D": np.asarray(_field(msg, "d"), float),
            "R": np.asarray(_field(msg, "r"), float), "P": np.asarray(_field(msg, "p"), float),
            "size": np.array([int(msg.width), int(msg.height)]),
            "distortion_model": np.array(str(msg.distortion_model)),
            "binning": np.array([int(msg.binning_x), int(msg.binning_y)]),
            "roi": np.array([int(roi.x_offset), int(roi.y_offset), int(roi.width),
                             int(roi.height)] if roi is not None else [0, 0, 0, 0])}


def reduction(x0: int, y0: int, bx: int, by: int) -> np.ndarray:
    """``S`` of the module docstring: full-resolution pixels to the reduced image's, (3, 3)."""
    return np.array([[1.0 / bx, 0.0, -(x0 + (bx - 1) / 2.0) / bx],
                     [0.0, 1.0 / by, -(y0 + (by - 1) / 2.0) / by],
                     [0.0, 0.0, 1.0]])


def camera_from_info(msg, *, rectified: bool) -> ImageCamera:
    """The camera of a camera_info's images (module docstring).

    Parameters
    ----------
    msg : sensor_msgs CameraInfo (ROS 1 or ROS 2, as rosbags deserialises it)
    rectified : bool
        The images are rectified already (an ``image_rect`` topic).

    Returns
    -------
    ImageCamera

    Raises
    ------
    ValueError
        An uncalibrated camera (K zero), an unknown distortion model or a wrong number of
        coefficients for it, a region outside the calibrated image, a zero P for rectified
        images; the message names the field.
    """
    K = np.asarray(_field(msg, "k"), dtype=float).reshape(-1)
    D = np.asarray(_field(msg, "d"), dtype=float).reshape(-1)
    P = np.asarray(_field(msg, "p"), dtype=float).reshape(-1)
    if K.size != 9 or not np.any(K):
        raise ValueError(f"K is {'all zero' if K.size == 9 else 'not 3x3'} (the camera is not "
                         "calibrated)")
    W, H = int(msg.width), int(msg.height)
    if W <= 0 or H <= 0:
        raise ValueError(f"width and height must be positive, got {msg.width}x{msg.height}")
    model = str(msg.distortion_model).strip().lower()
    if not model and not np.any(D):
        model = "plumb_bob"  # no model named and no distortion: a pinhole
    if model not in ROS_DISTORTION_MODELS:
        raise ValueError(f"distortion_model {msg.distortion_model!r} is not one rmc reads "
                         f"(expected {', '.join(ROS_DISTORTION_MODELS)})")
    lens, counts = ROS_DISTORTION_MODELS[model]
    if D.size and D.size not in counts:
        raise ValueError(f"distortion_model {model} with {D.size} coefficients in D (expected "
                         f"{' or '.join(map(str, counts))})")
    bx, by = (max(int(getattr(msg, f"binning_{a}", 0) or 0), 1) for a in "xy")
    roi = getattr(msg, "roi", None)
    x0, y0, rw, rh = ((int(roi.x_offset), int(roi.y_offset), int(roi.width), int(roi.height))
                      if roi is not None else (0, 0, 0, 0))
    if (x0, y0, rw, rh) == (0, 0, 0, 0):
        rw, rh = W, H
    if rw <= 0 or rh <= 0 or x0 + rw > W or y0 + rh > H:
        raise ValueError(f"roi {rw}x{rh} at ({x0}, {y0}) does not lie in the calibrated "
                         f"{W}x{H} image")
    size = (rw // bx, rh // by)
    S = reduction(x0, y0, bx, by)
    K_img = S @ K.reshape(3, 3)
    P_img = S @ P.reshape(3, 4) if P.size == 12 and P[0] > 0 and P[5] > 0 else None
    info = {"distortion_model": model, "binning": [bx, by], "roi": [x0, y0, rw, rh],
            "calibrated_size": [W, H]}
    reduced = "" if (bx, by, x0, y0, rw, rh) == (1, 1, 0, 0, W, H) else \
        f"; region {rw}x{rh} at ({x0}, {y0}) binned {bx}x{by} of the calibrated {W}x{H}"
    if rectified:
        if P_img is None:
            raise ValueError("P is zero or not 3x4, and rectified images need it (or give "
                             "image_rectified=false for raw images)")
        cam = CameraIntrinsics(size[0], size[1], P_img[:, :3])
        return ImageCamera(cam, size, f"rectified images: camera_info's P{reduced}",
                           {**info, "images": "rectified", "camera": "P"})
    if model == "equidistant" and D.size != 4:
        raise ValueError(f"distortion_model equidistant needs 4 coefficients in D, got {D.size}")
    cam = CameraIntrinsics(size[0], size[1], K_img, D, lens)
    return ImageCamera(cam, size, f"raw images: camera_info's K and D ({model})"
                       f"{reduced}", {**info, "images": "raw", "camera": "K, D"})

__all__ = ["ROS_DISTORTION_MODELS", "ImageCamera", "camera_from_info", "camera_info_fields",
           "rectified_topic", "reduction"]
