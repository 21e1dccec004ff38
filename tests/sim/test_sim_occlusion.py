"""poses.occlusion: keep renders views where the arm hides part of the board; the hidden corners
(per corner, by ray) agree with a segmentation render and are recorded in truth.yaml."""

from __future__ import annotations

import numpy as np
import pytest
import yaml

from rmc.camera import project
from rmc.dh import forward_kinematics
from rmc.visibility import visible
from sim import _mujoco as mj
from sim import config
from sim.noise import NoiseSpec
from sim.occlusion import OcclusionSpec, hidden_corners, hidden_points
from sim.poses import above_floor, occluded, random_configurations
from sim.scene import set_joints
from sim.simulate import simulate_dataset
from sim.writer import read_hidden_corners, write_simulated_dataset


@pytest.fixture(scope="module")
def errors():
    return config.error_model(config.load_group("errors", "random"))


def test_hidden_corners_agree_with_a_segmentation_render(nominal_scene, robot, board, camera):
    scene = nominal_scene
    rng = np.random.default_rng(0)
    data = mj.mujoco.MjData(scene.model)
    plate = mj.object_id(scene.model, "geom", "plate")
    X = board.object_points()
    renderer = mj.mujoco.Renderer(scene.model, camera.height, camera.width)
    renderer.enable_segmentation_rendering()
    agree, total, views = 0, 0, 0
    try:
        while views < 4:
            q = random_configurations(robot.joint_limits_rad, 500, rng, 0.1)
            ok = visible(forward_kinematics(scene.dh, q), camera, board, margin_px=30.0)
            ok &= above_floor(scene, q, robot.link_radius_m, 0.05)
            for qi in q[ok]:
                mask = hidden_points(scene, data, qi, X)
                assert mask.any() == occluded(scene, data, qi, X)
                if not 0 < mask.sum() < len(X):
                    continue
                set_joints(scene, data, qi)
                renderer.update_scene(data, camera=scene.camera_id)
                seg = renderer.render()
                ij = np.rint(project(camera, forward_kinematics(scene.dh, qi[None])[0],
                                     X)).astype(int)
                seen_plate = seg[ij[:, 1], ij[:, 0], 0] == plate
                agree += np.sum(seen_plate != mask)
                total += len(X)
                views += 1
                if views == 4:
                    break
    finally:
        renderer.close()
    # pixels round a corner by up to half a pixel: a corner right at the arm's edge may differ
    assert agree / total >= 0.97


def test_reject_keeps_the_board_clear_and_keep_shapes_the_views(robot, placement, camera,
                                                               board, plate, errors):
    rejected = simulate_dataset(robot, placement, camera, board, plate, NoiseSpec(), errors, 0,
                                30, render=False)
    assert rejected.hidden_corners.shape == (30, board.n_corners)
    assert not rejected.hidden_corners.any() and rejected.occlusion == OcclusionSpec()
    kept = simulate_dataset(robot, placement, camera, board, plate, NoiseSpec(), errors, 0, 60,
                            render=False, occlusion="keep")
    assert kept.hidden_corners.any(axis=1).sum() >= 5  # the arm hides some boards
    shaped = simulate_dataset(robot, placement, camera, board, plate, NoiseSpec(), errors, 0,
                              20, render=False,
                              occlusion=OcclusionSpec("keep", max_hidden_corners=6,
                                                      occluded_share=0.5))
    count = shaped.hidden_corners.sum(axis=1)
    assert np.sum(count > 0) == 10 and count.max() <= 6
    # an independent count: the same ray test, view by view
    assert np.array_equal(shaped.hidden_corners,
                          hidden_corners(_scene_of(shaped, robot, board, plate),
                                         shaped.q_actual_rad))


def _scene_of(sim, robot, board, plate):
    from sim.scene import build_scene
    return build_scene(sim.true_dh, robot, sim.camera, board, plate)


def test_truth_records_the_hidden_corners(tmp_path, robot, placement, camera, board, plate,
                                          errors):
    sim = simulate_dataset(robot, placement, camera, board, plate, NoiseSpec(), errors, 1, 8,
                           render=False,
                           occlusion=OcclusionSpec("keep", max_hidden_corners=20,
                                                   occluded_share=0.5))
    write_simulated_dataset(tmp_path, sim, robot=robot, placement=placement)
    truth = yaml.safe_load((tmp_path / "truth.yaml").read_text())
    assert truth["occlusion"] == {"mode": "keep", "max_hidden_corners": 20,
                                  "occluded_share": 0.5}
    assert truth["board_origin_square"] == "white"
    counts = [e["count"] for e in truth["hidden_corners"]]
    assert counts == sim.hidden_corners.sum(axis=1).tolist() and sum(c > 0 for c in counts) == 4
    pid, hidden = read_hidden_corners(tmp_path, board.n_corners)
    assert pid.tolist() == list(range(8)) and np.array_equal(hidden, sim.hidden_corners)


def test_occlusion_config_is_checked():
    from rmc.exceptions import ConfigError
    poses = config.load_group("poses", "random")
    assert config.occlusion_spec(poses) == OcclusionSpec()
    assert config.occlusion_spec(dict(poses, occlusion="keep", max_hidden_corners=6,
                                      occluded_share=0.5)) == OcclusionSpec("keep", 6, 0.5)
    with pytest.raises(ConfigError, match="poses.occlusion"):
        config.occlusion_spec(dict(poses, occlusion="maybe"))
    with pytest.raises(ConfigError, match="poses.occluded_share"):
        config.occlusion_spec(dict(poses, occlusion="keep", occluded_share=1.5))
