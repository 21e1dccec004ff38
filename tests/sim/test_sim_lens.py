"""Lens distortion: the resampling inverts OpenCV's model, rendered corners land where
`cv2.projectPoints` (a fisheye: `cv2.fisheye.projectPoints`) puts them, the dataset carries
the coefficients, and an undistorted camera renders as before (no resampling at all)."""

from __future__ import annotations

import cv2
import numpy as np
import pytest
import yaml

from rmc.camera import CameraIntrinsics, project
from rmc.dh import forward_kinematics
from sim import config
from sim.lens import lens_resampler
from sim.poses import ViewLimits, sample_visible_configurations
from sim.render import BoardRenderer
from sim.scene import build_scene, render_camera
from sim.truth import true_robot

DIST = [-0.2, 0.0, 0.0, 0.0, 0.0]
FISH_D = [0.05, -0.01, 0.003, -0.0005]
SUBPIX = (cv2.TERM_CRITERIA_EPS + cv2.TERM_CRITERIA_MAX_ITER, 100, 1e-4)


def _camera(camera_cfg, dist, model="plumb_bob"):
    return config.camera_intrinsics(dict(camera_cfg, dist=list(dist), distortion_model=model))


def _opencv_projection(cam, X, rvec, tvec):
    """OpenCV's own projection of the camera's lens model, (n, 2)."""
    X = np.asarray(X, dtype=np.float64).reshape(-1, 1, 3)
    if cam.equidistant:
        return cv2.fisheye.projectPoints(X, rvec, tvec, cam.K, cam.dist)[0].reshape(-1, 2)
    return cv2.projectPoints(X, rvec, tvec, cam.K, cam.dist)[0].reshape(-1, 2)


@pytest.fixture(scope="module", params=["plumb_bob", "equidistant"])
def lens_camera(camera_cfg, request):
    return (_camera(camera_cfg, DIST) if request.param == "plumb_bob"
            else _camera(camera_cfg, FISH_D, "equidistant"))


def test_camera_dist_comes_from_the_config(camera_cfg, camera):
    cam = _camera(camera_cfg, [-0.2, 0.05, 1e-3, -1e-3, 0.01])
    assert cam.dist.tolist() == [-0.2, 0.05, 1e-3, -1e-3, 0.01]
    assert np.array_equal(cam.K, camera.K)
    assert not camera.distorted and camera.dist.tolist() == [0.0] * 5
    from rmc.exceptions import ConfigError
    with pytest.raises(ConfigError, match=r"camera.dist: expected 5 numbers \(OpenCV's k1, k2, "
                       r"p1, p2, k3\) or 8 \(the rational model.*\), got 2: \[0.1, 0.0\]$"):
        _camera(camera_cfg, [0.1, 0.0])
    with pytest.raises(ConfigError, match="got 4: .*; a fisheye's 4 need "
                                          "camera.distortion_model=equidistant"):
        _camera(camera_cfg, FISH_D)
    rational = _camera(camera_cfg, [-0.1, 0.05, 5e-4, -3e-4, 0.01, 0.05, -0.02, 0.01])
    assert rational.dist.size == 8 and not rational.equidistant
    fish = _camera(camera_cfg, FISH_D, "equidistant")
    assert fish.equidistant and fish.dist.tolist() == FISH_D and fish.distorted
    with pytest.raises(ConfigError, match=r"camera.dist: expected the fisheye's 4 numbers "
                                          r"k1..k4 \(camera.distortion_model=equidistant\), "
                                          r"got 5"):
        _camera(camera_cfg, DIST, "equidistant")
    with pytest.raises(ConfigError, match="camera.distortion_model: expected one of "
                                          "plumb_bob, equidistant, got 'fisheye'"):
        _camera(camera_cfg, FISH_D, "fisheye")


@pytest.mark.parametrize("dist,model", [(DIST, "plumb_bob"),
                                        ([0.1, -0.05, 2e-3, -1e-3, 0.02], "plumb_bob"),
                                        ([-0.1, 0.05, 5e-4, -3e-4, 0.01, 0.05, -0.02, 0.01],
                                         "plumb_bob"),     # OpenCV's rational model
                                        (FISH_D, "equidistant")])
