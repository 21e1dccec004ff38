"""Export a calibrated table: DH YAML and URDF (what ROS users load).

The URDF keeps the table's reference frame as its root link (``camera`` for eye-to-hand, so
it is the robot *as the camera sees it*; ``board`` for eye-in-hand, whose last link is then
the ``camera``; `rmc.setup`). Joint k turns about the z-axis of the frame before DH row k;
the fixed part of each row, ``Rz(theta0) Tz(d) Tx(a) Rx(alpha)``, is the origin of the next
joint.
"""

from __future__ import annotations

from pathlib import Path
from xml.sax.saxutils import quoteattr

import numpy as np

from .dataset import atomic_write_text, write_yaml
from .dh import COLS, N_JOINTS, PARAMETER_NAMES, ROWS, DHTable, dh_link


def rpy_from_matrix(R: np.ndarray) -> np.ndarray:
    """URDF roll-pitch-yaw (fixed axes; ``R = Rz(yaw) Ry(pitch) Rx(roll)``), rad."""
    pitch = np.arctan2(-R[2, 0], np.hypot(R[0, 0], R[1, 0]))
    if np.hypot(R[0, 0], R[1, 0]) < 1e-12:  # gimbal lock: put everything in yaw
        return np.array([0.0, pitch, np.arctan2(-R[0, 1], R[1, 1])])
    return np.array([np.arctan2(R[2, 1], R[2, 2]), pitch, np.arctan2(R[1, 0], R[0, 0])])


def matrix_from_rpy(rpy: np.ndarray) -> np.ndarray:
    r, p, y = rpy
    cr, sr, cp, sp, cy, sy = np.cos(r), np.sin(r), np.cos(p), np.sin(p), np.cos(y), np.sin(y)
    return np.array([[cy * cp, cy * sp * sr - sy * cr, cy * sp * cr + sy * sr],
                     [sy * cp, sy * sp * sr + cy * cr, sy * sp * cr - cy * sr],
                     [-sp, cp * sr, cp * cr]])


def _origin(T: np.ndarray) -> str:
    xyz = " ".join(f"{float(v)!r}" for v in T[:3, 3])
    rpy = " ".join(f"{float(v)!r}" for v in rpy_from_matrix(T[:3, :3]))
    return f'<origin xyz="{xyz}" rpy="{rpy}"/>'


def dh_to_urdf(dh: DHTable, joint_limits_rad: np.ndarray, name: str = "robot",
               frames: tuple[str, str] = ("camera", "board")) -> str:
    """URDF text of the chain camera -> b -> joints 1..7 -> board.

    Parameters
    ----------
    dh : DHTable
    joint_limits_rad : array, shape (7, 2)
    name : str
    frames : (str, str)
        Names of the root link (the reference frame) and of the last one (the end of the
        chain): ``("board", "camera")`` for an eye-in-hand table.
    """
    root, end = frames
    fixed = [dh_link(*row) for row in dh.values]           # the q = 0 part of every row
    parts = [f"<robot name={quoteattr(name)}>", f'  <link name="{root}"/>',
             '  <link name="link0"/>',
             f'  <joint name="base_row" type="fixed"><parent link="{root}"/>'
             f'<child link="link0"/>{_origin(fixed[0])}</joint>']
    for k in range(1, N_JOINTS + 1):
        lo, hi = joint_limits_rad[k - 1]
        origin = np.eye(4) if k == 1 else fixed[k - 1]
        parts += [f'  <link name="link{k}"/>',
                  f'  <joint name="joint{k}" type="revolute"><parent link="link{k - 1}"/>'
                  f'<child link="link{k}"/>{_origin(origin)}<axis xyz="0 0 1"/>'
                  f'<limit lower="{float(lo)!r}" upper="{float(hi)!r}" effort="100" velocity="2"/>'
                  "</joint>"]
    parts += [f'  <link name="{end}"/>',
              f'  <joint name="{end}_mount" type="fixed"><parent link="link{N_JOINTS}"/>'
              f'<child link="{end}"/>{_origin(fixed[N_JOINTS] @ fixed[N_JOINTS + 1])}</joint>',
              "</robot>"]
    return "\n".join(parts) + "\n"


def urdf_forward_kinematics(urdf: str, q_rad: np.ndarray) -> np.ndarray:
    """Pose of the last link of a serial URDF chain at ``q_rad`` (7,), shape (4, 4).

    A small reader for tests and users without ROS: fixed and revolute joints, in file order.
    """
    import xml.etree.ElementTree as ET

    T = np.eye(4)
    k = 0
    for joint in ET.fromstring(urdf).iter("joint"):
        o = joint.find("origin")
        J = np.eye(4)
        J[:3, :3] = matrix_from_rpy(np.array(o.get("rpy").split(), dtype=float))
        J[:3, 3] = np.array(o.get("xyz").split(), dtype=float)
        T = T @ J
        if joint.get("type") == "revolute":
            axis = np.array(joint.find("axis").get("xyz").split(), dtype=float)
            assert np.allclose(axis, [0, 0, 1])
            T = T @ dh_link(q_rad[k], 0.0, 0.0, 0.0)
            k += 1
    return T


def write_dh_yaml(path: Path | str, dh: DHTable, joint_limits_rad: np.ndarray,
                  extra: dict | None = None) -> None:
    """The calibrated table as YAML: the 9x4 list plus a named mapping."""
    data = {"rows": list(ROWS), "columns": list(COLS), "units": "m, rad",
            "dh": dh.to_list(),
            "parameters": {n: float(v) for n, v in zip(PARAMETER_NAMES, dh.flat)},
            "joint_limits": np.asarray(joint_limits_rad, float).tolist()}
    data.update(extra or {})
    write_yaml(path, data)


def write_urdf(path: Path | str, dh: DHTable, joint_limits_rad: np.ndarray,
               name: str = "robot", frames: tuple[str, str] = ("camera", "board")) -> None:
    atomic_write_text(path, dh_to_urdf(dh, joint_limits_rad, name, frames))
