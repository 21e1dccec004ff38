"""A small simulated dataset end to end: shapes, truth, seeds."""

from __future__ import annotations

import numpy as np

from rmc.dh import forward_kinematics
from sim.noise import NoiseSpec
from sim.simulate import contact_sheet, simulate_dataset


def test_dataset_holds_what_the_writer_needs(args, camera, board):
    ds = simulate_dataset(**args, seed=1, n_poses=3)
    assert ds.n_poses == 3
    assert ds.q_commanded_rad.shape == ds.q_actual_rad.shape == (3, 7)
    assert ds.T_cam_board.shape == (3, 4, 4)
    assert ds.injected_errors.shape == (36,)
    assert np.allclose(ds.true_dh - ds.nominal_dh, ds.injected_errors, atol=1e-15)
    assert np.abs(ds.T_cam_board - forward_kinematics(ds.true_dh, ds.q_actual_rad)).max() == 0
    dq = ds.q_actual_rad - ds.q_commanded_rad
    assert np.all(dq != 0) and np.all(np.abs(dq) < 10 * args["noise"].joint_sigma_rad)
    assert len(ds.images) == 3 and ds.images[0].shape == (camera.height, camera.width)
    assert ds.camera is camera and ds.board is board
    sheet = contact_sheet(ds.images, columns=2, thumb_width_px=160)
    assert sheet.dtype == np.uint8 and sheet.shape == (2 * (120 + 4) + 4, 2 * (160 + 4) + 4)


def test_seed_streams_are_independent(args):
    a = simulate_dataset(**args, seed=2, n_poses=4, render=False)
    b = simulate_dataset(**{**args, "noise": NoiseSpec.none()}, seed=2, n_poses=2,
                         render=False)
    c = simulate_dataset(**args, seed=3, n_poses=2, render=False)
    assert a.images is None
    assert np.array_equal(a.true_dh.values, b.true_dh.values)      # truth ignores n and noise
    assert np.array_equal(a.q_commanded_rad[:2], b.q_commanded_rad)  # poses ignore the noise
    assert np.array_equal(b.q_actual_rad, b.q_commanded_rad)
    assert not np.array_equal(a.true_dh.values, c.true_dh.values)
