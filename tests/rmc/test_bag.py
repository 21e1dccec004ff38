"""rmc.still and rmc.bag: still periods, image decoding, the import of bags written with
rosbags."""

from __future__ import annotations

import cv2
import numpy as np
import pytest
import yaml

from rmc.bag import BagTopics, import_bag
from rmc.dataset import read_dataset
from rmc.dh import DHTable
from rmc.exceptions import BagError
from rmc.ros_images import decode_image
from rmc.still import JointTrack, StillOptions, _window_range, still_periods
from rmc.targets import BoardSpec

pytest.importorskip("rosbags")
from bagfiles import WAM_JOINTS, stop_and_go, write_bag  # noqa: E402

K = np.array([[20.0, 0, 7.5], [0, 20, 5.5], [0, 0, 1]])
DIST = np.array([0.01, -0.002, 0.0005, 0.0001, 0.0])
LIMITS = np.tile([-2.0, 2.0], (7, 1))


def still_image(k: int) -> np.ndarray:
    """A 16x12 BGR view that says which stop it belongs to."""
    img = np.zeros((12, 16, 3), np.uint8)
    img[..., 0], img[..., 1], img[..., 2] = 40 * (k + 1), 7, 3 * k
    img[k, k] = (1, 2, 3)
    return img


MOVING = np.full((12, 16, 3), 255, np.uint8)


@pytest.fixture(scope="module")
def q_stops() -> np.ndarray:
    return np.random.default_rng(4).uniform(-1.0, 1.0, (4, 7))


def _import(path, out, **kw):
    return import_bag(path, out, joint_names=WAM_JOINTS, nominal_dh=DHTable(np.eye(9, 4)),
                      joint_limits_rad=LIMITS, board=BoardSpec(9, 6, 0.03), **kw)


# ----------------------------------------------------------------------------- still periods
def test_window_range_equals_brute_force():
    rng = np.random.default_rng(0)
    q = rng.normal(size=(300, 3))
    start = rng.integers(0, 250, 200)
    stop = start + rng.integers(0, 50, 200)
    expect = np.array([q[a:b + 1].max(0) - q[a:b + 1].min(0) for a, b in zip(start, stop)])
    np.testing.assert_allclose(_window_range(q, start, stop), expect, rtol=0, atol=0)


@pytest.mark.parametrize("method", ["velocity", "position"])
def test_still_periods_find_every_stop(q_stops, method):
    rec = stop_and_go(q_stops, noise_rad=2e-5, rng=np.random.default_rng(1))
    track = JointTrack(rec.t_s, rec.q_rad, rec.qd_rad_s)
    periods, used = still_periods(track, StillOptions(settle_s=0.5, method=method))
    assert used == method and len(periods) == len(q_stops)
    # velocity: the mean of ~100 samples of 2e-5 rad noise, within 5 sigma of the stop;
    # position: the period also takes the last 2 mrad (position_tol) of the approach
    edge_s, atol = (0.03, 5 * 2e-5 / np.sqrt(90)) if method == "velocity" else (0.06, 1e-4)
    for p, (a, b), q in zip(periods, rec.stops, q_stops):
        assert abs(p.start_s - a) <= edge_s and abs(p.end_s - b) <= edge_s
        np.testing.assert_allclose(p.q_rad, q, atol=atol)


@pytest.mark.parametrize("method", ["velocity", "position"])
def test_short_stops_are_not_still_periods(q_stops, method):
    rec = stop_and_go(q_stops, still_s=0.3)
    track = JointTrack(rec.t_s, rec.q_rad, rec.qd_rad_s)
    assert still_periods(track, StillOptions(settle_s=0.5, method=method))[0] == []
    assert len(still_periods(track, StillOptions(settle_s=0.25, method=method))[0]) == \
        len(q_stops)
    # a recording shorter than settle_s
    assert still_periods(track, StillOptions(settle_s=1e3, method=method))[0] == []


# ----------------------------------------------------------------------------- images
def _msg(**kw):
    return type("Msg", (), kw)()


