"""A dataset from a ROS bag: joint states, an image topic and its camera_info (`rmc-import`).

Reads a ROS 1 ``.bag`` or a ROS 2 bag folder (``.db3`` or ``.mcap``) with the pure-Python
``rosbags`` library (``rosbags.highlevel.AnyReader``; no ROS install).

Each still period (`rmc.still`) gives one pose: the joint angles averaged over it and the
image whose stamp is nearest its middle; a period without an image inside it is skipped with
that reason.

Times are the messages' header stamps, or the bag's receive time where a stamp is zero; the
images' clock is checked against the joints' (`rmc.sync`). Images are decoded by
`rmc.ros_images` (8- and 16-bit encodings, Bayer mosaics, compressed images) and written as
PNG. The camera is the first ``camera_info``'s, for the images as they are
(`rmc.camera_info`: its region and binning; ``K`` and ``D`` for raw images, ``P`` for
rectified ones; a fisheye lens kept as its `equidistant` model).
"""

from __future__ import annotations

import shutil
from collections.abc import Container, Iterator, Sequence
from dataclasses import asdict, dataclass, field
from pathlib import Path

import numpy as np

from .camera import CameraIntrinsics
from .camera_info import ImageCamera, camera_from_info, camera_info_fields, rectified_topic
from .dataset import Poses, atomic_write_bytes, write_dataset
from .dh import N_JOINTS, DHTable
from .exceptions import BagError
from .ros_images import (
    COMPRESSED_MSG,
    IMAGE_MSG,
    JPEG_QUALITY_WARN,
    decode_image,
    encode_png,
    jpeg_quality,
)
from .still import JointTrack, StillOptions, StillPeriod, find_still_periods
from .sync import (
    OffsetEstimate,
    estimate_offset,
    frame_change,
    reduced_grey,
    reduced_grey_compressed,
)
from .targets import Target

_JOINT_STATE = "sensor_msgs/msg/JointState"
_CAMERA_INFO = "sensor_msgs/msg/CameraInfo"


# ----------------------------------------------------------------------------- settings
@dataclass(frozen=True)
class BagTopics:
    """The topics to read."""

    joints: str = "/joint_states"
    image: str = "/camera/image_raw"
    camera_info: str = "/camera/camera_info"


# ----------------------------------------------------------------------------- data
@dataclass(frozen=True)
class ImportResult:
    """What `import_bag` wrote.

    Attributes
    ----------
    root : Path
        The dataset folder.
    poses : Poses
        One pose per used still period, in time order.
    camera : CameraIntrinsics
    periods : tuple of StillPeriod
        The periods used, one per pose.
    image_t_s : array, shape (n_poses,)
        Stamp of each pose's image, s.
    skipped : tuple of (StillPeriod, str)
        Periods not used, with the reason.
    method : str
        The still criterion used (velocity or position).
    camera_how : str
        How the camera was taken from camera_info (`rmc.camera_info.ImageCamera.how`).
    warnings : tuple of str
        What the user should know about the images (JPEG below `JPEG_QUALITY_WARN`, an
        offset that could not be estimated).
    time_offset_s : float
        The offset used, ``t_joints = t_image + time_offset_s``, s; `image_t_s` is on the
        joints' clock.
    time_offset : OffsetEstimate or None
        What the images say of it (`rmc.sync`).
    """

    root: Path
    poses: Poses
    camera: CameraIntrinsics
    periods: tuple[StillPeriod, ...]
    image_t_s: np.ndarray
    skipped: tuple[tuple[StillPeriod, str], ...] = field(default_factory=tuple)
    method: str = "velocity"
    camera_how: str = ""
    warnings: tuple[str, ...] = ()
    time_offset_s: float = 0.0
    time_offset: OffsetEstimate | None = None


