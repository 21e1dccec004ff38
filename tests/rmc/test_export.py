import numpy as np
import pytest
import yaml

from conftest import random_q
from rmc.dh import DHTable, forward_kinematics
from rmc.export import (
    dh_to_urdf,
    matrix_from_rpy,
    rpy_from_matrix,
    urdf_forward_kinematics,
    write_dh_yaml,
)
from rmc.geometry import so3_exp, so3_log


def test_rpy_roundtrip_including_gimbal_lock():
    rng = np.random.default_rng(0)
    for R in list(so3_exp(rng.normal(size=(50, 3)))) + [matrix_from_rpy([0.3, np.pi / 2, 0.1])]:
        np.testing.assert_allclose(matrix_from_rpy(rpy_from_matrix(R)), R, atol=1e-12)


def test_urdf_reproduces_the_table(nominal, wam, tmp_path):
    rng = np.random.default_rng(1)
    dh = nominal + rng.normal(0, 0.01, 36)
    urdf = dh_to_urdf(dh, wam.joint_limits_rad, "wam_calibrated")
    q = random_q(wam, 20, rng)
    T = forward_kinematics(dh, q)
    for k in range(len(q)):
        np.testing.assert_allclose(urdf_forward_kinematics(urdf, q[k]), T[k], atol=1e-12)
    assert urdf.count('type="revolute"') == 7 and 'lower="-2.6"' in urdf
    write_dh_yaml(tmp_path / "dh.yaml", dh, wam.joint_limits_rad)
    d = yaml.safe_load((tmp_path / "dh.yaml").read_text())
    np.testing.assert_array_equal(np.array(d["dh"]), dh.values)
    assert d["parameters"]["3.d"] == dh["3.d"]


def test_yourdfpy_loads_the_urdf_with_the_calibrated_forward_kinematics(nominal, wam, tmp_path):
    """The exported robot.urdf through a tool users load it with (yourdfpy, a dev dependency):
    the board link in the root (camera) frame equals the table's forward kinematics."""
    yourdfpy = pytest.importorskip("yourdfpy")
    from rmc.export import write_urdf

    rng = np.random.default_rng(7)
    calibrated = nominal + rng.normal(0, 0.01, 36)
    # a mount whose fixed part is at URDF's gimbal lock (pitch -90 deg: rpy is not unique)
    locked = calibrated.values.copy()
    locked[7, 3], locked[8, 0], locked[8, 3] = np.pi / 2, np.pi / 2, 0.0
    for k, dh in enumerate((calibrated, DHTable(locked))):
        write_urdf(tmp_path / f"robot{k}.urdf", dh, wam.joint_limits_rad, "wam_calibrated")
        robot = yourdfpy.URDF.load(str(tmp_path / f"robot{k}.urdf"), build_scene_graph=True,
                                   load_meshes=False)
        assert robot.base_link == "camera"
        assert robot.actuated_joint_names == [f"joint{j}" for j in range(1, 8)]
        q = random_q(wam, 30, rng)
        T = forward_kinematics(dh, q)
        for i in range(len(q)):
            robot.update_cfg(dict(zip(robot.actuated_joint_names, q[i])))
            T_urdf = robot.get_transform("board", "camera")
            np.testing.assert_allclose(T_urdf[:3, 3], T[i, :3, 3], rtol=0, atol=1e-9)
            np.testing.assert_allclose(so3_log(T_urdf[:3, :3].T @ T[i, :3, :3]), 0, atol=1e-9)
