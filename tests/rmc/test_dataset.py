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
    write_measurements,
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


def _with_corners_and_covariance(root, T, ids):
    from rmc.dataset import Corners

    rng = np.random.default_rng(1)
    A = rng.normal(size=(3, 6, 6))
    cov = A @ A.transpose(0, 2, 1) * 1e-8 + np.eye(6) * 1e-9
    corners = Corners.from_views(ids[:3], [np.arange(54), np.array([0, 7, 9]), np.arange(12)],
                                 [rng.uniform(0, 950, (54, 2)), rng.uniform(0, 950, (3, 2)),
                                  rng.uniform(0, 950, (12, 2))])
    write_measurements(root / "measurements.csv",
                       Measurements(ids[:3], T[:3], np.full(3, 0.05), corners, cov))
    return corners, cov


def test_corners_and_covariance_roundtrip(written):
    root, q, T, ids = written
    corners, cov = _with_corners_and_covariance(root, T, ids)
    lines = (root / "corners.csv").read_text().splitlines()
    assert lines[0] == "pose_id,corner_id,u_px,v_px" and len(lines) == 1 + 54 + 3 + 12
    header = (root / "measurements.csv").read_text().splitlines()[0].split(",")
    assert header[8] == "cov_tx_tx" and header[9] == "cov_tx_ty" and header[-1] == "cov_rz_rz"
    assert len(header) == 8 + 21
    m = read_dataset(root).measurements
    np.testing.assert_array_equal(m.corners.pose_id, corners.pose_id)
    np.testing.assert_array_equal(m.corners.corner_id, corners.corner_id)
    np.testing.assert_array_equal(m.corners.uv_px, corners.uv_px)
    np.testing.assert_array_equal(m.covariance, cov)
    ci, uv = m.corners.of_pose(ids[1])
    np.testing.assert_array_equal(ci, [0, 7, 9])
    # both are optional: without corners.csv and the cov_ columns nothing is made up
    (root / "corners.csv").unlink()
    write_measurements(root / "measurements.csv", Measurements(ids[:3], T[:3]))
    m = read_dataset(root).measurements
    assert m.corners is None and m.covariance is None


@pytest.mark.parametrize("file, edit, message", [
    ("corners.csv", lambda L: L[:3] + [L[2]] + L[3:],
     "line 4: corner 1 of pose_id 3 repeats line 3"),
    ("corners.csv", lambda L: L + ["4,0,1.0,2.0"],
     "line 71: pose_id 4 has no measurement in measurements.csv"),
    ("corners.csv", lambda L: L[:1] + ["3,x,1.0,2.0"] + L[1:],
     "line 2: field 'corner_id': expected an integer"),
    ("corners.csv", lambda L: L[:1] + ["3,60,nan,2.0"] + L[1:],
     "line 2: field 'u_px': expected a finite number"),
    ("measurements.csv", lambda L: [",".join(r.split(",")[:-1]) for r in L],
     "line 1: missing column 'cov_rz_rz'"),
    ("measurements.csv", lambda L: L[:2] + [",".join(L[2].split(",")[:8] + ["-1"]
                                                     + L[2].split(",")[9:])] + L[3:],
     "line 3: field 'cov_tx_tx': expected a positive variance"),
])
def test_corners_and_covariance_errors_name_file_line_field(written, file, edit, message):
    root, q, T, ids = written
    _with_corners_and_covariance(root, T, ids)
    path = root / file
    path.write_text("\n".join(edit(path.read_text().splitlines())) + "\n")
    with pytest.raises(DatasetError) as e:
        read_dataset(root)
    assert str(e.value).startswith(str(path)) and message in str(e.value)


@pytest.mark.parametrize("file, old, new, message", [
    ("measurements.csv", "reproj_rms_px", "reproj_rms",
     "line 1: column 'reproj_rms' is not one rmc reads; did you mean 'reproj_rms_px'?"),
    ("poses.csv", "image", "images", "line 1: column 'images' is not one rmc reads; did you "
     "mean 'image'?"),
])
def test_a_column_that_nearly_spells_one_rmc_reads_is_refused(written, file, old, new,
                                                              message):
    """Its values would be ignored without a word (the reprojection RMS, the images)."""
    root = written[0]
    path = root / file
    lines = path.read_text().splitlines()
    header = lines[0].split(",")
    lines[0] = ",".join(new if h == old else h for h in header)
    path.write_text("\n".join(lines) + "\n")
    with pytest.raises(DatasetError) as e:
        read_dataset(root)
    assert str(e.value) == f"{path}: {message}"


def test_columns_of_the_users_own_are_left_alone(written):
    root = written[0]
    path = root / "poses.csv"
    lines = path.read_text().splitlines()
    path.write_text("\n".join([lines[0] + ",note"] + [r + ",moved by hand" for r in lines[1:]])
                    + "\n")
    assert len(read_dataset(root).poses) == 6


