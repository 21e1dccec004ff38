"""A real rig's path on simulated ground truth (slow): a simulated run recorded as a ROS 2 bag
and imported, and a nominal model from a tape-measure-rough placement. Both must calibrate as
well as the simulated dataset they came from."""

import shutil
import subprocess
import sys
from pathlib import Path

import cv2
import numpy as np
import pytest
import yaml
from hydra import compose, initialize_config_dir
from omegaconf import OmegaConf

from conftest import CONFIGS, REPO, load_config
from rmc.apps.identify import identify_folder
from rmc.dataset import read_dataset
from rmc.settings import identify_options
from rmc.still import StillOptions

pytestmark = pytest.mark.slow
BIN = Path(sys.executable).parent
N_POSES = 24
HOLDOUT_EVERY = 3  # 16 calibration poses, 8 held out
CAMERA = load_config("camera/default.yaml")


@pytest.fixture(scope="module")
def simulated(tmp_path_factory) -> Path:
    run = tmp_path_factory.mktemp("sim")
    p = subprocess.run([str(BIN / "rmc-simulate"), f"poses.count={N_POSES}", "seed=5",
                        "progress=false", f"hydra.run.dir={run}"], cwd=REPO,
                       capture_output=True, text=True, timeout=600)
    assert p.returncode == 0, p.stderr
    return run / "dataset"


def held_out_error(folder: Path) -> tuple[float, float]:
    """Held-out relative RMS after identification: position mm, orientation deg."""
    with initialize_config_dir(str(CONFIGS), version_base="1.3"):
        cfg = compose("rmc_identify", ["dataset=x"])
    options = identify_options(OmegaConf.to_container(cfg, resolve=True))
    out = folder.parent / f"{folder.name}-identified"  # beside the dataset, in pytest's tmp
    res, rejections, _ = identify_folder(folder, options, out, HOLDOUT_EVERY, progress=False)
    assert rejections == [] and res.identification.rank == 31
    v = res.validation.validation_after
    return v.relative_position_mm, v.relative_orientation_deg


@pytest.fixture(scope="module")
def simulated_error(simulated) -> tuple[float, float]:
    return held_out_error(simulated)


@pytest.mark.parametrize("clock_s", [0.0, 0.45])
def test_a_ros2_bag_of_a_simulated_run_calibrates_as_well_as_the_run(simulated, simulated_error,
                                                                     tmp_path, clock_s):
    """The bag's images stamped by the joints' clock, and by a camera clock 0.45 s ahead (0.6 s
    stops: the middle image would be taken 0.15 s before its stop began); the second is
    imported with time_offset_s=auto, which the images' motion must estimate."""
    pytest.importorskip("rosbags")
    from bagfiles import stop_and_go, write_bag

    ds = read_dataset(simulated)
    images = [cv2.imread(str(simulated / p), cv2.IMREAD_UNCHANGED) for p in ds.poses.image]
    # 100 Hz joint states with encoder noise, moving 0.4 s between 0.6 s stops; 10 Hz images
    # (while moving: a view sliding by 20 px a frame, which would spoil any pose it was taken
    # for)
    rec = stop_and_go(ds.poses.q_rad, still_s=0.6, move_s=0.4, noise_rad=5e-5,
                      rng=np.random.default_rng(0))
    bag = write_bag(tmp_path / "bag", "db3", rec, still_image=lambda k: images[k],
                    moving_image=lambda t: np.roll(images[-1], 40 + int(200 * t), axis=1),
                    K=ds.camera.K, dist=ds.camera.dist, encoding="mono8",
                    image_clock_offset_s=clock_s)
    p = subprocess.run([str(BIN / "rmc-import"), f"bag={bag}", f"out={tmp_path / 'imported'}",
                        "settle_s=0.4", f"time_offset_s={'auto' if clock_s else 0}",
                        f"camera.position={CAMERA['position_base_m']}",
                        f"camera.look_at={CAMERA['target_base_m']}",
                        f"hydra.run.dir={tmp_path / 'run'}"], cwd=REPO, capture_output=True,
                       text=True, timeout=600)
    assert p.returncode == 0, p.stderr
    meta = yaml.safe_load((tmp_path / "imported/dataset.yaml").read_text())["time_offset_s"]
    assert meta["trusted"] and abs(meta["estimated"] + clock_s) <= 0.025, meta
    imported = read_dataset(tmp_path / "imported")
    assert len(imported.poses) == N_POSES
    np.testing.assert_allclose(imported.poses.q_rad, ds.poses.q_rad, atol=3e-5)
    np.testing.assert_allclose(imported.nominal_dh.values, ds.nominal_dh.values, atol=1e-12)
    pos, ang = held_out_error(tmp_path / "imported")
    print(f"held-out relative RMS: simulated {simulated_error[0]:.4f} mm "
          f"{simulated_error[1]:.4f} deg, imported from the bag {pos:.4f} mm {ang:.4f} deg")
    assert pos <= 1.1 * simulated_error[0] and ang <= 1.1 * simulated_error[1]


