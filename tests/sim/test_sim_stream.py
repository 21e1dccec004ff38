"""Seeded per-view streams (nested calibration views, one validation set) and the streamed
render -> write -> detect of `sim.stream` against rendering and measuring in one process, and
against measuring the written folder."""

from __future__ import annotations

import numpy as np

from rmc.dataset import read_dataset
from rmc.dh import forward_kinematics
from rmc.measure import load_image, measure_dataset, measure_views
from sim import config
from sim.noise import NoiseSpec
from sim.simulate import contact_sheet, image_streams, sheet_layout, simulate_dataset
from sim.stream import DetectSource, SceneSource, ViewJob, render_dataset, stream_views
from sim.writer import write_simulated_dataset


def test_calibration_views_are_nested_and_validation_views_fixed(args):
    small = simulate_dataset(**args, seed=3, n_poses=15 + 6, n_validation=6, render=False)
    large = simulate_dataset(**args, seed=3, n_poses=40 + 6, n_validation=6, render=False)
    # the first 15 calibration views of 40 are the 15 of count 15, joint noise included
    assert np.array_equal(small.q_commanded_rad[:15], large.q_commanded_rad[:15])
    assert np.array_equal(small.q_actual_rad[:15], large.q_actual_rad[:15])
    # the held-out views do not depend on the number of calibration views
    assert np.array_equal(small.q_commanded_rad[15:], large.q_commanded_rad[40:])
    assert np.array_equal(small.q_actual_rad[15:], large.q_actual_rad[40:])
    assert np.array_equal(small.true_dh.values, large.true_dh.values)
    # and they are other poses than the calibration ones
    assert not np.isin(small.q_commanded_rad[15:], large.q_commanded_rad[:40]).any()
    other = simulate_dataset(**args, seed=4, n_poses=15 + 6, n_validation=6, render=False)
    assert not np.allclose(other.q_commanded_rad, small.q_commanded_rad)
    # the image streams of the shared views are the same too
    a = [r.normal(size=3) for _, r in image_streams(3, 21, args["noise"], 6)]
    b = [r.normal(size=3) for _, r in image_streams(3, 46, args["noise"], 6)]
    assert np.array_equal(a[:15], b[:15]) and np.array_equal(a[15:], b[40:])


def test_streamed_views_equal_one_process_views(args, robot, placement, tmp_path):
    small = config.camera_intrinsics({**config.load_group("camera", "default"),
                                      "width": 640, "height": 480})
    a = {**args, "camera": small, "noise": NoiseSpec(1e-4, 1.0, 0.0, 0.05)}
    sim = simulate_dataset(**a, seed=5, n_poses=8, n_validation=2)  # rendered here
    write_simulated_dataset(tmp_path / "one", sim, robot=robot, placement=placement)
    blind = simulate_dataset(**a, seed=5, n_poses=8, n_validation=2, render=False)
    root = tmp_path / "streamed"
    write_simulated_dataset(root, blind, robot=robot, placement=placement, preview=False,
                            streamed=True)
    ds = read_dataset(root)
    jobs = [ViewJob(k, blind.q_actual_rad[k], light, rng, ds.poses.image[k])
            for k, (light, rng) in enumerate(image_streams(5, 8, a["noise"], 2))]
    out = stream_views(root, SceneSource(blind.true_dh, robot, small, args["board"],
                                         args["plate"]), a["noise"], jobs, 8, workers=2)
    for k, name in enumerate(ds.poses.image):
        assert np.array_equal(load_image(root / name), sim.images[k]), name
    assert np.array_equal(out.preview, contact_sheet(sim.images))
    # the streamed folder measures as the one made in one process
    ref = measure_dataset(read_dataset(tmp_path / "one"), workers=1, progress=False)
    got = measure_dataset(read_dataset(root), workers=1, progress=False)
    m = ref.dataset.measurements
    assert len(m) + len(ref.rejections) == 8 and len(m) >= 6
    assert np.array_equal(got.dataset.measurements.pose_id, m.pose_id)
    assert np.array_equal(got.dataset.measurements.T_cam_board, m.T_cam_board)
    assert np.array_equal(got.dataset.measurements.reproj_rms_px, m.reproj_rms_px)
    assert got.rejections == ref.rejections


