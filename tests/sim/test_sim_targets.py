"""Both chessboard phases and the ChArUco board: the texture is the target's, and rendered
views put every corner (by id) where the true board's corner projects.

A mirrored or turned texture, or a ChArUco frame off by a square, would put corners tens to
hundreds of pixels off; the phase is checked on the image itself (the square outside corner 0).
"""

from __future__ import annotations

import cv2
import numpy as np
import pytest

from rmc.camera import project
from rmc.dh import forward_kinematics
from rmc.targets import BoardSpec, CharucoSpec
from sim import config
from sim.poses import ViewLimits, sample_visible_configurations
from sim.render import BoardRenderer
from sim.scene import board_texture, build_scene, pattern_square_corners
from sim.truth import true_robot

SB_FLAGS = cv2.CALIB_CB_ACCURACY | cv2.CALIB_CB_NORMALIZE_IMAGE
SUBPIX = (cv2.TERM_CRITERIA_EPS + cv2.TERM_CRITERIA_MAX_ITER, 100, 1e-4)
SHARP = ViewLimits(max_angle_rad=np.deg2rad(45.0))


@pytest.fixture(scope="module")
def truth(robot, placement):
    errors = config.error_model(config.load_group("errors", "table"))
    return true_robot(robot, placement, errors, np.random.default_rng(3))


@pytest.fixture(scope="module")
def charuco():
    return config.board_spec(config.load_group("board", "charuco"))


@pytest.fixture(scope="module")
def charuco_plate():
    return config.plate_spec(config.load_group("board", "charuco"))


def _margin_texels(tex, board, plate):
    return int(round(tex.margin_m / board.square_m * plate.texels_per_square))


