"""Rendered views: OpenCV finds the corners where the true board's corners project, in order.

This proves the texture's orientation and scale on the plate (a mirrored texture or a flipped
corner order would be off by hundreds of pixels) and the camera conventions (fovy, principal
point, OpenCV vs MuJoCo axes).
"""

from __future__ import annotations

import cv2
import numpy as np
import pytest

from rmc.camera import project
from rmc.dh import forward_kinematics
from sim import config
from sim.noise import NoiseSpec
from sim.poses import ViewLimits, sample_visible_configurations
from sim.render import BoardRenderer
from sim.scene import build_scene
from sim.truth import true_robot

SB_FLAGS = cv2.CALIB_CB_ACCURACY | cv2.CALIB_CB_NORMALIZE_IMAGE
SUBPIX = (cv2.TERM_CRITERIA_EPS + cv2.TERM_CRITERIA_MAX_ITER, 100, 1e-4)


@pytest.fixture(scope="module")
def true_scene(robot, placement, camera, board, plate):
    errors = config.error_model(config.load_group("errors", "table"))
    truth = true_robot(robot, placement, errors, np.random.default_rng(3))
    return build_scene(truth.true, robot, camera, board, plate)


def _detection_errors(scene, robot, board, q):
    """Per view: RMS px of SB corners and of SB + cornerSubPix(7x7) against projections."""
    rms_sb, rms_refined = [], []
    X = board.object_points()
    with BoardRenderer(scene) as renderer:
        for qi in q:
            image = renderer.render(qi)
            found, corners = cv2.findChessboardCornersSB(image, (board.cols, board.rows),
                                                         flags=SB_FLAGS)
            assert found, "OpenCV found no chessboard in a noise-free view"
            uv = project(scene.camera, forward_kinematics(scene.dh, qi[None])[0], X)
            refined = cv2.cornerSubPix(image, corners.copy(), (7, 7), (-1, -1), SUBPIX)
            # no reordering: detection index r*cols + c is the object point (c, r)
            rms_sb.append(np.sqrt(np.mean(np.sum((corners.reshape(-1, 2) - uv) ** 2, axis=1))))
            rms_refined.append(np.sqrt(np.mean(np.sum((refined.reshape(-1, 2) - uv) ** 2,
                                                      axis=1))))
    return np.array(rms_sb), np.array(rms_refined)


def test_detected_corners_match_projected_true_corners(true_scene, robot, board):
    limits = ViewLimits(max_angle_rad=np.deg2rad(45.0))
    q = sample_visible_configurations(true_scene, robot.joint_limits_rad, robot.link_radius_m,
                                      5, np.random.default_rng(11), limits)
    rms_sb, rms_refined = _detection_errors(true_scene, robot, board, q)
    print(f"SB+ACCURACY RMS px per view {np.round(rms_sb, 3)}, refined "
          f"{np.round(rms_refined, 3)}")
    assert np.sqrt(np.mean(rms_sb ** 2)) <= 0.1
    assert np.all(rms_sb <= 0.15)
    assert np.all(rms_refined <= 0.1)


@pytest.mark.slow
def test_detection_over_the_full_facing_range(true_scene, robot, board):
    # Up to 60 deg the SB detector itself drifts to ~0.2 px (it does so on an ideal,
    # analytically warped image too); cornerSubPix brings every view back under 0.1 px.
    q = sample_visible_configurations(true_scene, robot.joint_limits_rad, robot.link_radius_m,
                                      20, np.random.default_rng(12))
    rms_sb, rms_refined = _detection_errors(true_scene, robot, board, q)
    print(f"SB RMS px {np.round(rms_sb, 3)}, refined {np.round(rms_refined, 3)}")
    assert np.all(rms_sb <= 0.3)
    assert np.all(rms_refined <= 0.1)


def test_noise_free_batch_equals_single_views_and_noise_is_seeded(nominal_scene, robot):
    q = sample_visible_configurations(nominal_scene, robot.joint_limits_rad,
                                      robot.link_radius_m, 2, np.random.default_rng(5))
    noise = NoiseSpec(pixel_sigma=2.0, light_jitter=0.1)
    with BoardRenderer(nominal_scene) as renderer:
        clean = renderer.render_batch(q)
        assert clean[0].dtype == np.uint8 and clean[0].shape == (
            nominal_scene.camera.height, nominal_scene.camera.width)
        assert np.array_equal(clean[1], renderer.render(q[1]))
        noisy = renderer.render_batch(q, noise, np.random.default_rng(1))
        again = renderer.render_batch(q, noise, np.random.default_rng(1))
        with pytest.raises(ValueError, match="rng"):
            renderer.render_batch(q, noise)
    assert all(np.array_equal(a, b) for a, b in zip(noisy, again))
    diff = noisy[0].astype(float) - clean[0]
    assert 1.0 < np.std(diff) < 30.0 and not np.array_equal(noisy[0], clean[0])


def test_rgb_views(nominal_scene, robot):
    with BoardRenderer(nominal_scene, grayscale=False) as renderer:
        image = renderer.render(np.zeros(7))
    assert image.shape == (nominal_scene.camera.height, nominal_scene.camera.width, 3)
    assert image.mean() > 20  # lit, not black (mj_forward placed the camera)


