"""rmc-nominal and rmc-import as a user runs them: console scripts, one-line errors."""

import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
import yaml

from conftest import REPO
from rmc.dataset import read_dataset
from rmc.nominal import RigPlacement, nominal_model

BIN = Path(sys.executable).parent


def run(prog: str, *args: str, cwd: Path = REPO) -> subprocess.CompletedProcess:
    return subprocess.run([str(BIN / prog), *args], cwd=cwd, capture_output=True, text=True,
                          timeout=120)


def _nominal_with_camera(tmp_path: Path, K: str, width: int, height: int, *args: str
                         ) -> dict:
    """rmc-nominal with intrinsics into ``tmp_path/rig``: the dataset.yaml it wrote."""
    p = run("rmc-nominal", *args, f"camera.width={width}", f"camera.height={height}",
            f"camera.K={K}", f"out={tmp_path / 'rig'}", f"hydra.run.dir={tmp_path / 'run'}")
    assert p.returncode == 0, p.stderr
    return yaml.safe_load((tmp_path / "rig/dataset.yaml").read_text())


def test_nominal_writes_dataset_yaml_from_a_placement(tmp_path, wam):
    meta = _nominal_with_camera(tmp_path, "[[500,0,319.5],[0,500,239.5],[0,0,1]]", 640, 480,
                                "robot=wam", "camera.position=[2.0,0.5,1.2]",
                                "camera.look_at=[0.0,0.5,1.2]", "board.mount=[90,0.05,-0.12,180]")
    mount = np.array([np.pi / 2, 0.05, -0.12, np.pi])
    expect = nominal_model(wam, RigPlacement((2.0, 0.5, 1.2), (0.0, 0.5, 1.2)), mount)
    np.testing.assert_allclose(meta["nominal_dh"], expect.values, rtol=0, atol=1e-15)
    np.testing.assert_array_equal(meta["joint_limits"], wam.joint_limits_rad)
    assert meta["board"]["cols"] == 9 and meta["camera"]["width"] == 640
    assert meta["camera_placement"]["position_base_m"] == [2.0, 0.5, 1.2]
    # the user adds poses.csv and has a dataset
    (tmp_path / "rig/poses.csv").write_text("pose_id,q1,q2,q3,q4,q5,q6,q7\n0,0,0,0,0,0,0,0\n")
    assert read_dataset(tmp_path / "rig").camera.K[0, 0] == 500


def test_nominal_eye_in_hand_writes_a_board_frame_table(tmp_path, wam):
    """setup=eye_in_hand: the table is the camera in the board frame, from the board's rough
    placement and the camera mount (deg, m), composed here without the DH base row."""
    p = run("rmc-nominal", "setup=eye_in_hand", "board.placement.position_base_m=[0.9,-0.2,0.2]",
            "board.placement.facing_base=[-1,0,1]", "camera.mount=[90,0.05,0.07,0]",
            f"out={tmp_path / 'rig'}", f"hydra.run.dir={tmp_path / 'run'}")
    assert p.returncode == 0, p.stderr
    ds = read_dataset_yaml_only(tmp_path / "rig")
    assert ds["setup"] == "eye_in_hand"
    assert ds["board_placement"] == {"position_base_m": [0.9, -0.2, 0.2],
                                     "facing_base": [-1.0, 0.0, 1.0]}
    from dataclasses import replace

    from rmc.dh import DHTable, forward_kinematics
    from rmc.geometry import invert
    from rmc.nominal import board_frame

    mount = np.array([np.pi / 2, 0.05, 0.07, 0.0])
    q = np.random.default_rng(0).uniform(-1, 1, (5, 7))
    expect = invert(board_frame(np.array([0.9, -0.2, 0.2]), np.array([-1.0, 0.0, 1.0]))) @ \
        replace(wam, mount_row=mount).base_fk(q)
    np.testing.assert_allclose(forward_kinematics(DHTable(np.array(ds["nominal_dh"])), q),
                               expect, atol=1e-12)


def read_dataset_yaml_only(folder: Path) -> dict:
    return yaml.safe_load((folder / "dataset.yaml").read_text())