# ----------------------------------------------------------------------------- bag reading
def _bag_paths(path: Path) -> list[Path]:
    """What AnyReader opens: a .bag file, or a ROS 2 bag folder (also given by its .db3/.mcap)."""
    if not path.exists():
        raise BagError(f"{path}: bag not found")
    if path.is_file() and path.suffix in (".db3", ".mcap") and \
            (path.parent / "metadata.yaml").is_file():
        return [path.parent]
    if path.is_file() and path.suffix != ".bag":
        raise BagError(f"{path}: expected a ROS 1 .bag file or a ROS 2 bag folder "
                       "(with metadata.yaml and a .db3 or .mcap file)")
    if path.is_dir() and not (path / "metadata.yaml").is_file():
        inside = sorted(q.name for q in path.iterdir())
        ros1 = [n for n in inside if n.endswith(".bag")]
        ros2 = [n for n in inside if n.endswith((".db3", ".mcap"))]
        if ros1:
            what = f"it holds {', '.join(ros1[:3])}: give bag=<that file>"
        elif ros2:
            what = (f"it holds {ros2[0]} without it: a recording cut short; `ros2 bag reindex` "
                    "writes it")
        else:
            what = "it is empty" if not inside else f"none of its {len(inside)} files is a bag"
        raise BagError(f"{path}: not a ROS 2 bag folder, no metadata.yaml ({what})")
    return [path]


def _stamp_s(msg, receive_ns: int) -> float:
    stamp = msg.header.stamp
    ns = int(stamp.sec) * 1_000_000_000 + int(stamp.nanosec)
    return (ns if ns > 0 else receive_ns) * 1e-9


class _Bag:
    """An open bag with the three connections of `BagTopics` checked."""

    def __init__(self, path: Path, topics: BagTopics):
        from rosbags.highlevel import AnyReader
        from rosbags.typesys import Stores, get_typestore

        self.path = path
        try:
            self.reader = AnyReader(_bag_paths(path),
                                    default_typestore=get_typestore(Stores.LATEST))
            self.reader.open()
        except BagError:
            raise
        except Exception as exc:  # rosbags' reader errors: a corrupt or foreign file
            raise BagError(f"{path}: cannot read the bag ({exc})") from None
        have = {c.topic: c.msgtype for c in self.reader.connections}
        self.conn = {}
        for key, topic, types in (("joints", topics.joints, (_JOINT_STATE,)),
                                  ("image", topics.image, (IMAGE_MSG, COMPRESSED_MSG)),
                                  ("camera_info", topics.camera_info, (_CAMERA_INFO,))):
            if topic not in have:
                raise BagError(f"{path}: topic {topic} (topics.{key}) is not in the bag "
                               f"(it has {', '.join(sorted(have)) or 'no topics'})")
            if have[topic] not in types:
                raise BagError(f"{path}: topic {topic} (topics.{key}) is {have[topic]}, "
                               f"expected {' or '.join(types)}")
            self.conn[key] = [c for c in self.reader.connections if c.topic == topic]

    def close(self) -> None:
        self.reader.close()

    def messages(self, key: str, only: Container[int] | None = None
                 ) -> Iterator[tuple[int, object]]:
        """(receive time ns, message) of one of the checked topics, in bag order.

        With ``only``, messages whose index is not in it are yielded as None, undecoded.
        """
        for k, (conn, t_ns, raw) in enumerate(self.reader.messages(connections=self.conn[key])):
            keep = only is None or k in only
            yield t_ns, self.reader.deserialize(raw, conn.msgtype) if keep else None