def test_a_wrist_camera_bag_of_a_simulated_run_calibrates_as_well_as_the_run(tmp_path):
    """Eye-in-hand through the real rig's path: a simulated wrist-camera run recorded as a bag,
    imported with setup=eye_in_hand and the board's placement as a user would give it; the
    nominal model is the run's, and the dataset calibrates as well as the run's."""
    pytest.importorskip("rosbags")
    from bagfiles import stop_and_go, write_bag

    run = tmp_path / "sim"
    p = subprocess.run([str(BIN / "rmc-simulate"), "setup=eye_in_hand", f"poses.count={N_POSES}",
                        "seed=5", "progress=false", f"hydra.run.dir={run}"], cwd=REPO,
                       capture_output=True, text=True, timeout=600)
    assert p.returncode == 0, p.stderr
    ds = read_dataset(run / "dataset")
    assert ds.setup == "eye_in_hand"
    images = [cv2.imread(str(run / "dataset" / p), cv2.IMREAD_UNCHANGED) for p in ds.poses.image]
    rec = stop_and_go(ds.poses.q_rad, still_s=0.6, move_s=0.4, noise_rad=5e-5,
                      rng=np.random.default_rng(0))
    bag = write_bag(tmp_path / "bag", "db3", rec, still_image=lambda k: images[k],
                    moving_image=lambda t: np.roll(images[-1], 40 + int(200 * t), axis=1),
                    K=ds.camera.K, dist=ds.camera.dist, encoding="mono8")
    setup = load_config("setup/eye_in_hand.yaml")
    placement = setup["board"]["placement"]
    p = subprocess.run([str(BIN / "rmc-import"), f"bag={bag}", f"out={tmp_path / 'imported'}",
                        "settle_s=0.4", "setup=eye_in_hand",
                        f"board.placement.position_base_m={placement['position_base_m']}",
                        f"board.placement.facing_base={placement['facing_base']}",
                        f"camera.mount={setup['camera']['mount']}",
                        f"hydra.run.dir={tmp_path / 'run'}"], cwd=REPO, capture_output=True,
                       text=True, timeout=600)
    assert p.returncode == 0, p.stderr
    imported = read_dataset(tmp_path / "imported")
    assert imported.setup == "eye_in_hand" and len(imported.poses) == N_POSES
    np.testing.assert_allclose(imported.poses.q_rad, ds.poses.q_rad, atol=3e-5)
    np.testing.assert_allclose(imported.nominal_dh.values, ds.nominal_dh.values, atol=1e-12)
    simulated_error = held_out_error(run / "dataset")
    pos, ang = held_out_error(tmp_path / "imported")
    print(f"held-out relative RMS: simulated {simulated_error[0]:.4f} mm "
          f"{simulated_error[1]:.4f} deg, imported from the bag {pos:.4f} mm {ang:.4f} deg")
    assert pos <= 1.1 * simulated_error[0] and ang <= 1.1 * simulated_error[1]