@pytest.mark.parametrize("args,message", [
    (("setup=eye_in_hand", "board.placement.position_base_m=[0.9,0,0.2]"),
     "missing value for 'board.placement.facing_base': give board.placement.facing_base=... "
     "on the command line (setup=eye_in_hand)"),
    (("setup=eye_in_hand", "board.placement.position_base_m=[0.9,0,0.2]",
      "board.placement.facing_base=[0,0,1]"),
     "board.placement.facing_base: [0.0, 0.0, 1.0] is straight up or down"),
    (("setup=sideways",), "options of 'setup': eye_in_hand, eye_to_hand"),
    ((), "missing value for 'camera.look_at': give camera.look_at=..."),
    (("camera.position=[0,0,2]", "camera.look_at=[0,0,0]", "camera.up=[1,0,0]"),
     "the camera z-axis and the joint-1 axis are parallel"),
    (("camera.position=[2,0,1]", "camera.look_at=[0,0,1]", "board.mount=[1,2]"),
     "board.mount: expected a list of 4 numbers"),
    (("camera.position=[2,0,1]", "camera.look_at=[2,0,1]"),
     "camera.look_at: expected a point other than camera.position"),
    (("camera.position=[2,0,1]", "camera.look_at=[2,0,0]"),
     "camera.up: parallel to the view direction"),
    (("camera.position=[2,0,1]", "camera.look_at=[0,0,1]", "camera.up=[0,0,0]"),
     "camera.up: expected the direction that is up in the image, got a zero vector"),
    # numbers only another unit explains, and a camera that looks away from the arm
    (("camera.position=[-1500,500,300]", "camera.look_at=[200,-100,700]"),
     "camera.position: [-1500.0, 500.0, 300.0] is 1609 m from the base (millimetres? the "
     "placement is in m)"),
    (("camera.position=[-1.5,0.5,0.3]", "camera.look_at=[-3,1,0.3]"),
     "camera.look_at: the camera looks away from the arm (the arm's shoulder lies behind the "
     "camera's image plane; the arm reaches 1.18 m), so it would not see the board"),
    (("camera.position=[3,0,1.5]", "camera.look_at=[2.8,2,1.5]"),
     "camera.look_at: the camera looks away from the arm (its axis passes 3.2 m from the "
     "arm's shoulder; the arm reaches 1.18 m)"),
    (("camera.position=[2,0,1]", "camera.look_at=[0,0,1]", "board.mount=[1.57,35,-140,3.14]"),
     "board.mount: d = 35 m (millimetres? expected [theta deg, d m, a m, alpha deg])"),
    (("setup=eye_in_hand", "board.placement.position_base_m=[900,0,200]",
      "board.placement.facing_base=[-1,0,1]", "camera.mount=[90,0.05,0.07,0]"),
     "board.placement.position_base_m: [900.0, 0.0, 200.0] is 922 m from the base "
     "(millimetres?"),
    (("setup=eye_in_hand", "board.placement.position_base_m=[0.9,0,0.2]",
      "board.placement.facing_base=[-1,0,1]", "camera.mount=[90,50,70,0]"),
     "camera.mount: d = 50 m (millimetres?"),
])
def test_nominal_mistakes_are_one_line(tmp_path, args, message):
    p = run("rmc-nominal", *args, f"out={tmp_path / 'rig'}", f"hydra.run.dir={tmp_path / 'r'}")
    assert p.returncode != 0 and message in p.stderr
    assert p.returncode == 2 and p.stderr.count("\n") == 1 and "Traceback" not in p.stderr


def test_nominal_takes_a_point_beyond_the_arm_on_the_camera_axis(tmp_path):
    """look_at fixes a direction only: a point on the far wall, through the robot, is right
    (the first version of the reach check refused it for lying 3 m from the base)."""
    meta = _nominal_with_camera(tmp_path, "[[900,0,640],[0,900,480],[0,0,1]]", 1280, 960,
                                "camera.position=[3,0,1.5]", "camera.look_at=[-3,0,0]")
    assert meta["camera_placement"]["look_at_base_m"] == [-3.0, 0.0, 0.0]


def test_nominal_writes_a_fisheye_camera(tmp_path):
    """The README's camera.distortion_model=equidistant (the key was missing from the app's
    config, so the command was refused)."""
    cam = _nominal_with_camera(tmp_path, "[[900,0,640],[0,900,480],[0,0,1]]", 1280, 960,
                               "camera.position=[-1.5,0.5,0.3]", "camera.look_at=[0.2,-0.1,0.7]",
                               "camera.dist=[0.1,0.01,0,0]",
                               "camera.distortion_model=equidistant")["camera"]
    assert cam["distortion_model"] == "equidistant" and cam["dist"] == [0.1, 0.01, 0.0, 0.0]