def read_joint_track(bag: _Bag, joint_names: Sequence[str]) -> JointTrack:
    """The joint states of ``joint_names`` (in that order), sorted by stamp."""
    if len(joint_names) != N_JOINTS or len(set(joint_names)) != N_JOINTS:
        raise ValueError(f"joints: expected {N_JOINTS} distinct joint names, got "
                         f"{list(joint_names)}")
    t, q, qd, seen = [], [], [], set()
    groups: set[tuple[str, ...]] = set()
    order_of: dict[tuple[str, ...], np.ndarray | None] = {}
    all_velocity = True
    for t_ns, msg in bag.messages("joints"):
        names = tuple(msg.name)
        if names not in order_of:
            seen.update(names)
            groups.add(names)
            idx = {n: k for k, n in enumerate(names)}
            order_of[names] = (np.array([idx[n] for n in joint_names])
                               if all(n in idx for n in joint_names) else None)
        order = order_of[names]
        if order is None:  # another joint group on the same topic (a gripper, say)
            continue
        t.append(_stamp_s(msg, t_ns))
        q.append(np.asarray(msg.position, dtype=float)[order])
        v = np.asarray(msg.velocity, dtype=float)
        if v.size == len(names) and np.all(np.isfinite(v[order])):
            qd.append(v[order])
        else:  # none, too few, or NaN (a driver that does not measure them)
            all_velocity = False
    if not t:
        topic = bag.conn['joints'][0].topic
        if set(joint_names) <= seen:   # every joint is there, but in separate messages
            parts = [sorted(set(g) & set(joint_names)) for g in groups if set(g) & set(joint_names)]
            raise BagError(f"{bag.path}: the joints of 'joints' come in separate messages on "
                           f"{topic} ({'; '.join(', '.join(p) for p in parts)}); rmc reads "
                           "messages that name all seven: merge them (e.g. a joint_state "
                           "aggregator) before recording")
        raise BagError(f"{bag.path}: no message on {topic} names every joint of 'joints' "
                       f"({', '.join(joint_names)}); the bag names "
                       f"{', '.join(sorted(seen)) or 'none'}")
    order = np.argsort(np.array(t), kind="stable")
    q_arr = np.array(q)[order]
    if not np.all(np.isfinite(q_arr)):
        raise BagError(f"{bag.path}: a joint position on {bag.conn['joints'][0].topic} is not "
                       "a finite number")
    return JointTrack(np.array(t)[order], q_arr,
                      np.array(qd)[order] if all_velocity and qd else None)


def read_camera(bag: _Bag, rectified: bool) -> ImageCamera:
    """The camera of the images, from the first camera_info message (`rmc.camera_info`).

    Every later message must describe the same camera: one whose calibration, size, region or
    binning changes (a camera recalibrated or reconfigured while recording) is refused with
    the time and the field, since the images before and after it need different cameras.
    """
    topic = bag.conn["camera_info"][0].topic
    first, cam = None, None
    for t_ns, msg in bag.messages("camera_info"):
        fields = camera_info_fields(msg)
        if first is None:
            try:
                cam = camera_from_info(msg, rectified=rectified)
            except ValueError as exc:
                raise BagError(f"{bag.path}: {topic}: {exc}") from None
            first = fields
            continue
        changed = [k for k in first if not np.array_equal(first[k], fields[k])]
        if changed:
            raise BagError(f"{bag.path}: {topic}: the camera changes at "
                           f"{_stamp_s(msg, t_ns):.3f} s ({', '.join(changed)} differ from the "
                           "first camera_info): rmc-import takes one camera per bag; split the "
                           "recording there (ros2 bag convert, rosbag filter)")
    if cam is None:
        raise BagError(f"{bag.path}: topic {topic} (topics.camera_info) has no message")
    return cam


