"""The simulated eye-in-hand rig (configs/setup/eye_in_hand.yaml): the camera on the flange,
the board fixed in the world, visible-pose sampling, rendering and measurement."""

from __future__ import annotations

import numpy as np
import pytest
from omegaconf import OmegaConf

from rmc.camera import project
from rmc.dataset import read_dataset, read_truth
from rmc.dh import forward_kinematics
from rmc.geometry import invert
from rmc.measure import measure_dataset
from rmc.setup import camera_view
from rmc.visibility import visible
from sim import _mujoco as mj
from sim import config
from sim.noise import NoiseSpec
from sim.occlusion import hidden_corners
from sim.poses import ViewLimits, sample_visible_configurations
from sim.scene import board_pose_in_camera, build_eye_in_hand_scene, set_joints
from sim.simulate import simulate_dataset
from sim.truth import RandomErrors, true_robot
from sim.writer import write_simulated_dataset


@pytest.fixture(scope="module")
def rig():
    """setup, robot (with the camera mount) and board placement of the composed config."""
    base = OmegaConf.merge(
        OmegaConf.create({"robot": config.load_group("robot", "wam"),
                          "camera": config.load_group("camera", "default"),
                          "board": config.load_group("board", "default")}),
        OmegaConf.load(config.CONFIG_DIR / "setup" / "eye_in_hand.yaml"))
    c = OmegaConf.to_container(base)
    c["camera"].update(width=640, height=480)
    return c, config.rig(c)


@pytest.fixture(scope="module")
def scene(rig):
    c, (setup, robot, placement) = rig
    assert setup == "eye_in_hand"
    truth = true_robot(robot, placement, RandomErrors(1e-3, 1e-3), np.random.default_rng(0))
    return build_eye_in_hand_scene(truth.true, robot, config.camera_intrinsics(c["camera"]),
                                   config.board_spec(c["board"]), config.plate_spec(c["board"]))


def test_mujoco_camera_on_the_flange_is_the_chain(scene):
    """The MuJoCo camera (on link7) sees the fixed board where the inverse of the chain puts it,
    and the board does not move with the arm."""
    model = scene.model
    body = model.cam_bodyid[scene.camera_id]
    chain = []
    while body:
        chain.append(mj.mujoco.mj_id2name(model, mj.mujoco.mjtObj.mjOBJ_BODY, body))
        body = model.body_parentid[body]
    assert chain[:2] == ["camera", "link7"]
    assert model.body_parentid[scene.board_body_id] == 0  # a body of the world
    data = mj.mujoco.MjData(model)
    rng = np.random.default_rng(1)
    lo, hi = scene.dh.values[1:8, 0] - 1.0, scene.dh.values[1:8, 0] + 1.0
    board_world = []
    for q in rng.uniform(lo, hi, (6, 7)):
        set_joints(scene, data, q)
        np.testing.assert_allclose(board_pose_in_camera(scene, data),
                                   invert(forward_kinematics(scene.dh, q[None])[0]), atol=1e-12)
        board_world.append(data.xpos[scene.board_body_id].copy())
    np.testing.assert_allclose(np.ptp(board_world, axis=0), 0.0, atol=1e-15)
    np.testing.assert_allclose(data.xpos[scene.board_body_id], scene.T_world_board[:3, 3],
                               atol=1e-12)


def test_sampled_views_see_the_board_unhidden(scene, rig):
    c, (_, robot, _) = rig
    q = sample_visible_configurations(scene, robot.joint_limits_rad, robot.link_radius_m, 6,
                                      np.random.default_rng(2), ViewLimits())
    T = camera_view("eye_in_hand", forward_kinematics(scene.dh, q))
    assert visible(T, scene.camera, scene.board).all()
    uv = project(scene.camera, T, scene.board.object_points())
    assert np.all(np.isfinite(uv)) and np.all(T[:, 2, 3] > 0.3)  # in front, not at the lens
    assert not hidden_corners(scene, q).any()
    # a configuration turned away from the board is not a view
    T_away = camera_view("eye_in_hand", forward_kinematics(scene.dh, q + [np.pi, 0, 0, 0, 0,
                                                                          0, 0]))
    assert not visible(T_away, scene.camera, scene.board).any()


def test_rendered_views_measure_the_true_camera_pose(rig, tmp_path):
    """Rendered, written and measured as rmc-calibrate does: the PnP poses are the true
    camera views within a millimetre, and the dataset says eye_in_hand."""
    c, (_, robot, placement) = rig
    board = config.board_spec(c["board"])
    sim = simulate_dataset(robot, placement, config.camera_intrinsics(c["camera"]), board,
                           config.plate_spec(c["board"]), NoiseSpec.none(),
                           RandomErrors(1e-3, 1e-3), 3, 4)
    assert sim.setup == "eye_in_hand"
    np.testing.assert_allclose(sim.T_cam_board,
                               invert(forward_kinematics(sim.true_dh, sim.q_actual_rad)),
                               atol=1e-12)
    write_simulated_dataset(tmp_path, sim, robot=robot, placement=placement)
    ds = read_dataset(tmp_path)
    assert ds.setup == "eye_in_hand" and "board_placement" in ds.meta
    assert "T_board_base_true" in (tmp_path / "truth.yaml").read_text()
    measured = measure_dataset(ds, workers=1, progress=False)
    assert not measured.rejections
    T_meas = measured.dataset.measurements.T_cam_board
    T_true = read_truth(tmp_path).T_cam_board
    err_mm = np.linalg.norm(T_meas[:, :3, 3] - T_true[:, :3, 3], axis=1) * 1e3
    assert err_mm.max() < 1.0