def test_the_measurement_pipeline_is_within_a_tenth_of_a_pixel_up_to_60_deg(true_scene, robot,
                                                                            board):
    """rmc.measure (coarse detection, then cornerSubPix at full resolution), as rmc-calibrate
    runs it, over the whole facing range of the default view limits."""
    from rmc.measure import detect_corners

    q = sample_visible_configurations(true_scene, robot.joint_limits_rad, robot.link_radius_m,
                                      12, np.random.default_rng(13))
    X = board.object_points()
    rms = []
    with BoardRenderer(true_scene) as renderer:
        for qi in q:
            T = forward_kinematics(true_scene.dh, qi[None])[0]
            det = detect_corners(renderer.render(qi), board, camera=true_scene.camera,
                                 T_cam_board_pred=T)
            uv = project(true_scene.camera, T, X)
            rms.append(np.sqrt(np.mean(np.sum((det.corners_px - uv) ** 2, axis=1))))
    print(f"rmc.measure RMS px per view {np.round(rms, 3)}")
    assert np.max(rms) <= 0.1


def test_views_drawn_over_the_once_rendered_sky_are_mujocos_own(true_scene, robot, board,
                                                                 plate, camera):
    """Without MSAA a fixed camera's views are drawn over a sky rendered once
    (`sim.render` module docstring): pixel for pixel what mujoco.Renderer renders, at every
    light level, in colour and in grey."""
    from sim import _mujoco as mj
    from sim.scene import RenderSpec

    scene = build_scene(true_scene.dh, robot, camera, board, plate, RenderSpec(msaa_samples=0))
    q = sample_visible_configurations(scene, robot.joint_limits_rad, robot.link_radius_m, 3,
                                      np.random.default_rng(12))
    data = mj.mujoco.MjData(scene.model)
    plain = mj.mujoco.Renderer(scene.model, height=camera.height, width=camera.width)
    try:
        with BoardRenderer(scene, grayscale=False) as rgb, BoardRenderer(scene) as grey:
            for qi, light in zip(q, (1.0, 0.8, 1.2)):
                data.qpos[scene.qpos_adr] = qi
                mj.mujoco.mj_forward(scene.model, data)
                grey._set_light(light)  # the plain renderer shares the model's lights
                plain.update_scene(data, camera=scene.camera_id)
                ref = plain.render()
                grey._set_light(1.0)
                got = rgb.render(qi, light)
                assert np.array_equal(got, ref)
                assert np.array_equal(grey.render(qi, light),
                                      cv2.cvtColor(ref, cv2.COLOR_RGB2GRAY))
            assert rgb._sky is not None and grey._sky is not None  # the sky was reused
            sky = (rgb._sky[::-1] == ref).all(axis=2)
            assert 0.3 < sky.mean() < 0.99  # most of the view is sky, not all
    finally:
        plain.close()


@pytest.mark.parametrize("kind", ["chessboard", "charuco"])
def test_a_board_printed_at_another_scale_is_measured_at_that_scale(robot, placement, camera,
                                                                     board, plate, kind):
    """A plate that prints the pattern 2 % large (`PlateSpec.print_scale`): the corners
    appear where 1.02 X projects (not X), and PnP with the stated board puts each pose at
    1/1.02 of its distance with its orientation right: the error that no residual shows
    (docs/method.md §5.2)."""
    from dataclasses import replace

    from rmc.geometry import so3_log
    from rmc.measure import detect_charuco, estimate_pose
    from rmc.targets import CharucoSpec

    s = 1.02
    stated = board if kind == "chessboard" else CharucoSpec((12, 9), 0.03, 0.022)
    printed_plate = replace(plate, print_scale=s)
    errors = config.error_model(config.load_group("errors", "random"))
    truth = true_robot(robot, placement, errors, np.random.default_rng(4))
    scene = build_scene(truth.true, robot, camera, stated, printed_plate)
    assert scene.board.square_m == pytest.approx(s * stated.square_m)
    q = sample_visible_configurations(scene, robot.joint_limits_rad, robot.link_radius_m, 4,
                                      np.random.default_rng(21),
                                      ViewLimits(max_angle_rad=np.deg2rad(45.0)))
    with BoardRenderer(scene) as renderer:
        for qi in q:
            T = forward_kinematics(truth.true, qi[None])[0]
            gray = renderer.render(qi)
            if kind == "chessboard":
                from rmc.measure import detect_corners

                det = detect_corners(gray, stated, camera=camera, T_cam_board_pred=T)
                ids = np.arange(stated.n_corners)
            else:
                det = detect_charuco(gray, stated, camera=camera)
                ids = np.flatnonzero(np.isfinite(det.corners_px[:, 0]))
            uv = det.corners_px[ids]
            X = stated.object_points()[ids]
            at_printed = np.linalg.norm(uv - project(camera, T, s * X), axis=1)
            at_stated = np.linalg.norm(uv - project(camera, T, X), axis=1)
            assert np.median(at_printed) < 0.1 and np.median(at_stated) > 1.0
            T_meas, _ = estimate_pose(det.corners_px, stated, camera)
            # the whole vector, not only its length: t / s to 2e-4 of the distance
            dist = np.linalg.norm(T[:3, 3])
            assert np.linalg.norm(T_meas[:3, 3] - T[:3, 3] / s) < 2e-4 * dist
            assert np.linalg.norm(so3_log(T_meas[:3, :3].T @ T[:3, :3])) < 2e-4