def _as_fisheye(img: np.ndarray, K: np.ndarray, K_fish: np.ndarray, D_fish: np.ndarray
                ) -> np.ndarray:
    """A pinhole view (camera K) as an equidistant lens (K_fish, D_fish) of the same size
    would have seen it: each fisheye pixel's ray, looked up in the pinhole view (Lanczos)."""
    h, w = img.shape[:2]
    u, v = np.meshgrid(np.arange(w, dtype=np.float64), np.arange(h, dtype=np.float64))
    pts = np.stack([u.ravel(), v.ravel()], axis=-1).reshape(-1, 1, 2)
    crit = (cv2.TERM_CRITERIA_COUNT | cv2.TERM_CRITERIA_EPS, 50, 1e-12)
    src = cv2.fisheye.undistortPoints(pts, K_fish, D_fish, R=np.eye(3), P=K, criteria=crit)
    src = src.reshape(h, w, 2).astype(np.float32)
    return cv2.remap(img, src[..., 0], src[..., 1], cv2.INTER_LANCZOS4,
                     borderMode=cv2.BORDER_CONSTANT, borderValue=0)


def test_a_fisheye_bag_of_a_simulated_run_calibrates_as_well_as_the_run(simulated,
                                                                        simulated_error,
                                                                        tmp_path):
    """The run's views as a fisheye (equidistant) camera saw them (one resampling), camera_info
    with that lens and P = the run's pinhole: the import keeps the raw images and the lens,
    and the dataset calibrates as well as the run's."""
    pytest.importorskip("rosbags")
    from bagfiles import stop_and_go, write_bag

    ds = read_dataset(simulated)
    K = ds.camera.K
    assert ds.camera.dist.size == 0 or not np.any(ds.camera.dist)
    K_fish = K.copy()
    D_fish = np.array([0.02, -0.005, 0.001, 0.0])
    images = [_as_fisheye(cv2.imread(str(simulated / p), cv2.IMREAD_UNCHANGED), K, K_fish,
                          D_fish) for p in ds.poses.image]
    rec = stop_and_go(ds.poses.q_rad, still_s=0.6, move_s=0.4, noise_rad=5e-5,
                      rng=np.random.default_rng(0))
    bag = write_bag(tmp_path / "bag", "db3", rec, still_image=lambda k: images[k],
                    moving_image=lambda t: np.roll(images[-1], 40 + int(200 * t), axis=1),
                    K=K_fish, dist=D_fish, encoding="mono8",
                    camera_info={"distortion_model": "equidistant",
                                 "P": np.hstack([K, np.zeros((3, 1))])})
    p = subprocess.run([str(BIN / "rmc-import"), f"bag={bag}", f"out={tmp_path / 'imported'}",
                        "settle_s=0.4", f"camera.position={CAMERA['position_base_m']}",
                        f"camera.look_at={CAMERA['target_base_m']}",
                        f"hydra.run.dir={tmp_path / 'run'}"], cwd=REPO, capture_output=True,
                       text=True, timeout=600)
    assert p.returncode == 0, p.stderr
    assert "raw images: camera_info's K and D (equidistant)" in p.stdout
    imported = read_dataset(tmp_path / "imported")
    np.testing.assert_array_equal(imported.camera.K, K_fish)
    np.testing.assert_array_equal(imported.camera.dist, D_fish)
    assert imported.camera.equidistant and len(imported.poses) == N_POSES
    pos, ang = held_out_error(tmp_path / "imported")
    print(f"held-out relative RMS: simulated {simulated_error[0]:.4f} mm "
          f"{simulated_error[1]:.4f} deg, through a fisheye bag {pos:.4f} mm {ang:.4f} deg")
    assert pos <= 1.1 * simulated_error[0] and ang <= 1.1 * simulated_error[1]