def _bag(tmp_path: Path, **kw) -> Path:
    pytest.importorskip("rosbags")
    from bagfiles import stop_and_go, write_bag

    q = np.random.default_rng(3).uniform(-1, 1, (3, 7))
    img = np.zeros((12, 16), np.uint8)
    K = np.array([[20.0, 0, 7.5], [0, 20, 5.5], [0, 0, 1]])
    return write_bag(tmp_path / "bag", "db3", stop_and_go(q), still_image=lambda k: img + k,
                     moving_image=img + 200, K=K, **kw)


def test_import_writes_a_dataset(tmp_path, wam):
    bag = _bag(tmp_path)
    p = run("rmc-import", f"bag={bag}", f"out={tmp_path / 'ds'}", "camera.position=[2,0.5,1.2]",
            "camera.look_at=[0,0.5,1.2]", f"hydra.run.dir={tmp_path / 'run'}")
    assert p.returncode == 0, p.stderr
    assert "3 still periods (velocity) -> 3 poses, camera 16x12" in p.stdout
    # views of one grey level, which change as a whole (as an exposure does): no clock check
    assert "image clock: t_joints = t_image +0.000 s; the images do not tell when the arm " \
           "moved, so it is not checked" in p.stdout
    ds = read_dataset(tmp_path / "ds")
    assert len(ds.poses) == 3 and ds.poses.image[2] == "images/0002.png"
    # the same nominal model as rmc-nominal for the same placement (one function)
    expect = nominal_model(wam, RigPlacement((2.0, 0.5, 1.2), (0.0, 0.5, 1.2)))
    np.testing.assert_array_equal(ds.nominal_dh.values, expect.values)


def test_import_of_a_rectified_binned_topic_takes_P_reduced(tmp_path):
    """An image_rect topic of a 2x2-binned 32x24 camera: the dataset's camera is P reduced to
    the 16x12 images (the pixel centres of rmc.camera_info), without distortion; with
    image_rectified=false it is K and D; a value that is neither is one line."""
    P = np.array([[38.0, 0, 16.5, 0], [0, 39, 11.5, 0], [0, 0, 1, 0]])
    topics = {"image": "/camera/image_rect"}
    bag = _bag(tmp_path, dist=np.array([0.1, 0, 0, 0, 0]), camera_size=(32, 24), topics=topics,
               camera_info={"binning_x": 2, "binning_y": 2, "P": P})
    common = (f"bag={bag}", "camera.position=[2,0.5,1.2]", "camera.look_at=[0,0.5,1.2]",
              "topics.image=/camera/image_rect")
    p = run("rmc-import", *common, f"out={tmp_path / 'ds'}", f"hydra.run.dir={tmp_path / 'r1'}")
    assert p.returncode == 0, p.stderr
    assert "camera 16x12, rectified images: camera_info's P; region 32x24 at (0, 0) binned " \
           "2x2 of the calibrated 32x24" in p.stdout
    cam = read_dataset(tmp_path / "ds").camera
    np.testing.assert_allclose(cam.K, [[19, 0, 8], [0, 19.5, 5.5], [0, 0, 1]], atol=1e-12)
    assert cam.dist.size == 0
    p = run("rmc-import", *common, "image_rectified=false", f"out={tmp_path / 'ds2'}",
            f"hydra.run.dir={tmp_path / 'r2'}")
    assert p.returncode == 0, p.stderr
    cam = read_dataset(tmp_path / "ds2").camera
    np.testing.assert_allclose(cam.K, [[10, 0, 3.5], [0, 10, 2.5], [0, 0, 1]], atol=1e-12)
    np.testing.assert_array_equal(cam.dist, [0.1, 0, 0, 0, 0])
    p = run("rmc-import", *common, "image_rectified=maybe", f"out={tmp_path / 'ds3'}",
            f"hydra.run.dir={tmp_path / 'r3'}")
    assert p.returncode == 2 and p.stderr.strip().splitlines() == [
        "rmc-import: error: image_rectified: expected auto, true or false, got 'maybe'"]
    for arg, message in (("image_bits=11", "image_bits: expected auto or one of 10, 12, 14, 16, "
                                            "got 11"),
                         ("time_offset_s=soon", "time_offset_s: expected a number of seconds or "
                                                "auto, got 'soon'"),
                         ("max_time_offset_s=0", "max_time_offset_s: expected a positive number, "
                                                 "got 0")):
        p = run("rmc-import", *common, arg, f"out={tmp_path / 'ds4'}",
                f"hydra.run.dir={tmp_path / 'r4'}")
        assert p.returncode == 2 and p.stderr.strip().splitlines() == [
            f"rmc-import: error: {message}"]