def image_stream(bag: _Bag, bits: int | None = None) -> tuple[np.ndarray, np.ndarray]:
    """Stamp of every image message and its change against the previous one, in bag order.

    Returns
    -------
    t_s : array, shape (n_images,)
        Stamps, s (the image clock).
    change : array, shape (n_images,)
        `rmc.sync.frame_change` against the previous image, grey levels (NaN for the first
        and for an image that does not decode: only the images an import uses must). 16-bit
        frames are all scaled by the depth of the first (or ``bits``).

    Raises
    ------
    BagError
        No image, or images of more than one ``header.frame_id`` (two cameras on the topic).
    """

    compressed = bag.conn["image"][0].msgtype == COMPRESSED_MSG
    t, change, previous, frames = [], [], None, {}
    for t_ns, msg in bag.messages("image"):
        t.append(_stamp_s(msg, t_ns))
        frames.setdefault(str(msg.header.frame_id), t[-1])
        try:
            if compressed:  # decoded at the reduced size by the codec: fast
                current = reduced_grey_compressed(msg.data)
            else:
                img, depth = decode_image(msg, IMAGE_MSG, bits)
                current = reduced_grey(img)
                if bits is None and depth != 8:
                    bits = depth  # one scale for every frame: a per-frame one would flicker
        except ValueError:
            current = None
        change.append(frame_change(previous, current) if current is not None else np.nan)
        previous = current
    topic = bag.conn["image"][0].topic
    if not t:
        raise BagError(f"{bag.path}: topic {topic} (topics.image) has no message")
    if len(frames) > 1:  # two cameras on one topic: their frames would be taken as one's
        first = sorted(frames.items(), key=lambda kv: kv[1])
        raise BagError(f"{bag.path}: topic {topic} (topics.image) carries images of "
                       f"{len(frames)} camera frames ({', '.join(repr(f) for f, _ in first[:3])}"
                       f"; the second from {first[1][1]:.3f} s): record one camera per topic")
    return np.array(t), np.array(change)


def _clock_check(bag_path: Path, est: OffsetEstimate, offset_s: float, t_chosen: np.ndarray,
                 used: Sequence[StillPeriod]) -> None:
    """Refuse an image clock that the images show to be off by more than the still periods
    forgive (`rmc.sync`): the chosen images, moved by the rest of the estimated offset, must
    still lie in their periods."""
    if not est.trusted:
        return
    moved = t_chosen + (est.offset_s - offset_s)
    out = sum(not (p.start_s <= t <= p.end_s) for p, t in zip(used, moved))
    if out:
        raise BagError(f"{bag_path}: the images' clock looks {est.offset_s - offset_s:+.3f} s "
                       f"off the joint states' (when the images change correlates with when "
                       f"the joints move at {est.correlation:.2f}, at the offset given "
                       f"{est.correlation_at(offset_s):.2f}): {out} of {len(used)} chosen images "
                       f"would be taken outside their still period; give "
                       f"time_offset_s={est.offset_s:.3f}, or auto")


def _check_limits(bag_path: Path, periods: Sequence, joint_limits_rad: np.ndarray,
                  joint_names: Sequence[str], tol_rad: float = 1e-6) -> None:
    """Refuse a still period whose mean joint angles lie outside the robot's joint limits
    (another robot's config, or ``joints`` not in the robot's order), naming its time."""
    lim = np.asarray(joint_limits_rad, dtype=float)
    q = np.array([p.q_rad for p in periods])
    bad = (q < lim[:, 0] - tol_rad) | (q > lim[:, 1] + tol_rad)
    if bad.any():
        i, j = (int(k) for k in np.argwhere(bad)[0])
        p, n_out = periods[i], int(bad.any(axis=1).sum())
        raise BagError(f"{bag_path}: still period {p.start_s:.3f}..{p.end_s:.3f} s: "
                       f"{joint_names[j]} (q{j + 1}) = {q[i, j]:.6g} rad is outside the joint "
                       f"limits [{lim[j, 0]:.4g}, {lim[j, 1]:.4g}] rad ({n_out} of "
                       f"{len(periods)} periods outside; are joints=[...] in the robot's order "
                       "and robot= this robot?)")