def test_the_camera_clock_is_found_from_rendered_motion(tmp_path):
    """A bag whose every frame is rendered: at the stops the true robot's view with fresh
    image noise (1 grey level) in each frame, in between the arm rendered where it moves
    (10 Hz), and the camera clock 0.45 s ahead of the joints' (0.6 s stops). The default
    import is refused, and time_offset_s=auto finds the offset to a quarter of the frame
    interval and gives every pose a frame of its own stop."""
    pytest.importorskip("rosbags")
    from bagfiles import stop_and_go, write_bag

    from rmc.apps.calibrate import settings_from_config
    from rmc.bag import import_bag
    from rmc.exceptions import BagError
    from sim.config import CONFIG_DIR
    from sim.render import BoardRenderer
    from sim.scene import build_scene_for
    from sim.simulate import simulate_dataset

    with initialize_config_dir(config_dir=str(CONFIG_DIR), version_base=None):
        s = settings_from_config(compose("rmc_calibrate", overrides=["seed=3",
                                                                    "experiment=smoke"]))
    n = 8
    sim = simulate_dataset(s.robot, s.placement, s.camera, s.board, s.plate, s.noise, s.errors,
                           s.seed, n, view_limits=s.view_limits, render=False,
                           render_spec=s.render)
    rec = stop_and_go(np.asarray(sim.q_actual_rad), still_s=0.6, move_s=0.4)
    scene = build_scene_for(sim.setup, sim.true_dh, s.robot, s.camera, s.board, s.plate,
                            s.render)
    rng = np.random.default_rng(0)

    def noisy(img):
        return np.clip(img + rng.normal(0.0, 1.0, img.shape), 0, 255).astype(np.uint8)

    with BoardRenderer(scene) as renderer:
        stops = [renderer.render(q) for q in sim.q_actual_rad]

        def moving(t):
            q = np.array([np.interp(t, rec.t_s, rec.q_rad[:, j]) for j in range(7)])
            return noisy(renderer.render(q))

        bag = write_bag(tmp_path / "bag", "db3", rec, still_image=lambda k: noisy(stops[k]),
                        moving_image=moving, K=s.camera.K, encoding="mono8",
                        image_clock_offset_s=0.45)
    args = dict(joint_names=tuple(f"wam_j{k}" for k in range(1, 8)),
                nominal_dh=sim.nominal_dh, joint_limits_rad=s.robot.joint_limits_rad,
                board=s.board, still=StillOptions(settle_s=0.4))
    with pytest.raises(BagError, match="the images' clock looks -0.4"):
        import_bag(bag, tmp_path / "refused", **args)
    res = import_bag(bag, tmp_path / "ds", time_offset_s=None, **args)
    print(res.time_offset)
    assert res.time_offset.trusted and abs(res.time_offset_s + 0.45) <= 0.025
    assert len(res.poses) == n
    for k, name in enumerate(res.poses.image):
        got = cv2.imread(str(tmp_path / "ds" / name), cv2.IMREAD_UNCHANGED).astype(float)
        off = [np.mean(np.abs(got - stop)) for stop in stops]
        assert int(np.argmin(off)) == k and off[k] < 1.0, off  # its stop's view, noise apart


def _rough(position: np.ndarray, look_at: np.ndarray, offset_m: float, angle_deg: float):
    """A placement off by ``offset_m`` in position and ``angle_deg`` in viewing direction."""
    view = look_at - position
    side = np.cross(view, [0.0, 0.0, 1.0])
    side /= np.linalg.norm(side)
    shift = np.array([1.0, -1.0, 1.0]) / np.sqrt(3) * offset_m
    turn = side * np.linalg.norm(view) * np.tan(np.deg2rad(angle_deg))
    return position + shift, look_at + shift + turn


def _nominal(folder: Path, ds, tmp_path: Path, *placement: str):
    """``rmc-nominal`` of the rough ``placement`` overrides (and ``ds``'s camera) into
    ``folder``; the dataset read back."""
    c = ds.camera
    p = subprocess.run([str(BIN / "rmc-nominal"), "robot=wam", *placement,
                        f"camera.K={c.K.tolist()}", f"camera.width={c.width}",
                        f"camera.height={c.height}", f"camera.dist={c.dist.tolist()}",
                        f"out={folder}", f"hydra.run.dir={tmp_path / 'run'}"], cwd=REPO,
                       capture_output=True, text=True, timeout=120)
    assert p.returncode == 0, p.stderr
    return read_dataset(folder)