@pytest.mark.parametrize("encoding", ["mono8", "bgr8", "rgb8"])
def test_raw_images_decode_to_opencv_order(encoding):
    bgr = still_image(2)
    img = {"mono8": bgr[..., 0], "bgr8": bgr, "rgb8": bgr[..., ::-1]}[encoding]
    ch = 1 if img.ndim == 2 else 3
    rows = np.zeros((12, 16 * ch + 3), np.uint8)  # padded rows
    rows[:, :16 * ch] = img.reshape(12, -1)
    msg = _msg(encoding=encoding, height=12, width=16, step=16 * ch + 3, data=rows.ravel())
    expect = bgr[..., 0] if encoding == "mono8" else bgr
    np.testing.assert_array_equal(decode_image(msg, "sensor_msgs/msg/Image")[0], expect)


def _mosaic(bgr: np.ndarray, layout: str) -> np.ndarray:
    """A BGR image sampled as a Bayer sensor of ``layout`` (the top-left 2x2 block's colours,
    e.g. 'rggb') would see it."""
    channel = {"b": 0, "g": 1, "r": 2}
    raw = np.empty(bgr.shape[:2], np.uint8)
    for k, c in enumerate(layout):
        i, j = divmod(k, 2)
        raw[i::2, j::2] = bgr[i::2, j::2, channel[c]]
    return raw


@pytest.mark.parametrize("layout", ["rggb", "bggr", "gbrg", "grbg"])
def test_bayer_mosaics_demosaic_to_their_colours(layout):
    """A raw mosaic of a flat colour (B 10, G 50, R 200: a swapped pair of channels would show)
    with a vertical grey ramp comes back as that colour away from the image border (within 1
    grey level of the ramp's interpolation)."""
    bgr = np.empty((12, 16, 3), np.uint8)
    bgr[...] = (10, 50, 200)
    bgr[..., 1] = 50 + 4 * np.arange(12)[:, None]          # green ramps down the rows
    raw = _mosaic(bgr, layout)
    rows = np.zeros((12, 19), np.uint8)                       # padded rows
    rows[:, :16] = raw
    msg = _msg(encoding=f"bayer_{layout}8", height=12, width=16, step=19, data=rows.ravel())
    got, depth = decode_image(msg, "sensor_msgs/msg/Image")
    assert got.shape == (12, 16, 3) and depth == 8
    assert np.abs(got[2:-2, 2:-2].astype(int) - bgr[2:-2, 2:-2]).max() <= 1


@pytest.mark.parametrize("encoding", ["bgra8", "rgba8"])
def test_four_channel_images_lose_their_alpha(encoding):
    bgr = still_image(1)
    four = np.concatenate([bgr if encoding == "bgra8" else bgr[..., ::-1],
                           np.full((12, 16, 1), 77, np.uint8)], axis=2)
    msg = _msg(encoding=encoding, height=12, width=16, step=64, data=four.ravel())
    np.testing.assert_array_equal(decode_image(msg, "sensor_msgs/msg/Image")[0], bgr)


@pytest.mark.parametrize("encoding,big", [("mono16", 0), ("mono16", 1), ("16UC1", 0),
                                          ("rgb16", 1), ("bayer_rggb16", 0)])