def import_bag(bag_path: Path | str, out: Path | str, *, joint_names: Sequence[str],
               nominal_dh: DHTable, joint_limits_rad: np.ndarray, board: Target | None,
               topics: BagTopics | None = None, still: StillOptions | None = None,
               image_rectified: bool | None = None, image_bits: int | None = None,
               time_offset_s: float | None = 0.0, max_time_offset_s: float = 2.0,
               extra: dict | None = None) -> ImportResult:
    """Read a bag and write a dataset folder with one pose per still period.

    Parameters
    ----------
    bag_path : path
        A ROS 1 ``.bag`` file or a ROS 2 bag folder.
    out : path
        The dataset folder to write; it must not exist or be empty.
    joint_names : sequence of str, length 7
        The joint-state names of joints 1..7, in the robot's order.
    nominal_dh : DHTable
        The nominal camera-frame model (`rmc.nominal.nominal_model`).
    joint_limits_rad : array, shape (7, 2)
    board : Target or None
    topics : BagTopics, optional
        Default `BagTopics()`.
    still : StillOptions, optional
        Default `StillOptions()`.
    image_rectified : bool, optional
        The images are rectified (the camera is camera_info's P, no distortion); None: when
        the image topic is named so (``image_rect*``, `rmc.camera_info.rectified_topic`).
    image_bits : int, optional
        The bits a 16-bit image's samples hold (one of `IMAGE_BITS`); None: each image's own
        (`to_8bit`).
    time_offset_s : float or None
        ``t_joints = t_image + time_offset_s``, s; None: estimated from when the images change
        (`rmc.sync`). An estimate, made either way, that the given offset would put a chosen
        image outside its still period is refused.
    max_time_offset_s : float
        Largest offset the estimate searches, s.
    extra : dict, optional
        Further keys for dataset.yaml (robot name, camera placement).

    Raises
    ------
    BagError
        A missing or empty topic, no joint named as configured, no still period, an image
        that does not decode or has another size than camera_info. The message names the bag.
    """
    bag_path, root = Path(bag_path), Path(out)
    topics, still = topics or BagTopics(), still or StillOptions()
    if root.exists() and (not root.is_dir() or any(root.iterdir())):
        raise BagError(f"{root}: out exists and is not empty (choose a new folder)")
    bag = _Bag(bag_path, topics)
    try:
        track = read_joint_track(bag, joint_names)
        if image_rectified is None:
            image_rectified = rectified_topic(topics.image)
        cam = read_camera(bag, image_rectified)
        camera = cam.camera
        t_img, change = image_stream(bag, image_bits)
        try:
            found = find_still_periods(track, still)
        except ValueError as exc:  # no velocities for still.method=velocity, or they lie
            raise BagError(f"{bag_path}: topic {topics.joints}: {exc}") from None
        periods, method = found.periods, found.method
        if not periods:
            tol = (f"every joint velocity below {still.velocity_tol_rad_s:g} rad/s"
                   if method == "velocity" else
                   f"every joint within {still.position_tol_rad:g} rad")
            raise BagError(f"{bag_path}: no still period of at least {still.settle_s:g} s with "
                           f"{tol} in {track.t_s.size} joint states over "
                           f"{track.t_s[-1] - track.t_s[0]:.3g} s")
        est = estimate_offset(t_img, change, [(p.start_s, p.end_s) for p in periods],
                              max_time_offset_s)
        auto = time_offset_s is None
        offset_s = (est.offset_s if est.trusted else 0.0) if auto else float(time_offset_s)
        t_img = t_img + offset_s  # the joints' clock from here on
        # the image nearest the middle of each period, if it lies inside the period
        middle_s = np.array([p.middle_s for p in periods])
        nearest = np.argmin(np.abs(t_img[None, :] - middle_s[:, None]), axis=1)
        used, chosen, skipped = [], [], []
        skipped += [(p, f"still for {p.end_s - p.start_s:.2f} s only, shorter than settle_s="
                        f"{still.settle_s:g}") for p in found.short]
        for p, k in zip(periods, nearest):
            if p.start_s <= t_img[k] <= p.end_s:
                used.append(p)
                chosen.append(int(k))
            else:
                skipped.append((p, f"no image during the still period (nearest at "
                                   f"{t_img[k]:.3f} s)"))
        skipped.sort(key=lambda pr: pr[0].start_s)
        if not used:
            raise BagError(f"{bag_path}: none of the {len(periods)} still periods has an image "
                           f"on {topics.image} inside it")
        _clock_check(bag_path, est, offset_s, t_img[chosen], used)
        _check_limits(bag_path, used, joint_limits_rad, joint_names)
        images = tuple(f"images/{i:04d}.png" for i in range(len(used)))
        pose_of = {msg_index: pose for pose, msg_index in enumerate(chosen)}
        tmp = root / ".images.partial"
        depth_of, quality_of = {}, {}
        try:
            for msg_index, (_, msg) in enumerate(bag.messages("image", only=pose_of)):
                if msg is None:
                    continue
                where = f"{bag_path}: {topics.image} at {t_img[msg_index]:.3f} s"
                try:
                    img, depth = decode_image(msg, bag.conn["image"][0].msgtype, image_bits)
                except ValueError as exc:
                    raise BagError(f"{where}: {exc}") from None
                h, w = img.shape[:2]
                if (w, h) != cam.bag_size:
                    whole = cam.bag_size == tuple(cam.info["calibrated_size"])
                    raise BagError(f"{where}: image is {w}x{h}, camera_info says "
                                   f"{cam.bag_size[0]}x{cam.bag_size[1]}"
                                   f"{'' if whole else ' (by its roi and binning)'}")
                depth_of[pose_of[msg_index]] = depth
                if bag.conn["image"][0].msgtype == COMPRESSED_MSG:
                    quality_of[pose_of[msg_index]] = jpeg_quality(bytes(msg.data))
                atomic_write_bytes(tmp / Path(images[pose_of[msg_index]]).name,
                                   encode_png(img))
            tmp.rename(root / "images")
        except BaseException:
            shutil.rmtree(tmp, ignore_errors=True)
            raise
    finally:
        bag.close()
    poses = Poses(np.arange(len(used)), np.array([p.q_rad for p in used]), images)
    info = {"source": "rmc-import", "bag": str(bag_path), "topics": asdict(topics),
            "joint_names": list(joint_names), "still_method": method,
            "still_periods": [{"pose_id": i, "start_s": p.start_s, "end_s": p.end_s,
                               "samples": p.n_samples, "image_stamp_s": float(t_img[c])}
                              for i, (p, c) in enumerate(zip(used, chosen))],
            "skipped_still_periods": [{"start_s": p.start_s, "end_s": p.end_s, "reason": r}
                                      for p, r in skipped],
            "camera_info": cam.info,
            "time_offset_s": {"used": offset_s, "given": "auto" if auto else offset_s,
                              "estimated": est.offset_s, "correlation": est.correlation,
                              "correlation_at_offset_given": est.correlation_at(offset_s),
                              "trusted": est.trusted}}
    depths = [depth_of[i] for i in range(len(used))]
    if any(d != 8 for d in depths):  # 16-bit samples scaled to 8 bits (`to_8bit`)
        info["image_bits"] = {"given": "auto" if image_bits is None else int(image_bits),
                              "per_pose": depths}
    warnings = []
    if auto and not est.trusted:
        warnings.append("time_offset_s=auto: the images do not tell when the arm moved "
                        f"(correlation {est.correlation:.2f}), so no offset is applied")
    quality = [quality_of.get(i) for i in range(len(used))]
    if any(q is not None for q in quality):
        info["jpeg_quality"] = quality
        low = [q for q in quality if q is not None and q < JPEG_QUALITY_WARN]
        if low:
            warnings.append(f"{len(low)} of {len(used)} images are JPEG below quality "
                            f"{JPEG_QUALITY_WARN} (IJG scale, lowest {min(low)}): their poses' "
                            "stated sigma is optimistic (docs/camera.md); record PNG or raw "
                            "images, or JPEG at 80 or more")
    info.update(extra or {})
    write_dataset(root, nominal_dh=nominal_dh, joint_limits_rad=joint_limits_rad, poses=poses,
                  camera=camera, board=board, extra=info)
    return ImportResult(root, poses, camera, tuple(used), t_img[chosen], tuple(skipped), method,
                        cam.how, tuple(warnings), offset_s, est)


__all__ = ["BagTopics", "ImportResult", "read_joint_track", "read_camera", "image_stream",
           "import_bag"]