def test_a_tape_measure_placement_calibrates_to_the_same_held_out_error(simulated,
                                                                       simulated_error, tmp_path):
    ds = read_dataset(simulated)
    folder = tmp_path / "rough"
    shutil.copytree(simulated, folder)
    (folder / "truth.yaml").unlink()
    position, look_at = _rough(np.array(CAMERA["position_base_m"]),
                               np.array(CAMERA["target_base_m"]), 0.03, 2.0)
    rough = _nominal(folder, ds, tmp_path, f"camera.position={position.tolist()}",
                     f"camera.look_at={look_at.tolist()}")
    moved = rough.nominal_dh.values[:2] - ds.nominal_dh.values[:2]
    assert np.abs(moved).max() > 0.01  # rows b and 1 really differ
    meta = yaml.safe_load((folder / "dataset.yaml").read_text())
    assert meta["source"] == "rmc-nominal"
    pos, ang = held_out_error(folder)
    print(f"held-out relative RMS: exact placement {simulated_error[0]:.4f} mm "
          f"{simulated_error[1]:.4f} deg, 3 cm / 2 deg off {pos:.4f} mm {ang:.4f} deg")
    assert abs(pos / simulated_error[0] - 1) <= 0.1 and abs(ang / simulated_error[1] - 1) <= 0.1


# ----------------------------------------------------------------------------- wrist camera
EIH = load_config("setup/eye_in_hand.yaml")


@pytest.fixture(scope="module")
def simulated_eih(tmp_path_factory) -> Path:
    run = tmp_path_factory.mktemp("sim_eih")
    p = subprocess.run([str(BIN / "rmc-simulate"), "setup=eye_in_hand", f"poses.count={N_POSES}",
                        "seed=5", "progress=false", f"hydra.run.dir={run}"], cwd=REPO,
                       capture_output=True, text=True, timeout=600)
    assert p.returncode == 0, p.stderr
    return run / "dataset"


def test_a_wrist_cameras_rough_board_placement_calibrates_to_the_same_held_out_error(
        simulated_eih, tmp_path):
    """Eye-in-hand, the board's place measured 6 cm and 5 degrees off: every view is
    re-measured with that nominal prediction (on 40 such views 1.3 squares off in the image,
    median, at most 1.8; the rectified canvas's two squares of margin still hold the board in
    39 of them), none is lost, and the held-out error is the exact placement's within 10 %
    (here 1.06x: 0.131 against 0.123 mm)."""
    ds = read_dataset(simulated_eih)
    exact = held_out_error(simulated_eih)
    folder = tmp_path / "rough"
    shutil.copytree(simulated_eih, folder)
    (folder / "truth.yaml").unlink()
    placement = EIH["board"]["placement"]
    position = np.array(placement["position_base_m"]) + np.array([1.0, -1.0, 1.0]) / np.sqrt(3) \
        * 0.06
    facing = np.array(placement["facing_base"], dtype=float)
    facing /= np.linalg.norm(facing)
    a = np.deg2rad(5.0)
    facing = np.cos(a) * facing + np.sin(a) * np.array([0.0, 1.0, 0.0])
    rough = _nominal(folder, ds, tmp_path, "setup=eye_in_hand",
                     f"board.placement.position_base_m={position.tolist()}",
                     f"board.placement.facing_base={facing.tolist()}")
    assert rough.setup == "eye_in_hand"
    assert np.abs(rough.nominal_dh.values[0] - ds.nominal_dh.values[0]).max() > 0.02
    pos, ang = held_out_error(folder)   # no view rejected (held_out_error asserts it)
    print(f"held-out relative RMS: exact board placement {exact[0]:.4f} mm {exact[1]:.4f} deg, "
          f"6 cm / 5 deg off {pos:.4f} mm {ang:.4f} deg")
    assert abs(pos / exact[0] - 1) <= 0.1 and abs(ang / exact[1] - 1) <= 0.1