def test_sampling_positions_distort_back_onto_the_output_pixels(camera_cfg, dist, model):
    # Reconstruct from the bilinear taps where each output pixel samples the ideal render,
    # turn that into an ideal ray and distort it with OpenCV's projection: it must come back
    # to the pixel's centre.
    cam = _camera(camera_cfg, dist, model)
    lens = lens_resampler(cam, supersample=2)
    rc = lens.render_camera
    assert rc.K[0, 0] == pytest.approx(2 * cam.K[0, 0], rel=1e-12)
    W_r = rc.width
    px = np.sum(lens.weight * (lens.index % W_r), axis=0, dtype=np.float64)
    py = np.sum(lens.weight * (lens.index // W_r), axis=0, dtype=np.float64)
    rng = np.random.default_rng(0)
    pick = rng.choice(px.size, 2000, replace=False)
    pick = np.concatenate([pick, [0, cam.width - 1, px.size - cam.width, px.size - 1]])
    x = (px[pick] - rc.K[0, 2]) / rc.K[0, 0]
    y = (py[pick] - rc.K[1, 2]) / rc.K[1, 1]
    rays = np.column_stack([x, y, np.ones_like(x)])
    uv = _opencv_projection(cam, rays, np.zeros(3), np.zeros(3))
    u, v = pick % cam.width, pick // cam.width
    err = np.linalg.norm(uv.reshape(-1, 2) - np.column_stack([u, v]), axis=1)
    assert err.max() < 2e-3  # float32 weights on a ~2700 px wide render
    # and rmc.camera.project is OpenCV's model
    assert np.abs(project(cam, np.eye(4), rays) - uv.reshape(-1, 2)).max() < 1e-9
    # barrel distortion needs a wider view than the pinhole's
    if dist[0] < 0:
        assert rc.width > 2 * cam.width and rc.height > 2 * cam.height


def test_the_low_pass_kernel_is_centred():
    for s in (1, 2, 3, 4):
        lens = type("L", (), {"supersample": s})
        from sim.lens import LensResampler
        k = LensResampler.kernel(lens)
        assert len(k) % 2 == 1 and np.allclose(k, k[::-1]) and k.sum() == pytest.approx(1.0)


def test_an_undistorted_camera_is_rendered_directly(nominal_scene, camera):
    assert nominal_scene.render_camera is camera
    with BoardRenderer(nominal_scene) as renderer:
        assert renderer._lens is None


def test_a_folding_lens_is_refused(camera_cfg, robot):
    with pytest.raises(ValueError, match="camera.dist"):
        render_camera(_camera(camera_cfg, [-2.0, 0.0, 0.0, 0.0, 0.0]))


def test_distorted_views_put_corners_where_projectpoints_does(robot, placement, lens_camera,
                                                              board, plate):
    errors = config.error_model(config.load_group("errors", "table"))
    truth = true_robot(robot, placement, errors, np.random.default_rng(3))
    scene = build_scene(truth.true, robot, lens_camera, board, plate)
    q = sample_visible_configurations(scene, robot.joint_limits_rad, robot.link_radius_m, 10,
                                      np.random.default_rng(11),
                                      ViewLimits(max_angle_rad=np.deg2rad(45.0)))
    X = board.object_points()
    pinhole = CameraIntrinsics(lens_camera.width, lens_camera.height, lens_camera.K)
    T_all = forward_kinematics(scene.dh, q)
    moved = np.linalg.norm(project(pinhole, T_all, X) - project(lens_camera, T_all, X), axis=-1)
    q = q[np.argsort(moved.max(axis=1))[-1:]]  # the view the lens bends most
    e_all, shift = [], []
    with BoardRenderer(scene) as renderer:
        for qi in q:
            image = renderer.render(qi)
            assert image.shape == (lens_camera.height, lens_camera.width)
            found, corners = cv2.findChessboardCornersSB(
                image, (board.cols, board.rows),
                flags=cv2.CALIB_CB_ACCURACY | cv2.CALIB_CB_NORMALIZE_IMAGE)
            assert found
            refined = cv2.cornerSubPix(image, corners, (7, 7), (-1, -1), SUBPIX).reshape(-1, 2)
            T = forward_kinematics(scene.dh, qi[None])[0]
            uv = project(lens_camera, T, X)
            rvec, _ = cv2.Rodrigues(T[:3, :3])
            uv_cv = _opencv_projection(lens_camera, X, rvec, T[:3, 3])
            assert np.abs(uv - uv_cv).max() < 1e-6
            e_all.append(np.linalg.norm(refined - uv, axis=1))
            shift.append(np.linalg.norm(project(pinhole, T, X) - uv, axis=1).max())
    e = np.concatenate(e_all)
    print(f"{lens_camera.distortion_model} {lens_camera.dist.tolist()}: corner error vs "
          f"OpenCV's projection median {np.median(e):.3f} px, max "
          f"{e.max():.3f} (distortion moves corners up to {max(shift):.1f} px)")
    assert max(shift) > 10.0  # the test would see a render without distortion
    assert e.max() <= 0.12 and np.sqrt(np.mean(e ** 2)) <= 0.08


def test_the_dataset_carries_the_coefficients(tmp_path, robot, placement, camera_cfg, board,
                                              plate):
    from rmc.dataset import read_dataset
    from sim.noise import NoiseSpec
    from sim.simulate import simulate_dataset
    from sim.writer import write_simulated_dataset

    cam = _camera(camera_cfg, [-0.2, 0.03, 0.0, 0.0, 0.0])
    sim = simulate_dataset(robot, placement, cam, board, plate, NoiseSpec(),
                           config.error_model(config.load_group("errors", "random")), 0, 3,
                           render=False)
    write_simulated_dataset(tmp_path, sim, robot=robot, placement=placement)
    written = yaml.safe_load((tmp_path / "dataset.yaml").read_text())
    assert written["camera"]["dist"] == [-0.2, 0.03, 0.0, 0.0, 0.0]
    assert read_dataset(tmp_path).camera.dist.tolist() == [-0.2, 0.03, 0.0, 0.0, 0.0]
