"""Glare in rendered views (`sim.glare`): off by default, seeded per view, a real saturating
highlight where its board point projects, and every glared view either measured within its own
covariance or rejected with a reason (simulated ground truth)."""

from __future__ import annotations

import numpy as np
import pytest

from rmc.dh import forward_kinematics
from rmc.geometry import pose_vector
from rmc.measure import measure_views
from sim import config
from sim.glare import GlareSpot, glare_geom_ids
from sim.noise import NoiseSpec
from sim.poses import sample_visible_configurations
from sim.render import BoardRenderer
from sim.scene import RenderSpec, asset_files, board_pose_in_camera, build_scene, set_joints
from sim.simulate import glare_spots, simulate_dataset

GLARE = RenderSpec(glare_share=1.0)
CHI2_6_3SIGMA = 20.06  # chi-square quantile, 6 dof, 0.9973


def test_glare_is_off_by_default(nominal_dh, robot, camera, board, plate, nominal_scene):
    files = asset_files(nominal_dh, robot, camera, board, plate)
    assert b"glare" not in files["wam.xml"] and b"glare" not in files["scene.xml"]
    assert glare_geom_ids(nominal_scene.model) is None
    assert glare_spots(0, 5, RenderSpec(), board, plate) == [None] * 5
    cfg = config.load_group("camera", "default")
    assert config.render_spec(cfg) == RenderSpec(msaa_samples=0)  # camera.msaa: false


def test_glare_spots_are_seeded_on_the_plate_and_take_the_share(board, plate):
    spec = RenderSpec(glare_share=0.5, glare_radius_m=(0.02, 0.04))
    def table(spots):
        return np.array([[np.nan] * 3 if s is None else [*s.centre_board_m, s.radius_m]
                         for s in spots])

    a = glare_spots(3, 200, spec, board, plate, n_validation=20)
    assert np.array_equal(table(a), table(glare_spots(3, 200, spec, board, plate, 20)),
                          equal_nan=True)
    on = [s for s in a if s is not None]
    assert 70 <= len(on) <= 130  # binomial(200, 0.5): +-4.2 sigma
    r = np.array([s.radius_m for s in on])
    assert r.min() >= 0.02 and r.max() <= 0.04
    from sim.scene import board_texture

    tex = board_texture(board, plate)
    c = np.array([s.centre_board_m for s in on])
    assert np.all(c - r[:, None] >= tex.origin_m - 1e-12)
    assert np.all(c + r[:, None] <= tex.origin_m + tex.size_m + 1e-12)
    assert not np.array_equal(table(glare_spots(4, 200, spec, board, plate, 20)), table(a),
                              equal_nan=True)


def test_the_highlight_saturates_black_squares_where_its_centre_projects(
        nominal_dh, robot, camera, board, plate, nominal_scene):
    scene = build_scene(nominal_dh, robot, camera, board, plate, GLARE)
    q = sample_visible_configurations(scene, robot.joint_limits_rad, robot.link_radius_m, 1,
                                      np.random.default_rng(0))[0]
    s = board.square_m
    centre = np.array([1.5 * s, 0.5 * s])  # the middle of square (2, 1): black (origin white)
    spot = GlareSpot(centre, 0.03)
    with BoardRenderer(scene) as r, BoardRenderer(nominal_scene) as r0:
        lit, dark, plain = r.render(q, 1.0, spot), r.render(q), r0.render(q)
        set_joints(scene, r.data, q)
        T = board_pose_in_camera(scene, r.data)
    # an independent projection of the board points (pinhole, K)
    pts = np.array([[*centre, 0.0], [*(centre + (0.0, 0.04)), 0.0]])
    cam = T[:3, :3] @ pts.T + T[:3, 3:4]
    u, v = np.rint((camera.K @ cam)[:2] / cam[2]).astype(int)
    assert plain[v[0], u[0]] < 60  # a black square without glare
    assert lit[v[0], u[0]] == 255  # saturated by the highlight
    # the veil is hidden without a spot (the same pixels as a scene without it), and leaves the
    # image alone outside its radius
    assert np.array_equal(dark, plain)
    assert lit[v[1], u[1]] == plain[v[1], u[1]]
    assert (lit >= 255).sum() > (plain >= 255).sum() + 50


@pytest.mark.parametrize("board_name, radius_m, min_measured", [
    # a chessboard with a corner in the glare: its lit corners put by the junction model (4 of
    # the 8 views were rejected whole as "corners hidden" before it)
    ("default", (0.01, 0.02), 8),
    ("charuco", (0.03, 0.08), 6),  # ChArUco leaves the washed-out corners out
])
def test_glared_views_are_measured_within_their_sigma_or_rejected(
        robot, placement, camera, board_name, radius_m, min_measured):
    bcfg = config.load_group("board", board_name)
    board, plate = config.board_spec(bcfg), config.plate_spec(bcfg)
    errors = config.error_model(config.load_group("errors", "random"))
    noise = NoiseSpec(1e-4, 1.0)
    n = 8
    spec = RenderSpec(glare_share=1.0, glare_radius_m=radius_m)
    sim = simulate_dataset(robot, placement, camera, board, plate, noise, errors, 2, n,
                           render_spec=spec)
    assert all(s is not None for s in glare_spots(2, n, spec, board, plate))
    res = measure_views(list(sim.images), board, camera, workers=1, progress=False,
                        T_cam_board_pred=forward_kinematics(sim.nominal_dh,
                                                            sim.q_commanded_rad))
    assert len(res.pose_id) + len(res.rejections) == n
    assert all(r.reason.value for r in res.rejections)
    assert len(res.pose_id) >= min_measured, [r.reason.value for r in res.rejections]
    for k, pid in enumerate(res.pose_id):
        T = sim.T_cam_board[pid]
        e = pose_vector(res.T_cam_board[k]) - pose_vector(T)
        assert e @ np.linalg.solve(res.covariance[k], e) <= CHI2_6_3SIGMA, pid
        assert np.linalg.norm(res.T_cam_board[k][:3, 3] - T[:3, 3]) < 5e-4


def test_glare_keys_are_checked_with_one_line_naming_the_key():
    from rmc.exceptions import ConfigError

    cfg = config.load_group("camera", "default")
    assert config.render_spec({**cfg, "glare_share": 0.25, "glare_radius_m": [0.02, 0.05]}) \
        == RenderSpec(msaa_samples=0, glare_share=0.25, glare_radius_m=(0.02, 0.05))
    with pytest.raises(ConfigError, match="camera.glare_radius_m"):
        config.render_spec({**cfg, "glare_radius_m": [0.05, 0.01]})
    with pytest.raises(ConfigError, match="camera.glare_share"):
        config.render_spec({**cfg, "glare_share": 1.5})