def test_large_contact_sheets_stay_small():
    assert sheet_layout(60) == (4, 320)
    for n in (65, 200, 1020):
        cols, w = sheet_layout(n)
        rows = -(-n // cols)
        area = rows * cols * w * w
        assert area <= 1.3 * 64 * 320**2 and cols * w <= 4 * 320


def _same_measurement(a, b) -> None:
    """Two `MeasuredDataset`s equal bit for bit: poses, RMS, covariances, corners, rejections,
    phase."""
    ma, mb = a.dataset.measurements, b.dataset.measurements
    for name in ("pose_id", "T_cam_board", "reproj_rms_px", "covariance"):
        assert np.array_equal(getattr(ma, name), getattr(mb, name)), name
    for name in ("pose_id", "corner_id", "uv_px"):
        assert np.array_equal(getattr(ma.corners, name), getattr(mb.corners, name)), name
    assert a.rejections == b.rejections and a.phase == b.phase


def test_streamed_detections_measure_as_the_written_folder(args, robot, placement, tmp_path):
    small = config.camera_intrinsics({**config.load_group("camera", "default"),
                                      "width": 640, "height": 480})
    sim = simulate_dataset(**{**args, "camera": small}, seed=7, n_poses=10, n_validation=3,
                           render=False)
    root = tmp_path / "ds"
    out = render_dataset(root, sim, robot=robot, placement=placement, workers=2,
                         detect_min_corners=12)
    assert len(out.detections) == 10
    from_files = measure_dataset(read_dataset(root), workers=1, progress=False)
    streamed = measure_dataset(read_dataset(root), progress=False,
                               detections=list(out.detections))
    assert len(from_files.dataset.measurements) >= 8
    _same_measurement(streamed, from_files)
    # the folder measured by the measurement's own worker processes agrees too
    _same_measurement(streamed, measure_dataset(read_dataset(root), workers=2,
                                                progress=False))


def test_colour_views_are_detected_as_their_files_hold_them(args, robot, placement,
                                                            tmp_path):
    small = config.camera_intrinsics({**config.load_group("camera", "default"),
                                      "width": 640, "height": 480})
    sim = simulate_dataset(**{**args, "camera": small}, seed=8, n_poses=3, render=False)
    q = np.vstack([sim.q_actual_rad, np.zeros(7)])  # the arm upright: no board in view
    ds_board, T_pred = args["board"], forward_kinematics(sim.nominal_dh, q)
    jobs = [ViewJob(k, q[k], light, rng, f"images/{k:04d}.png", T_pred[k])
            for k, (light, rng) in enumerate(image_streams(8, 4, args["noise"]))]
    out = stream_views(tmp_path, SceneSource(sim.true_dh, robot, small, ds_board,
                                             args["plate"], grayscale=False), args["noise"],
                       jobs, 4, workers=1, detect=DetectSource(ds_board, small))
    files = [tmp_path / j.image for j in jobs]
    assert load_image(files[0]).ndim == 3
    ref = measure_views(files, ds_board, small, T_cam_board_pred=T_pred, workers=1,
                        progress=False)
    got = measure_views(files, ds_board, small, T_cam_board_pred=T_pred, progress=False,
                        detections=out.detections)
    assert len(ref.pose_id) == 3 and [r.pose_id for r in ref.rejections] == [3]
    for name in ("pose_id", "T_cam_board", "reproj_rms_px", "covariance", "corners_px"):
        assert np.array_equal(getattr(got, name), getattr(ref, name), equal_nan=True), name
    assert got.rejections == ref.rejections and got.phase == ref.phase