def test_import_eye_in_hand_writes_the_board_frame_model(tmp_path, wam):
    bag = _bag(tmp_path)
    p = run("rmc-import", f"bag={bag}", f"out={tmp_path / 'ds'}", "setup=eye_in_hand",
            "board.placement.position_base_m=[0.9,-0.2,0.2]",
            "board.placement.facing_base=[-1,0,1]", f"hydra.run.dir={tmp_path / 'run'}")
    assert p.returncode == 0, p.stderr
    ds = read_dataset(tmp_path / "ds")
    from rmc.nominal import BoardPlacement, nominal_model_eye_in_hand

    assert ds.setup == "eye_in_hand" and len(ds.poses) == 3
    expect = nominal_model_eye_in_hand(wam, BoardPlacement((0.9, -0.2, 0.2), (-1, 0, 1)),
                                       np.array([np.pi / 2, 0.05, 0.07, 0.0]))
    np.testing.assert_allclose(ds.nominal_dh.values, expect.values, atol=1e-15)


def test_import_of_a_bag_without_the_image_topic_is_one_line(tmp_path):
    bag = _bag(tmp_path, omit=("image",))
    p = run("rmc-import", f"bag={bag}", f"out={tmp_path / 'ds'}", "camera.position=[2,0.5,1.2]",
            "camera.look_at=[0,0.5,1.2]", "topics.image=/wrist/image",
            f"hydra.run.dir={tmp_path / 'run'}")
    assert p.returncode == 2
    assert p.stderr == (f"rmc-import: error: {bag}: topic /wrist/image (topics.image) is not in "
                        "the bag (it has /camera/camera_info, /joint_states)\n")


def test_the_interface_names_of_issue_10_compose():
    from hydra import compose, initialize_config_dir
    from omegaconf import OmegaConf

    from rmc import settings

    with initialize_config_dir(str(REPO / "configs"), version_base="1.3"):
        imp = compose("rmc_import", ["bag=b", "out=o", "camera.position=[2,0,1]",
                                     "camera.look_at=[0,0,1]", "topics.joints=/wam/joint_states",
                                     "settle_s=0.8", "board.mount=[90,0.03,-0.1,180]"])
        nom = compose("rmc_nominal", ["robot=wam", "camera.position=[2,0,1]",
                                      "camera.look_at=[0,0,1]", "out=o"])
    c = OmegaConf.to_container(imp, resolve=True)
    assert settings.bag_topics(c["topics"]).joints == "/wam/joint_states"
    assert settings.bag_topics(c["topics"]).camera_info == "/camera/camera_info"
    assert settings.joint_names(c) == tuple(f"wam_j{k}" for k in range(1, 8))
    assert settings.still_options(c).settle_s == 0.8
    np.testing.assert_allclose(settings.board_mount_row(c["board"]),
                               [np.pi / 2, 0.03, -0.1, np.pi])
    n = OmegaConf.to_container(nom, resolve=True)
    assert settings.board_mount_row(n["board"]) is None
    assert settings.optional_camera(n["camera"]) is None
    np.testing.assert_array_equal(settings.rig_placement(n["camera"]).position_base_m, [2, 0, 1])


def test_nominal_keeps_the_dataset_yaml_it_replaces(tmp_path):
    """Run again over a folder whose dataset.yaml the user edited: the edits are kept beside
    it (dataset.yaml.bak), and a run that writes the same text leaves no backup."""
    args = ("robot=wam", "camera.position=[2.0,0.5,1.2]", "camera.look_at=[0.0,0.5,1.2]",
            f"out={tmp_path / 'rig'}")
    assert run("rmc-nominal", *args, f"hydra.run.dir={tmp_path / 'r1'}").returncode == 0
    again = run("rmc-nominal", *args, f"hydra.run.dir={tmp_path / 'r2'}")
    assert again.returncode == 0 and not (tmp_path / "rig/dataset.yaml.bak").exists()
    edited = (tmp_path / "rig/dataset.yaml").read_text() + "validation_pose_ids: [3, 7]\n"
    (tmp_path / "rig/dataset.yaml").write_text(edited)
    p = run("rmc-nominal", *args, f"hydra.run.dir={tmp_path / 'r3'}")
    assert p.returncode == 0, p.stderr
    assert (tmp_path / "rig/dataset.yaml.bak").read_text() == edited
    assert "validation_pose_ids" not in (tmp_path / "rig/dataset.yaml").read_text()
    assert f"(the one it replaced is {tmp_path / 'rig/dataset.yaml.bak'})" in p.stdout
