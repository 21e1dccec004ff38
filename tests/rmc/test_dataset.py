import numpy as np
import pytest
import yaml

from conftest import random_q
from rmc.camera import BoardSpec, CameraIntrinsics
from rmc.dataset import (
    Measurements,
    Poses,
    Truth,
    atomic_write_text,
    read_dataset,
    read_truth,
    write_dataset,
    write_truth,
)
from rmc.dh import forward_kinematics
from rmc.exceptions import DatasetError


@pytest.fixture
def written(tmp_path, nominal, wam):
    rng = np.random.default_rng(0)
    q = random_q(wam, 6, rng)
    ids = np.array([3, 5, 7, 9, 11, 13])
    T = forward_kinematics(nominal, q)
    cam = CameraIntrinsics.from_fovy(1280, 960, 30.0)
    board = BoardSpec(9, 6, 0.035)
    meas = Measurements(ids[[0, 1, 3, 4, 5]], T[[0, 1, 3, 4, 5]], np.full(5, 0.05))
    images = tuple(f"images/{i:04d}.png" for i in ids)
    write_dataset(tmp_path, nominal_dh=nominal, joint_limits_rad=wam.joint_limits_rad,
                  poses=Poses(ids, q, images), camera=cam, board=board, measurements=meas)
    write_truth(tmp_path, Truth(nominal, np.arange(36) * 1e-4, {"pixel_sigma": 1.0}, ids, q, T))
    return tmp_path, q, T, ids


def test_roundtrip_is_exact(written, nominal, wam):
    root, q, T, ids = written
    ds = read_dataset(root)
    np.testing.assert_array_equal(ds.nominal_dh.values, nominal.values)
    np.testing.assert_array_equal(ds.poses.q_rad, q)            # repr() floats: bit-exact
    np.testing.assert_array_equal(ds.poses.pose_id, ids)
    assert ds.poses.image[2] == "images/0007.png"
    assert ds.camera.width == 1280 and ds.camera.K[0, 0] == pytest.approx(960 / 2 / np.tan(
        np.deg2rad(15)))
    assert (ds.board.cols, ds.board.rows, ds.board.square_m) == (9, 6, 0.035)
    pid, qp, Tp = ds.paired()
    np.testing.assert_array_equal(pid, [3, 5, 9, 11, 13])
    np.testing.assert_allclose(Tp, T[[0, 1, 3, 4, 5]], atol=1e-15)
    assert ds.unmeasured() == [7]
    truth = read_truth(root)
    np.testing.assert_allclose(truth.errors, np.arange(36) * 1e-4)
    np.testing.assert_allclose(truth.T_cam_board, T, atol=1e-15)


def test_camera_and_board_fields_are_validated(written):
    root = written[0]
    text = (root / "dataset.yaml").read_text()
    (root / "dataset.yaml").write_text(text.replace("cols: 9", "cols: 8"))
    with pytest.raises(DatasetError, match="dataset.yaml: field 'board': .*odd"):
        read_dataset(root)
    (root / "dataset.yaml").write_text(text.replace("width: 1280", "width: wide"))
    with pytest.raises(DatasetError, match="field 'camera.width': expected a number"):
        read_dataset(root)
    (root / "dataset.yaml").write_text("nominal_dh: [1, 2\n")
    with pytest.raises(DatasetError, match="dataset.yaml: line 2: not valid YAML"):
        read_dataset(root)


def test_image_paths_must_stay_inside_the_dataset(written):
    root = written[0]
    p = root / "poses.csv"
    p.write_text(p.read_text().replace("images/0007.png", "../elsewhere.png"))
    with pytest.raises(DatasetError, match="poses.csv: line 4: field 'image'"):
        read_dataset(root)


def test_atomic_write_leaves_no_partial_file(tmp_path, monkeypatch):
    target = tmp_path / "x.txt"
    atomic_write_text(target, "old")

    def boom(*a, **k):
        raise OSError("disk full")

    monkeypatch.setattr("os.replace", boom)
    with pytest.raises(OSError):
        atomic_write_text(target, "new")
    assert target.read_text() == "old"
    assert [f.name for f in tmp_path.iterdir()] == ["x.txt"]


def test_joint_torques_roundtrip_and_are_checked(tmp_path, nominal, wam):
    rng = np.random.default_rng(1)
    q = random_q(wam, 3, rng)
    ids = np.array([0, 1, 2])
    tau = rng.normal(0.0, 10.0, (3, 7))
    write_dataset(tmp_path, nominal_dh=nominal, joint_limits_rad=wam.joint_limits_rad,
                  poses=Poses(ids, q, None, tau))
    p = tmp_path / "poses.csv"
    assert p.read_text().splitlines()[0].endswith(",q7,tau1,tau2,tau3,tau4,tau5,tau6,tau7")
    np.testing.assert_array_equal(read_dataset(tmp_path).poses.tau_Nm, tau)  # bit-exact
    text = p.read_text()
    p.write_text(text.replace(repr(float(tau[1, 4])), "heavy"))
    with pytest.raises(DatasetError, match="poses.csv: line 3: field 'tau5': expected a number"):
        read_dataset(tmp_path)
    lines = [",".join(row.split(",")[:-1]) for row in text.splitlines()]  # drop tau7
    p.write_text("\n".join(lines) + "\n")
    with pytest.raises(DatasetError, match="poses.csv: line 1: missing column 'tau7'"):
        read_dataset(tmp_path)
    write_dataset(tmp_path, nominal_dh=nominal, joint_limits_rad=wam.joint_limits_rad,
                  poses=Poses(ids, q))
    assert read_dataset(tmp_path).poses.tau_Nm is None


def test_truth_records_link_angles_and_gravity_torques(tmp_path, nominal, wam):
    q = random_q(wam, 2, np.random.default_rng(2))
    T = forward_kinematics(nominal, q)
    tau = np.arange(14.0).reshape(2, 7)
    write_truth(tmp_path, Truth(nominal, np.zeros(36), {}, np.array([4, 5]), q, T, tau_g_Nm=tau))
    truth = read_truth(tmp_path)
    np.testing.assert_array_equal(truth.tau_g_Nm, tau)
    poses = yaml.safe_load((tmp_path / "truth.yaml").read_text())["poses"]
    assert poses[1]["q_link"] == q[1].tolist() and poses[1]["tau_g"] == tau[1].tolist()
