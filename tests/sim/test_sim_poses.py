"""Visible-pose sampling: geometry (rmc.visibility) and occlusion by the arm (rays), the rays
cross-checked with a segmentation render."""

from __future__ import annotations

import numpy as np
import pytest

from rmc.camera import project
from rmc.dh import forward_kinematics
from rmc.geometry import transform
from rmc.visibility import board_center, corners_in_image, facing_angle_rad, visible
from sim import _mujoco as mj
from sim.poses import (
    ViewLimits,
    above_floor,
    occluded,
    random_configurations,
    sample_visible_configurations,
)
from sim.scene import set_joints


def test_facing_angle_and_corners_in_image(camera, board):
    c = board_center(board)
    # board 1.5 m ahead, z-axis away from the camera: the printed face looks at it
    T = transform(np.eye(3), np.array([0, 0, 1.5]) - c)
    assert facing_angle_rad(T, board) == pytest.approx(0.0, abs=1e-12)
    back = transform(np.diag([1.0, -1.0, -1.0]), np.array([0, 0, 1.5]) + np.diag(
        [1.0, -1.0, -1.0]) @ -c)
    assert facing_angle_rad(back, board) == pytest.approx(np.pi, abs=1e-12)
    assert visible(T[None], camera, board)[0] and not visible(back[None], camera, board)[0]
    W, H = camera.width, camera.height
    uv = np.array([[[10.0, 10.0], [W - 11.0, H - 11.0]], [[9.0, 10.0], [20.0, 20.0]],
                   [[np.nan, 10.0], [20.0, 20.0]]])
    assert corners_in_image(uv, camera, margin_px=10.5).tolist() == [True, False, False]


def _segmentation_at_corners(scene, renderer, data, q, board):
    set_joints(scene, data, q)
    renderer.update_scene(data, camera=scene.camera_id)
    seg = renderer.render()
    uv = project(scene.camera, forward_kinematics(scene.dh, q[None])[0], board.object_points())
    ij = np.rint(uv).astype(int)
    return seg[ij[:, 1], ij[:, 0], 0]


@pytest.fixture(scope="module")
def seg_renderer(nominal_scene):
    r = mj.mujoco.Renderer(nominal_scene.model, nominal_scene.camera.height,
                           nominal_scene.camera.width)
    r.enable_segmentation_rendering()
    yield r
    r.close()


def test_sampled_poses_are_visible_and_unoccluded(nominal_scene, robot, board, camera,
                                                  seg_renderer):
    limits = ViewLimits(margin_px=30.0, max_angle_rad=np.deg2rad(50.0))
    q = sample_visible_configurations(nominal_scene, robot.joint_limits_rad,
                                      robot.link_radius_m, 12, np.random.default_rng(2), limits)
    assert q.shape == (12, 7)
    lo, hi = robot.joint_limits_rad.T
    assert np.all(q >= lo + limits.joint_margin_rad) and np.all(q <= hi - limits.joint_margin_rad)
    T = forward_kinematics(nominal_scene.dh, q)
    uv = project(camera, T, board.object_points())
    assert np.all(corners_in_image(uv, camera, limits.margin_px))
    assert np.all(facing_angle_rad(T, board) <= limits.max_angle_rad)
    assert np.all(above_floor(nominal_scene, q, robot.link_radius_m, limits.floor_clearance_m))
    data = mj.mujoco.MjData(nominal_scene.model)
    plate = mj.object_id(nominal_scene.model, "geom", "plate")
    for qi in q:
        assert not occluded(nominal_scene, data, qi)
        assert np.all(_segmentation_at_corners(nominal_scene, seg_renderer, data, qi, board)
                      == plate)