@pytest.mark.parametrize("file, edit, message", [
    ("dataset.yaml", lambda b: b + "# r\xe9glage cam\xe9ra\n".encode("latin-1"),
     "line {last}: not UTF-8 text (byte 0xe9); save the file as UTF-8"),
    ("poses.csv", lambda b: b.replace(b"q1", "q1\xe9".encode("latin-1"), 1),
     "line 1: not UTF-8 text (byte 0xe9); save the file as UTF-8"),
    ("dataset.yaml", lambda b: b + b"setup: eye_to_hand\nsetup: eye_in_hand\n",
     "line {last}: key 'setup' appears twice"),
])
def test_latin1_bytes_and_repeated_yaml_keys_name_the_line(written, file, edit, message):
    """A file saved in another encoding was one word ("utf-8"); a key given twice in
    dataset.yaml was taken silently, the last one winning."""
    root = written[0]
    path = root / file
    path.write_bytes(edit(path.read_bytes()))
    last = path.read_bytes().count(b"\n")
    with pytest.raises(DatasetError) as e:
        read_dataset(root)
    assert str(e.value) == f"{path}: " + message.format(last=last)


def test_a_dh_length_in_millimetres_is_refused(written, nominal):
    """A board mount written in mm ([.., 35, -140, ..]) went through and ended in the
    identifier as "Matrix is not positive definite"."""
    root = written[0]
    meta = yaml.safe_load((root / "dataset.yaml").read_text())
    meta["nominal_dh"][8][2] = -140.0
    (root / "dataset.yaml").write_text(yaml.safe_dump(meta))
    with pytest.raises(DatasetError) as e:
        read_dataset(root)
    assert str(e.value) == (f"{root / 'dataset.yaml'}: field 'nominal_dh' [8][2]: a = -140 m "
                            "(millimetres? the lengths are in m)")


def test_a_board_behind_the_camera_is_refused(written):
    """The camera's pose in the board frame written in place of the board's in the camera
    frame put every board behind the camera and ended in "the fit stopped on diverging"."""
    root = written[0]
    path = root / "measurements.csv"
    lines = path.read_text().splitlines()
    head = lines[0].split(",")
    k = head.index("tz")
    for i in (2, 4):
        f = lines[i].split(",")
        f[k] = str(-abs(float(f[k])))
        lines[i] = ",".join(f)
    path.write_text("\n".join(lines) + "\n")
    with pytest.raises(DatasetError) as e:
        read_dataset(root)
    assert str(e.value).startswith(f"{path}: line 3: field 'tz': -")
    assert str(e.value).endswith(" m puts the board at or behind the camera (2 of 5 rows); "
                                 "measurements.csv holds the board in the camera frame (the "
                                 "camera in the board frame instead?)")


@pytest.mark.parametrize("name, message", [
    ("DICT_4x4_50", "'DICT_4x4_50' is not an OpenCV predefined dictionary; did you mean "
     "'DICT_4X4_50'?"),
    ("APRILTAG", "'APRILTAG' is not an OpenCV predefined dictionary (one of DICT_4X4_50, "
     "DICT_4X4_100, DICT_4X4_250, DICT_4X4_1000, ...)"),
])
def test_a_misspelt_charuco_dictionary_names_the_field_when_read(written, name, message):
    """It was found only when the first view was measured, without the file or the field."""
    root = written[0]
    meta = yaml.safe_load((root / "dataset.yaml").read_text())
    meta["board"] = {"type": "charuco", "squares": [12, 9], "square_m": 0.03, "marker_m": 0.022,
                     "dictionary": name}
    (root / "dataset.yaml").write_text(yaml.safe_dump(meta))
    with pytest.raises(DatasetError) as e:
        read_dataset(root)
    assert str(e.value) == f"{root / 'dataset.yaml'}: field 'board.dictionary': {message}"


def test_a_ceiling_camera_looking_nearly_straight_down_is_read(tmp_path, wam):
    """Its base row's d runs to 120 m (the common normal of two nearly parallel axes) and row
    1's takes it back: the arm's base stays 2 m from the camera, which the length check
    bounds instead of each d (a review found the first version refusing this rig)."""
    from rmc.nominal import RigPlacement, nominal_model

    nominal = nominal_model(wam, RigPlacement((0.6, 0.3, 2.5), (0.59, 0.3, 0.5)))
    assert nominal.values[0, 1] > 100 and abs(nominal.values[1, 1]) > 100
    write_dataset(tmp_path, nominal_dh=nominal, joint_limits_rad=wam.joint_limits_rad,
                  poses=Poses(np.arange(2), np.zeros((2, 7))))
    np.testing.assert_array_equal(read_dataset(tmp_path).nominal_dh.values, nominal.values)


def test_yaml_merge_keys_still_read_and_a_list_as_a_key_is_one_line(tmp_path):
    """The loader that refuses repeated keys kept YAML's merge key (``<<: *base``) and a
    list used as a key to one line (a review found both broken in its first version)."""
    from rmc.dataset import _load_yaml

    f = tmp_path / "a.yaml"
    f.write_text("base: &b {x: 1}\nother:\n  <<: *b\n  y: 2\n")
    assert _load_yaml(f) == {"base": {"x": 1}, "other": {"x": 1, "y": 2}}
    f.write_text("? [1, 2]\n: 3\n")
    with pytest.raises(DatasetError) as e:
        _load_yaml(f)
    assert str(e.value) == f"{f}: line 1: found unhashable key"
