"""Seeded per-view streams (nested calibration views, one validation set) and the streamed
render -> write -> measure of `sim.stream` against rendering and measuring in one process."""

from __future__ import annotations

import numpy as np
import pytest

from rmc.dataset import read_dataset
from rmc.measure import load_image, measure_dataset
from sim import config
from sim.noise import NoiseSpec
from sim.simulate import contact_sheet, image_streams, sheet_layout, simulate_dataset
from sim.stream import SceneSource, ViewJob, stream_views
from sim.writer import write_simulated_dataset


@pytest.fixture(scope="module")
def args(robot, placement, camera, board, plate):
    errors = config.error_model(config.load_group("errors", "random"))
    noise = config.noise_spec(config.load_group("noise", "default"))
    return dict(robot=robot, placement=placement, camera=camera, board=board, plate=plate,
                noise=noise, errors=errors)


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