def test_an_occluded_pose_is_detected(nominal_scene, robot, board, camera, seg_renderer):
    # Candidates that pass the geometric test but that the arm hides: rays and pixels agree.
    rng = np.random.default_rng(0)
    data = mj.mujoco.MjData(nominal_scene.model)
    plate = mj.object_id(nominal_scene.model, "geom", "plate")
    found = 0
    for _ in range(20):
        q = random_configurations(robot.joint_limits_rad, 500, rng, 0.1)
        ok = visible(forward_kinematics(nominal_scene.dh, q), camera, board, margin_px=30.0)
        ok &= above_floor(nominal_scene, q, robot.link_radius_m, 0.05)
        for qi in q[ok]:
            if occluded(nominal_scene, data, qi, board.object_points()):
                seen = _segmentation_at_corners(nominal_scene, seg_renderer, data, qi, board)
                assert np.any(seen != plate), "rays report a hidden corner that is in view"
                found += 1
        if found >= 3:
            break
    assert found >= 3, "no occluded candidate found"


def test_sampler_gives_up_with_a_clear_message(nominal_scene, robot):
    impossible = ViewLimits(max_angle_rad=1e-6)
    with pytest.raises(RuntimeError, match="usable views"):
        sample_visible_configurations(nominal_scene, robot.joint_limits_rad,
                                      robot.link_radius_m, 1, np.random.default_rng(0),
                                      impossible, max_candidates=1000)


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_nothing_of_the_arm_pokes_through_the_printed_face(seed, robot, placement, camera,
                                                           board, plate):
    # Rays from 5 cm in front of the face back onto it (the face looks away from the arm)
    # must reach it: a capsule cap or housing through the plate would hide corners.
    from sim import config
    from sim.poses import _pattern_points
    from sim.scene import RAY_GEOM_GROUPS, build_scene
    from sim.truth import true_robot
    errors = config.error_model(config.load_group("errors", "random" if seed else "table"))
    truth = true_robot(robot, placement, errors, np.random.default_rng(seed))
    scene = build_scene(truth.true, robot, camera, board, plate)
    data = mj.mujoco.MjData(scene.model)
    set_joints(scene, data, np.zeros(7))
    R = data.xmat[scene.board_body_id].reshape(3, 3)
    p_face = _pattern_points(scene) @ R.T + data.xpos[scene.board_body_id]
    geom = np.zeros(1, dtype=np.int32)
    for p in p_face:
        start = p - 0.05 * R[:, 2]
        dist = mj.mujoco.mj_ray(scene.model, data, start, R[:, 2].copy(), RAY_GEOM_GROUPS,
                                True, scene.board_body_id, geom)
        assert dist < 0 or dist > 0.05, f"geom {geom[0]} lies in front of the printed face"


def test_the_simulator_draws_with_the_planners_sampler(nominal_scene, robot):
    # One sampler of visible poses: sim's route is rmc.plan's sample_candidates with the
    # scene's occlusion test, and both give what a hand-written draw gives (the loop sim/ had:
    # batches of max(256, 8 n), the geometric test, the floor, then rays one view at a time).
    import rmc.plan
    import sim.poses
    from rmc.plan import sample_candidates
    from sim.poses import scene_occlusion

    assert sim.poses.sample_candidates is rmc.plan.sample_candidates
    scene, n, seed = nominal_scene, 6, 3
    limits = ViewLimits(margin_px=30.0, max_angle_rad=np.deg2rad(55.0))
    q_sim = sample_visible_configurations(scene, robot.joint_limits_rad, robot.link_radius_m,
                                          n, np.random.default_rng(seed), limits)
    q_core = sample_candidates(scene.dh, robot.joint_limits_rad, scene.camera, scene.board, n,
                               np.random.default_rng(seed), limits,
                               occluded=scene_occlusion(scene, robot.link_radius_m,
                                                        limits.floor_clearance_m),
                               batch=max(256, 8 * n))
    np.testing.assert_array_equal(q_sim, q_core)

    rng, data, accepted = np.random.default_rng(seed), mj.mujoco.MjData(scene.model), []
    while len(accepted) < n:
        q = random_configurations(robot.joint_limits_rad, 256, rng, limits.joint_margin_rad)
        ok = visible(forward_kinematics(scene.dh, q), scene.camera, scene.board,
                     margin_px=limits.margin_px, max_angle_rad=limits.max_angle_rad)
        ok &= above_floor(scene, q, robot.link_radius_m, limits.floor_clearance_m)
        accepted += [qi for qi in q[ok] if not occluded(scene, data, qi)]
    np.testing.assert_array_equal(q_sim, np.array(accepted[:n]))
