"""Render knobs for data the pipeline was not tuned on (texture resolution, MSAA, light level,
direction and per-view jitter), and the default render unchanged by them."""

from __future__ import annotations

from pathlib import Path

import cv2
import numpy as np
import pytest

from rmc.camera import project
from rmc.dh import forward_kinematics
from sim import _mujoco as mj
from sim import config
from sim.assets import ASSET_DIR
from sim.noise import NoiseSpec, light_scales
from sim.poses import ViewLimits, sample_visible_configurations
from sim.render import BoardRenderer
from sim.scene import PlateSpec, RenderSpec, board_texture, build_scene, scene_mjcf

SUBPIX = (cv2.TERM_CRITERIA_EPS + cv2.TERM_CRITERIA_MAX_ITER, 100, 1e-4)


@pytest.fixture(scope="module")
def views(nominal_scene, robot):
    return sample_visible_configurations(nominal_scene, robot.joint_limits_rad,
                                         robot.link_radius_m, 2, np.random.default_rng(21),
                                         ViewLimits(max_angle_rad=np.deg2rad(45.0)))


def _corner_errors(scene, q, board):
    X = board.object_points()
    e = []
    with BoardRenderer(scene) as renderer:
        for qi in q:
            image = renderer.render(qi)
            found, c = cv2.findChessboardCornersSB(image, (board.cols, board.rows),
                                                   flags=cv2.CALIB_CB_NORMALIZE_IMAGE)
            assert found
            c = cv2.cornerSubPix(image, c, (7, 7), (-1, -1), SUBPIX).reshape(-1, 2)
            uv = project(scene.camera, forward_kinematics(scene.dh, qi[None])[0], X)
            e.append(np.linalg.norm(c - uv, axis=1))
    return np.concatenate(e)


def test_the_default_render_is_the_committed_model_folders(nominal_scene, views):
    # assets/wam/ is the previous code's output for the default configs (a test keeps it so);
    # a plain mujoco.Renderer of it must give the very same pixels as BoardRenderer
    model = mj.mujoco.MjModel.from_xml_path(str(Path(ASSET_DIR) / "scene.xml"))
    data = mj.mujoco.MjData(model)
    cam = nominal_scene.camera
    plain = mj.mujoco.Renderer(model, height=cam.height, width=cam.width)
    try:
        with BoardRenderer(nominal_scene) as renderer:
            for qi in views:
                data.qpos[:7] = qi
                mj.mujoco.mj_forward(model, data)
                plain.update_scene(data, camera="metrology")
                ref = cv2.cvtColor(plain.render(), cv2.COLOR_RGB2GRAY)
                assert np.array_equal(renderer.render(qi), ref)
    finally:
        plain.close()


def test_light_jitter_scales_each_view_by_its_seeded_draw(nominal_scene, views):
    noise = NoiseSpec(light_jitter=0.2)
    with BoardRenderer(nominal_scene) as renderer:
        jittered = renderer.render_batch(views, noise, np.random.default_rng(4))
        scales = light_scales(len(views), noise, np.random.default_rng(4))
        assert np.abs(scales - 1).max() > 0.1 and np.all(np.abs(scales - 1) <= 0.2)
        for img, qi, s in zip(jittered, views, scales):
            assert np.array_equal(img, renderer.render(qi, s))
        dim, normal, bright = (renderer.render(views[0], s).astype(float).mean()
                               for s in (0.8, 1.0, 1.2))
    assert dim < normal - 5 and bright > normal + 5


def test_light_level_and_direction_are_config_knobs(nominal_dh, robot, camera, board, plate,
                                                    views):
    spec = config.render_spec(dict(config.load_group("camera", "default"), msaa=False,
                                   light_dir_base=[0.0, 1.0, -1.0], light_scale=0.7))
    assert spec == RenderSpec(0, 2, (0.0, 1.0, -1.0), 0.7)
    # the default camera renders without MSAA (configs/camera/default.yaml says why)
    assert config.render_spec(config.load_group("camera", "default")) == \
        RenderSpec(msaa_samples=0)
    xml = scene_mjcf(nominal_dh, robot, camera, render=RenderSpec(light_dir_base=(0, 1, -1)))
    assert f'dir="0 {float(1 / np.sqrt(2))!r} {float(-1 / np.sqrt(2))!r}"' in xml
    default = build_scene(nominal_dh, robot, camera, board, plate)
    side = build_scene(nominal_dh, robot, camera, board, plate,
                       RenderSpec(light_dir_base=(0.0, 1.0, -0.2)))
    dim = build_scene(nominal_dh, robot, camera, board, plate, RenderSpec(light_scale=0.7))
    with BoardRenderer(default) as r0, BoardRenderer(side) as r1, BoardRenderer(dim) as r2:
        a, b = r0.render(views[0]).astype(float), r1.render(views[0]).astype(float)
        c = r2.render(views[0]).astype(float)
        assert np.abs(a - b).mean() > 1.0
        assert np.array_equal(c, r0.render(views[0], 0.7).astype(float))


def test_msaa_off_gives_hard_geometry_edges_and_the_same_corners(nominal_dh, robot, camera, board,
                                                           plate, views):
    scene = build_scene(nominal_dh, robot, camera, board, plate, RenderSpec(msaa_samples=0))
    assert 'offsamples="0"' in scene_mjcf(nominal_dh, robot, camera,
                                          render=RenderSpec(msaa_samples=0))
    with BoardRenderer(scene) as hard, BoardRenderer(build_scene(
            nominal_dh, robot, camera, board, plate)) as soft:
        h, s = hard.render(views[0]), soft.render(views[0])
    # MSAA smooths geometry edges (plate outline, arm); the squares are filtered texture
    # either way, so the corners stay where they are
    changed = h != s
    assert 1e-3 < changed.mean() < 0.05
    assert np.abs(h.astype(int) - s)[changed].max() > 50
    e = _corner_errors(scene, views, board)
    print(f"no MSAA: corner error median {np.median(e):.3f} px, max {e.max():.3f}")
    assert e.max() <= 0.15


def test_texture_resolution_is_a_knob(nominal_dh, robot, camera, board, views):
    fine = PlateSpec(0.02, 0.006, texels_per_square=128)
    tex = board_texture(board, fine)
    assert tex.image.shape == tuple(2 * np.array(board_texture(board, PlateSpec(0.02, 0.006))
                                                 .image.shape))
    coarse = PlateSpec(0.02, 0.006, texels_per_square=16)
    for plate in (fine, coarse):
        e = _corner_errors(build_scene(nominal_dh, robot, camera, board, plate), views, board)
        print(f"{plate.texels_per_square} texels/square: corner error median "
              f"{np.median(e):.3f} px, max {e.max():.3f}")
        assert e.max() <= 0.15