def test_sixteen_bit_images_scale_by_the_depth_their_samples_hold(encoding, big):
    """A 12-bit sensor's image in 16-bit samples (either byte order): each grey level x comes
    back as round(x 255 / 4095) with image_bits=auto (its brightest pixel fits 12 bits and
    not 10) and with image_bits=12; 4095, saturated, stays 255. image_bits=10 is refused."""
    grey = (np.arange(12 * 16).reshape(12, 16) * 21 % 4001).astype(np.uint16)
    grey[0, :2] = 4000, 4095
    if encoding == "rgb16":
        img = np.stack([grey // 2, grey, grey // 3], axis=-1)  # R, G, B
        expect = np.rint(img[..., ::-1].astype(float) * 255 / 4095)
    elif encoding.startswith("bayer"):
        img = grey.copy()
        img[:] = 3000  # a flat grey mosaic demosaics to that grey in every channel
        img[0, 0] = 4000
        expect = None
    else:
        img, expect = grey, np.rint(grey.astype(float) * 255 / 4095)
    data = img.astype(">u2" if big else "<u2").tobytes()
    step = 16 * (img.shape[2] if img.ndim == 3 else 1) * 2
    msg = _msg(encoding=encoding, height=12, width=16, step=step, is_bigendian=big,
               data=np.frombuffer(data, np.uint8))
    for bits in (None, 12):
        got, depth = decode_image(msg, "sensor_msgs/msg/Image", bits)
        assert depth == 12 and got.dtype == np.uint8
        if expect is None:
            assert np.all(got[3:-3, 3:-3] == round(3000 * 255 / 4095))
        else:
            np.testing.assert_array_equal(got, expect)
    if expect is not None and encoding != "rgb16":
        assert got[0, 1] == 255 and got[0, 0] == 249
    with pytest.raises(ValueError, match=r"a pixel of \d+ does not fit image_bits=10 \(at most"):
        decode_image(msg, "sensor_msgs/msg/Image", 10)


def test_a_sixteen_bit_png_scales_like_a_raw_one():
    grey = np.array([[0, 512, 1023], [100, 200, 300]], np.uint16)  # 10 bits
    ok, buf = cv2.imencode(".png", grey)
    got, depth = decode_image(_msg(format="png", data=buf.ravel()),
                              "sensor_msgs/msg/CompressedImage")
    assert depth == 10
    np.testing.assert_array_equal(got, np.rint(grey.astype(float) * 255 / 1023))


def test_unsupported_encoding_and_bad_compressed_data():
    with pytest.raises(ValueError, match="encoding '32FC1' is not supported"):
        decode_image(_msg(encoding="32FC1", height=1, width=1, step=4, data=np.zeros(4, np.uint8)),
                     "sensor_msgs/msg/Image")
    with pytest.raises(ValueError, match="does not decode"):
        decode_image(_msg(format="jpeg", data=np.arange(10, dtype=np.uint8)),
                     "sensor_msgs/msg/CompressedImage")


# ----------------------------------------------------------------------------- bags
@pytest.mark.parametrize("kind,encoding", [("db3", "mono8"), ("mcap", "rgb8"), ("ros1", "bgr8"),
                                           ("db3", "png")])
def test_import_writes_one_pose_per_still_period(tmp_path, q_stops, kind, encoding):
    rec = stop_and_go(q_stops)
    grey = encoding == "mono8"
    path = tmp_path / ("in.bag" if kind == "ros1" else "in")
    write_bag(path, kind, rec, still_image=(lambda k: still_image(k)[..., 0]) if grey
              else still_image, moving_image=MOVING[..., 0] if grey else MOVING, K=K, dist=DIST,
              encoding=encoding)
    res = _import(path, tmp_path / "ds")
    assert res.method == "velocity" and res.skipped == ()
    ds = read_dataset(tmp_path / "ds")
    np.testing.assert_allclose(ds.poses.q_rad, q_stops, atol=1e-12)
    np.testing.assert_array_equal(ds.poses.pose_id, np.arange(4))
    for k, name in enumerate(ds.poses.image):
        img = cv2.imread(str(tmp_path / "ds" / name), cv2.IMREAD_UNCHANGED)
        np.testing.assert_array_equal(img, still_image(k)[..., 0] if grey else still_image(k))
    # each image is the one nearest the middle of its stop (images at 10 Hz, stamps .03 + k/10)
    middle = rec.stops.mean(axis=1)
    assert np.all(np.abs(res.image_t_s - middle) <= 0.05 + 1e-9)
    assert (ds.camera.width, ds.camera.height) == (16, 12)
    np.testing.assert_array_equal(ds.camera.K, K)
    np.testing.assert_array_equal(ds.camera.dist, DIST)
    assert ds.board == BoardSpec(9, 6, 0.03)
    np.testing.assert_array_equal(ds.nominal_dh.values, np.eye(9, 4))
    meta = yaml.safe_load((tmp_path / "ds/dataset.yaml").read_text())
    assert meta["source"] == "rmc-import" and len(meta["still_periods"]) == 4


def test_a_sixteen_bit_bag_imports_at_its_depth(tmp_path, q_stops):
    """mono16 frames of a 12-bit sensor (8-bit levels x 16): written as the 8-bit levels
    round(16 x 255 / 4095) x, within rounding; dataset.yaml lists the depth taken per pose."""
    rec = stop_and_go(q_stops)
    write_bag(tmp_path / "b", "db3", rec, still_image=lambda k: still_image(k)[..., 0] * 0 +
              np.uint8(200 + 10 * k), moving_image=MOVING[..., 0], K=K, encoding="mono16")
    _import(tmp_path / "b", tmp_path / "ds")
    ds = read_dataset(tmp_path / "ds")
    for k, name in enumerate(ds.poses.image):
        img = cv2.imread(str(tmp_path / "ds" / name), cv2.IMREAD_UNCHANGED)
        assert img.dtype == np.uint8 and np.all(img == round((200 + 10 * k) * 16 * 255 / 4095))
    meta = yaml.safe_load((tmp_path / "ds/dataset.yaml").read_text())
    assert meta["image_bits"] == {"given": "auto", "per_pose": [12, 12, 12, 12]}


def test_jpeg_quality_is_read_from_the_quantisation_table():
    """The IJG quality of JPEGs written by another encoder (Pillow's libjpeg, not OpenCV's,
    whose tables the estimate compares with), and None for what is no JPEG."""
    import io

    from PIL import Image

    from rmc.ros_images import jpeg_quality

    img = np.random.default_rng(0).integers(0, 256, (48, 64), dtype=np.uint8)
    for q in (20, 50, 69, 70, 85, 95):
        buf = io.BytesIO()
        Image.fromarray(img).save(buf, format="JPEG", quality=q)
        assert jpeg_quality(buf.getvalue()) == q
    assert jpeg_quality(cv2.imencode(".png", img)[1].tobytes()) is None
    assert jpeg_quality(b"\xff\xd8\xff") is None


def test_low_quality_jpeg_images_are_reported(tmp_path, q_stops):
    rec = stop_and_go(q_stops)
    for q, warned in ((50, True), (90, False)):
        write_bag(tmp_path / f"b{q}", "db3", rec, still_image=still_image, moving_image=MOVING,
                  K=K, encoding=f"jpeg{q}")
        res = _import(tmp_path / f"b{q}", tmp_path / f"ds{q}")
        meta = yaml.safe_load((tmp_path / f"ds{q}/dataset.yaml").read_text())
        assert meta["jpeg_quality"] == [q] * 4
        assert bool(res.warnings) == warned
    assert res.warnings == () and "4 of 4 images are JPEG below quality 70 (IJG scale, " \
        "lowest 50)" in _import(tmp_path / "b50", tmp_path / "again").warnings[0]


def moving_view(t: float) -> np.ndarray:
    """A textured 16x12 view that shifts with the time: the arm moving through the image."""
    texture = np.random.default_rng(7).integers(0, 256, (12, 64, 3), dtype=np.uint8)
    return np.ascontiguousarray(np.roll(texture, int(t * 40), axis=1)[:, :16])


def test_an_image_clock_off_the_joints_is_refused_or_estimated(tmp_path):
    """Image stamps 0.7 s ahead of the joint states (1 s stops: the middle image would be taken
    0.2 s before its stop began): refused with the offset the images show; time_offset_s=auto
    estimates it to a quarter of the image interval and gives every pose its own stop's
    image; the same bag without the offset estimates 0 and imports."""
    q = np.random.default_rng(5).uniform(-1.0, 1.0, (6, 7))
    rec = stop_and_go(q)
    write_bag(tmp_path / "late", "db3", rec, still_image=still_image, moving_image=moving_view,
              K=K, encoding="bgr8", image_clock_offset_s=0.7)
    with pytest.raises(BagError) as exc:
        _import(tmp_path / "late", tmp_path / "ds0")
    text = str(exc.value)
    assert "the images' clock looks -0.7" in text and "give time_offset_s=-0.7" in text
    assert "6 of 6 chosen images would be taken outside their still period" in text
    for given in (None, -0.7):
        res = _import(tmp_path / "late", tmp_path / f"ds{given}", time_offset_s=given)
        assert abs(res.time_offset_s + 0.7) <= 0.025 and res.time_offset.trusted
        assert res.time_offset.correlation > 0.9 > 0.5 > res.time_offset.correlation_at_zero
        ds = read_dataset(tmp_path / f"ds{given}")
        for k, name in enumerate(ds.poses.image):
            np.testing.assert_array_equal(cv2.imread(str(tmp_path / f"ds{given}" / name)),
                                          still_image(k))
    write_bag(tmp_path / "sync", "db3", rec, still_image=still_image, moving_image=moving_view,
              K=K, encoding="bgr8")
    res = _import(tmp_path / "sync", tmp_path / "ds_sync")
    assert abs(res.time_offset.offset_s) <= 0.025 and res.time_offset.trusted
    meta = yaml.safe_load((tmp_path / "ds_sync/dataset.yaml").read_text())
    assert meta["time_offset_s"]["used"] == 0.0 and meta["time_offset_s"]["trusted"]


def test_position_criterion_when_the_bag_has_no_velocities(tmp_path, q_stops):
    rec = stop_and_go(q_stops, noise_rad=1e-5, rng=np.random.default_rng(2))
    write_bag(tmp_path / "b", "mcap", rec, still_image=still_image, moving_image=MOVING, K=K,
              encoding="bgr8", velocities=False)
    # the bag given by its .mcap file inside the bag folder
    (mcap,) = (tmp_path / "b").glob("*.mcap")
    res = _import(mcap, tmp_path / "ds")
    assert res.method == "position" and len(res.poses) == 4
    np.testing.assert_allclose(res.poses.q_rad, q_stops, atol=1e-4)


def test_custom_topics_and_a_stop_without_an_image_is_reported(tmp_path, q_stops):
    rec = stop_and_go(q_stops, still_s=0.6)
    topics = {"joints": "/wam/joint_states", "image": "/cam/image", "camera_info": "/cam/info"}
    # 1 Hz images: a 0.6 s stop have no frame inside them
    write_bag(tmp_path / "b", "db3", rec, still_image=still_image, moving_image=MOVING, K=K,
              encoding="bgr8", topics=topics, image_rate_hz=1.0)
    res = _import(tmp_path / "b", tmp_path / "ds", topics=BagTopics(**topics),
                  still=StillOptions(settle_s=0.5))
    assert len(res.poses) + len(res.skipped) == 4 and res.skipped
    assert all(r.startswith("no image during the still period") for _, r in res.skipped)
    meta = yaml.safe_load((tmp_path / "ds/dataset.yaml").read_text())
    assert len(meta["skipped_still_periods"]) == len(res.skipped)


def test_velocities_that_contradict_the_positions_are_refused_nan_ones_are_not_used(
        tmp_path, q_stops):
    """A driver that publishes zero velocities made the whole recording one still period
    (its pose the mean over all the motion), exit 0; NaN velocities ended in "no still
    period"."""
    from bagfiles import Recording

    rec = stop_and_go(q_stops)
    for name, qd in (("zero", np.zeros_like(rec.qd_rad_s)),
                     ("nan", np.full_like(rec.qd_rad_s, np.nan))):
        write_bag(tmp_path / name, "db3", Recording(rec.t_s, rec.q_rad, qd, rec.stops,
                                                    rec.q_stops),
                  still_image=still_image, moving_image=MOVING, K=K, encoding="bgr8")
    with pytest.raises(BagError) as exc:
        _import(tmp_path / "zero", tmp_path / "ds_zero")
    assert str(exc.value).startswith(f"{tmp_path / 'zero'}: topic /joint_states: joint ")
    assert "rad/s (1 of 1 such periods): the velocities are not the joints' (all zero?), or two " \
           "sources publish these joints; still.method=position uses the positions alone" \
           in str(exc.value)
    res = _import(tmp_path / "nan", tmp_path / "ds_nan")
    assert res.method == "position" and len(res.poses) == 4
    np.testing.assert_allclose(res.poses.q_rad, q_stops, atol=1e-4)


@pytest.mark.parametrize("velocities", [True, False])
def test_a_stop_shorter_than_settle_s_is_listed_not_dropped(tmp_path, q_stops, velocities):
    rec = stop_and_go(q_stops, still_s=[1.0, 1.0, 0.3, 1.0])
    write_bag(tmp_path / "b", "db3", rec, still_image=still_image, moving_image=MOVING, K=K,
              encoding="bgr8", velocities=velocities)
    res = _import(tmp_path / "b", tmp_path / "ds")
    assert res.method == ("velocity" if velocities else "position") and len(res.poses) == 3
    # position: a period also takes the last 2 mrad of the approach (test above)
    np.testing.assert_allclose(res.poses.q_rad, q_stops[[0, 1, 3]],
                               atol=1e-9 if velocities else 1e-4)
    (p, reason), = res.skipped
    assert abs(p.start_s - rec.stops[2, 0]) < 0.06 and 0.28 < p.end_s - p.start_s < 0.42
    assert reason == f"still for {p.end_s - p.start_s:.2f} s only, shorter than settle_s=0.5"
    meta = yaml.safe_load((tmp_path / "ds/dataset.yaml").read_text())
    assert meta["skipped_still_periods"][0]["reason"] == reason


def _bag(tmp_path, q_stops, **kw):
    rec = stop_and_go(q_stops, **{k: kw.pop(k) for k in ("still_s",) if k in kw})
    return write_bag(tmp_path / "b", "db3", rec, still_image=still_image, moving_image=MOVING,
                     K=K, encoding="bgr8", **kw)


BAD = {
    "missing image topic": ({"omit": ("image",)},
                            "topic /camera/image_raw (topics.image) is not in the bag"),
    "missing camera_info": ({"omit": ("camera_info",)},
                            "topic /camera/camera_info (topics.camera_info) is not in the bag"),
    "no still period": ({"still_s": 0.2}, "no still period of at least 0.5 s with every joint "
                                          "velocity below 0.01 rad/s"),
    "image size": ({"camera_size": (20, 12)}, "image is 16x12, camera_info says 20x12"),
    "camera changes": ({"camera_info": {"K_from": (2.5, np.diag([21.0, 20, 1]))}},
                       "/camera/camera_info: the camera changes at 3.000 s (K differ from the "
                       "first camera_info): rmc-import takes one camera per bag"),
    "two cameras": ({"image_frames": ("left_optical", "right_optical")},
                    "topic /camera/image_raw (topics.image) carries images of 2 camera frames "
                    "('left_optical', 'right_optical'; the second from 1.130 s): record one "
                    "camera per topic"),
    "fisheye coefficients": ({"camera_info": {"distortion_model": "equidistant"}},
                             "distortion_model equidistant with 5 coefficients in D"),
    "joint names": ({"joint_names": tuple(f"j{k}" for k in range(1, 8))},
                    "names every joint of 'joints' (wam_j1"),
    "split joint messages": ({"split_joints": True},
                             "the joints of 'joints' come in separate messages on /joint_states "
                             "("),
}


@pytest.mark.parametrize("case", list(BAD))
def test_a_bag_that_cannot_make_a_dataset_says_why_in_one_line(tmp_path, q_stops, case):
    kw, message = BAD[case]
    bag = _bag(tmp_path, q_stops, **kw)
    with pytest.raises(BagError) as exc:
        _import(bag, tmp_path / "ds")
    text = str(exc.value)
    assert text.startswith(str(bag)) and message in text and "\n" not in text
    assert not (tmp_path / "ds").exists() or not any((tmp_path / "ds").iterdir())


def test_out_must_be_new_and_the_bag_must_exist(tmp_path, q_stops):
    bag = _bag(tmp_path, q_stops)
    (tmp_path / "ds").mkdir()
    (tmp_path / "ds/poses.csv").write_text("x")
    with pytest.raises(BagError, match="out exists and is not empty"):
        _import(bag, tmp_path / "ds")
    with pytest.raises(BagError, match="nowhere: bag not found"):
        _import(tmp_path / "nowhere", tmp_path / "ds2")


def test_a_folder_that_is_no_ros2_bag_says_what_it_holds(tmp_path, q_stops):
    """rosbags' own message named the folder as the missing metadata file."""
    empty = tmp_path / "empty"
    empty.mkdir()
    with pytest.raises(BagError) as e:
        _import(empty, tmp_path / "ds")
    assert str(e.value) == f"{empty}: not a ROS 2 bag folder, no metadata.yaml (it is empty)"
    cut = tmp_path / "cut"
    cut.mkdir()
    (cut / "cut_0.db3").write_bytes(b"")
    with pytest.raises(BagError, match=r"it holds cut_0.db3 without it: a recording cut short; "
                                       r"`ros2 bag reindex` writes it\)$"):
        _import(cut, tmp_path / "ds")
    ros1 = tmp_path / "recordings"
    ros1.mkdir()
    (ros1 / "run1.bag").write_bytes(b"")
    with pytest.raises(BagError, match=r"it holds run1.bag: give bag=<that file>\)$"):
        _import(ros1, tmp_path / "ds")
