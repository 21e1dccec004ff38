"""Small ROS bags for the tests, written with rosbags' own writers (ROS 2 .db3/.mcap, ROS 1 .bag).

A recording is a robot that moves between stops along a cosine profile and stands still at
each stop: joint states at 100 Hz (with velocities, optionally with encoder noise), an image
topic at 10 Hz whose frame during stop k is ``still_image(k)`` and during motion
``moving_image``, and camera_info at 1 Hz.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import dataclass
from pathlib import Path

import cv2
import numpy as np

WAM_JOINTS = tuple(f"wam_j{k}" for k in range(1, 8))
TOPICS = {"joints": "/joint_states", "image": "/camera/image_raw",
          "camera_info": "/camera/camera_info"}


@dataclass(frozen=True)
class Recording:
    """What a bag holds.

    Attributes
    ----------
    t_s : array, shape (n,)
        Joint-state stamps, s.
    q_rad, qd_rad_s : array, shape (n, 7)
    stops : array, shape (k, 2)
        Start and end of every still interval, s.
    q_stops : array, shape (k, 7)
    """

    t_s: np.ndarray
    q_rad: np.ndarray
    qd_rad_s: np.ndarray
    stops: np.ndarray
    q_stops: np.ndarray


def stop_and_go(q_stops: np.ndarray, *, still_s: float | Sequence[float] = 1.0,
                move_s: float = 0.8, rate_hz: float = 100.0, noise_rad: float = 0.0,
                rng: np.random.Generator | None = None) -> Recording:
    """Joint states: a move into the first stop, then still / move / still ..., a move out
    (``still_s``: every stop's length, or one per stop)."""
    q_stops = np.asarray(q_stops, dtype=float)
    still = np.broadcast_to(np.asarray(still_s, dtype=float), (len(q_stops),))
    waypoints = np.vstack([q_stops[0] - 0.3, q_stops, q_stops[-1] + 0.3])
    t_list, q_list, qd_list, stops = [], [], [], []
    t0 = 0.0
    dt = 1.0 / rate_hz
    for k in range(len(waypoints) - 1):
        a, b = waypoints[k], waypoints[k + 1]
        tau = np.arange(0.0, move_s, dt)
        s = 0.5 * (1 - np.cos(np.pi * tau / move_s))
        sd = 0.5 * np.pi / move_s * np.sin(np.pi * tau / move_s)
        t_list.append(t0 + tau)
        q_list.append(a + np.outer(s, b - a))
        qd_list.append(np.outer(sd, b - a))
        t0 += tau.size * dt
        if k < len(q_stops):
            n = int(round(still[k] * rate_hz))
            t_list.append(t0 + dt * np.arange(n))
            q_list.append(np.repeat(b[None], n, axis=0))
            qd_list.append(np.zeros((n, 7)))
            stops.append((t0, t0 + dt * (n - 1)))
            t0 += n * dt
    t = np.concatenate(t_list) + 1.0  # stamps away from zero (zero means "not stamped")
    q = np.concatenate(q_list)
    qd = np.concatenate(qd_list)
    if noise_rad > 0:
        rng = rng or np.random.default_rng(0)
        q = q + rng.normal(0.0, noise_rad, q.shape)
        qd = qd + rng.normal(0.0, noise_rad * rate_hz * 0.1, qd.shape)
    return Recording(t, q, qd, np.array(stops) + 1.0, q_stops)


def image_times(rec: Recording, rate_hz: float = 10.0) -> np.ndarray:
    return np.arange(rec.t_s[0] + 0.03, rec.t_s[-1], 1.0 / rate_hz)


def stop_index(rec: Recording, t_s: float) -> int:
    """The stop a stamp falls in, or -1 during motion."""
    inside = (rec.stops[:, 0] <= t_s) & (t_s <= rec.stops[:, 1])
    return int(np.argmax(inside)) if inside.any() else -1


def _stamp(types, t_s: float, ros1: bool, frame_id: str = "camera"):
    Time = types["builtin_interfaces/msg/Time"]
    Header = types["std_msgs/msg/Header"]
    sec = int(np.floor(t_s))
    stamp = Time(sec=sec, nanosec=int(round((t_s - sec) * 1e9)))
    return Header(seq=0, stamp=stamp, frame_id=frame_id) if ros1 else \
        Header(stamp=stamp, frame_id=frame_id)


def _image_msg(types, header, img: np.ndarray, encoding: str):
    if encoding == "png" or encoding.startswith("jpeg"):  # jpeg, or jpegQ at quality Q
        quality = int(encoding[4:] or 95)
        ok, buf = cv2.imencode(".png" if encoding == "png" else ".jpg", img,
                               [] if encoding == "png" else [cv2.IMWRITE_JPEG_QUALITY, quality])
        assert ok
        return types["sensor_msgs/msg/CompressedImage"](header=header, format=encoding[:4],
                                                         data=buf.ravel())
    if encoding == "rgb8":
        img = cv2.cvtColor(img, cv2.COLOR_BGR2RGB)
    h, w = img.shape[:2]
    if encoding == "mono16":  # a 12-bit sensor's samples, little-endian
        img = (img.astype("<u2") * 16).view(np.uint8)
    row = img.reshape(h, -1)
    step = row.shape[1] + 4  # a padded row, as some drivers write
    rows = np.zeros((h, step), np.uint8)
    rows[:, :row.shape[1]] = row
    return types["sensor_msgs/msg/Image"](header=header, height=h, width=w, encoding=encoding,
                                          is_bigendian=0, step=step, data=rows.ravel())


def write_bag(path: Path, kind: str, rec: Recording, *, still_image: Callable[[int], np.ndarray],
              moving_image: np.ndarray | Callable[[float], np.ndarray], K: np.ndarray,
              dist: np.ndarray | None = None,
              encoding: str = "mono8", camera_size: tuple[int, int] | None = None,
              joint_names: tuple[str, ...] = WAM_JOINTS, velocities: bool = True,
              topics: dict | None = None, omit: tuple[str, ...] = (),
              image_rate_hz: float = 10.0, camera_info: dict | None = None,
              image_clock_offset_s: float = 0.0,
              image_frames: tuple[str, ...] = ("camera",), split_joints: bool = False) -> Path:
    """Write a bag of ``kind`` db3 | mcap | ros1 at ``path`` (a folder, or a .bag file).

    Joint states name the joints in a shuffled order and interleave messages of another joint
    group (a hand) on the same topic. ``omit`` drops topics (keys of `TOPICS`).
    ``camera_info`` overrides its fields: ``distortion_model``, ``binning_x``, ``binning_y``,
    ``roi`` (x_offset, y_offset, width, height), ``P`` (3, 4), ``R`` (3, 3), and ``K_from``
    (t_s, K): another K from that time on. ``moving_image`` may be a function of the time (a
    view that changes while the arm moves). ``image_clock_offset_s`` is added to the images'
    stamps: a camera clock that far ahead of the joints'. ``image_frames``: the images'
    ``header.frame_id``, in turn (two: two cameras publishing on one topic). ``split_joints``:
    the arm's joints in two messages a sample (the first four, the other three).
    """
    from rosbags.typesys import Stores, get_typestore

    topics = {**TOPICS, **(topics or {})}
    ros1 = kind == "ros1"
    store = get_typestore(Stores.ROS1_NOETIC if ros1 else Stores.ROS2_HUMBLE)
    T = store.types
    if ros1:
        from rosbags.rosbag1 import Writer

        writer = Writer(path)
    else:
        from rosbags.rosbag2 import StoragePlugin, Writer

        plugin = StoragePlugin.MCAP if kind == "mcap" else StoragePlugin.SQLITE3
        writer = Writer(path, version=9, storage_plugin=plugin)
    serialize = store.serialize_ros1 if ros1 else store.serialize_cdr
    img_type = "sensor_msgs/msg/CompressedImage" if encoding == "png" or \
        encoding.startswith("jpeg") else \
        "sensor_msgs/msg/Image"
    moving = moving_image if callable(moving_image) else (lambda t: moving_image)
    h0, w0 = moving(0.0).shape[:2]
    width, height = camera_size or (w0, h0)
    shuffle = np.array([2, 0, 6, 1, 5, 3, 4])
    events = []  # (t, key, message)
    if "joints" not in omit:
        parts = (shuffle[:4], shuffle[4:]) if split_joints else (shuffle,)
        for t, q, qd in zip(rec.t_s, rec.q_rad, rec.qd_rad_s):
            for part in parts:
                events.append((t, "joints", T["sensor_msgs/msg/JointState"](
                    header=_stamp(T, t, ros1), name=[joint_names[i] for i in part],
                    position=q[part], velocity=qd[part] if velocities else np.zeros(0),
                    effort=np.zeros(0))))
        for t in rec.t_s[::10]:
            events.append((t + 1e-4, "joints", T["sensor_msgs/msg/JointState"](
                header=_stamp(T, t, ros1), name=["bhand_spread", "bhand_f1"],
                position=np.zeros(2), velocity=np.zeros(2), effort=np.zeros(0))))
    if "image" not in omit:
        for i, t in enumerate(image_times(rec, image_rate_hz)):
            k = stop_index(rec, t)
            img = still_image(k) if k >= 0 else moving(t)
            stamp = _stamp(T, t + image_clock_offset_s, ros1, image_frames[i % len(image_frames)])
            events.append((t, "image", _image_msg(T, stamp, img, encoding)))
    if "camera_info" not in omit:
        CameraInfo, ROI = T["sensor_msgs/msg/CameraInfo"], T["sensor_msgs/msg/RegionOfInterest"]
        over = dict(camera_info or {})
        x0, y0, rw, rh = over.pop("roi", (0, 0, 0, 0))
        t_change, K_after = over.pop("K_from", (np.inf, K))  # a camera that changes at t_change
        for t in np.arange(rec.t_s[0], rec.t_s[-1], 1.0):
            cal = {"D": np.zeros(5) if dist is None else np.asarray(dist, float),
                   "K": (K if t < t_change else K_after).ravel(),
                   "R": np.ravel(over.get("R", np.eye(3))),
                   "P": np.ravel(over.get("P", np.hstack([K, np.zeros((3, 1))])))}
            if not ros1:
                cal = {k.lower(): v for k, v in cal.items()}
            events.append((t, "camera_info", CameraInfo(
                header=_stamp(T, t, ros1), height=height, width=width,
                distortion_model=over.get("distortion_model", "plumb_bob"),
                binning_x=over.get("binning_x", 0), binning_y=over.get("binning_y", 0),
                roi=ROI(x_offset=x0, y_offset=y0, height=rh, width=rw, do_rectify=False),
                **cal)))
    events.sort(key=lambda e: e[0])
    msgtype = {"joints": "sensor_msgs/msg/JointState", "image": img_type,
               "camera_info": "sensor_msgs/msg/CameraInfo"}
    with writer:
        conns = {key: writer.add_connection(topics[key], msgtype[key], typestore=store)
                 for key in TOPICS if key not in omit}
        for t, key, msg in events:
            writer.write(conns[key], int(round(t * 1e9)), serialize(msg, msgtype[key]))
    return path