def test_black_phase_is_the_white_phase_inverted_inside_the_margin(board, plate):
    white = board_texture(board.with_origin_square("white"), plate)
    black = board_texture(board.with_origin_square("black"), plate)
    auto = board_texture(board.with_origin_square("auto"), plate)
    assert np.array_equal(auto.image, white.image)  # the simulator renders auto as white
    m = _margin_texels(white, board, plate)
    inner = (slice(m, white.image.shape[0] - m), slice(m, white.image.shape[1] - m))
    assert np.array_equal(black.image[inner], 255 - white.image[inner])
    border = np.ones(white.image.shape, bool)
    border[inner] = False
    assert np.all(black.image[border] == 255)
    n = plate.texels_per_square
    assert black.image[m + n // 2, m + n // 2] == 0      # the square outside corner 0
    assert np.array_equal(black.origin_m, white.origin_m)


def test_charuco_texture_is_opencvs_image_in_opencvs_frame(charuco, charuco_plate):
    tex = board_texture(charuco, charuco_plate)
    n = charuco_plate.texels_per_square
    m = _margin_texels(tex, charuco, charuco_plate)
    X, Y = charuco.squares
    ref = charuco.cv_board().generateImage((X * n, Y * n), marginSize=0, borderBits=1)
    assert tex.image.shape == (Y * n + 2 * m, X * n + 2 * m)
    assert np.array_equal(tex.image[m:m + Y * n, m:m + X * n], ref)
    # OpenCV's board frame: the squares start at (0, 0); the plate extends by the margin
    assert np.allclose(tex.origin_m, [-tex.margin_m] * 2)
    assert np.allclose(tex.size_m, [X * charuco.square_m + 2 * tex.margin_m,
                                    Y * charuco.square_m + 2 * tex.margin_m])
    # corner id's object point is where four squares meet in the image
    ids = np.array([0, charuco.cols - 1, charuco.n_corners - 1])
    for cid, (x, y, _) in zip(ids, charuco.object_points()[ids]):
        r, c = m + int(round(y / charuco.square_m * n)), m + int(round(x / charuco.square_m * n))
        quad = tex.image[[r - 2, r - 2, r + 1, r + 1], [c - 2, c + 1, c - 2, c + 1]]
        assert quad[0] == quad[3] != quad[1] == quad[2], f"no X-junction at corner {cid}"


def test_square_corners_of_both_targets(board, charuco):
    P = pattern_square_corners(board)
    c, r = np.meshgrid(np.arange(-1, board.cols + 1), np.arange(-1, board.rows + 1))
    assert np.array_equal(P[:, 0], c.ravel() * board.square_m)  # bit for bit as before
    assert np.array_equal(P[:, 1], r.ravel() * board.square_m)
    Q = pattern_square_corners(charuco)
    X, Y = charuco.squares
    assert Q.shape == ((X + 1) * (Y + 1), 3)
    assert np.allclose(Q.min(axis=0), 0) and np.allclose(
        Q.max(axis=0), [X * charuco.square_m, Y * charuco.square_m, 0])


def test_a_plate_that_misses_the_mount_is_refused(truth, robot, camera, plate):
    # a small ChArUco board spans [0, 0.09] m: the flange axis (at board x = 0.14 m) misses it
    small = CharucoSpec((3, 3), 0.03, 0.02)
    with pytest.raises(ValueError, match="mount"):
        build_scene(truth.true, robot, camera, small, plate)


@pytest.mark.parametrize("phase", ["white", "black"])
def test_both_phases_render_where_the_true_corners_project(phase, truth, robot, camera, board,
                                                           plate):
    target = board.with_origin_square(phase)
    scene = build_scene(truth.true, robot, camera, target, plate)
    q = sample_visible_configurations(scene, robot.joint_limits_rad, robot.link_radius_m, 3,
                                      np.random.default_rng(11), SHARP)
    X = target.object_points()
    s = target.square_m
    outside = np.array([[-s / 2, -s / 2, 0.0], [s / 2, -s / 2, 0.0]])  # squares (0,0), (1,0)
    errors = []
    with BoardRenderer(scene) as renderer:
        for qi in q:
            image = renderer.render(qi)
            T = forward_kinematics(scene.dh, qi[None])[0]
            uv = project(camera, T, X)
            found, corners = cv2.findChessboardCornersSB(image, (target.cols, target.rows),
                                                         flags=SB_FLAGS)
            assert found
            refined = cv2.cornerSubPix(image, corners, (7, 7), (-1, -1), SUBPIX).reshape(-1, 2)
            # OpenCV orders by colour: the black phase comes out reversed (the 180-degree
            # ambiguity the phase resolves); either way every corner is on its projection
            if phase == "black":
                refined = refined[::-1]
            e = np.linalg.norm(refined - uv, axis=1)
            errors.append(e)
            o = np.rint(project(camera, T, outside)).astype(int)
            square00, square10 = image[o[:, 1], o[:, 0]].astype(int)
            assert (square00 < square10) == (phase == "black"), "wrong phase on the image"
            assert abs(square00 - square10) > 80
    e = np.concatenate(errors)
    print(f"{phase}: corner error vs projection median {np.median(e):.3f} px, max {e.max():.3f}")
    assert e.max() <= 0.15 and np.sqrt(np.mean(e ** 2)) <= 0.1


def test_charuco_renders_every_id_where_the_true_corner_projects(truth, robot, camera, charuco,
                                                                 charuco_plate):
    scene = build_scene(truth.true, robot, camera, charuco, charuco_plate)
    q = sample_visible_configurations(scene, robot.joint_limits_rad, robot.link_radius_m, 3,
                                      np.random.default_rng(11), SHARP)
    detector = cv2.aruco.CharucoDetector(charuco.cv_board())
    X = charuco.object_points()
    errors, counts = [], []
    with BoardRenderer(scene) as renderer:
        for qi in q:
            image = renderer.render(qi)
            corners, ids, _, _ = detector.detectBoard(image)
            assert ids is not None
            # a small window: the markers come within 4 mm (~4 px) of each corner
            refined = cv2.cornerSubPix(image, corners.astype(np.float32), (2, 2), (-1, -1),
                                       SUBPIX).reshape(-1, 2)
            uv = project(camera, forward_kinematics(scene.dh, qi[None])[0], X)
            errors.append(np.linalg.norm(refined - uv[ids.ravel()], axis=1))
            counts.append(len(ids))
    e = np.concatenate(errors)
    print(f"charuco: {counts} of {charuco.n_corners} corners, error median {np.median(e):.3f} "
          f"px, max {e.max():.3f}")
    assert min(counts) >= 0.9 * charuco.n_corners
    assert np.median(e) <= 0.1 and e.max() <= 0.3


def test_board_configs_parse_to_targets(charuco, charuco_plate):
    assert isinstance(config.board_spec(config.load_group("board", "default")), BoardSpec)
    assert charuco == CharucoSpec((12, 9), 0.03, 0.022, "DICT_5X5_100", False)
    assert charuco_plate.texels_per_square == 64
    from rmc.exceptions import ConfigError
    bad = dict(config.load_group("board", "default"), texels_per_square=12)
    with pytest.raises(ConfigError, match="board.texels_per_square"):
        config.plate_spec(bad)
