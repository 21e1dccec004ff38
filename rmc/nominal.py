"""The nominal model of a real rig from a rough camera placement (docs/method.md §1).

A user measures, in the robot's base-plate frame (metres; z up along joint 1), where the
camera is (``position_base_m``) and a point it looks at (``look_at_base_m``). With OpenCV's
camera convention (z forward, y down, x to the right of the view, the image's "up" as close
to the base z-axis as the view allows) this fixes

    T_base_cam = look_at(position, look_at, up)           (rmc.geometry.look_at)
    T_cam_base = T_base_cam^-1

and the nominal camera-frame table is `rmc.robot.nominal_table` of the robot with row ``n``
(the board mount) optionally replaced: ``FK(nominal; q) = T_cam_base . FK_base(q)`` exactly.

A tape measure is enough: rows ``b`` and ``1`` (the camera placement) are identified from
the data, the base translation is invisible to relative errors anyway, and the nominal
model only has to be close enough for the Gauss-Newton start and the corner order.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .dh import DHTable
from .geometry import invert, look_at
from .robot import RobotSpec, nominal_table


@dataclass(frozen=True)
class RigPlacement:
    """Where the camera stands, in the robot's base-plate frame.

    Attributes
    ----------
    position_base_m : array, shape (3,)
        The camera's optical centre, m.
    look_at_base_m : array, shape (3,)
        A point on the camera's optical axis, m (e.g. the middle of the workspace).
    up_base : array, shape (3,)
        The direction that appears "up" in the image (default the base z-axis).
    """

    position_base_m: np.ndarray
    look_at_base_m: np.ndarray
    up_base: np.ndarray = (0.0, 0.0, 1.0)

    def __post_init__(self) -> None:
        for name in ("position_base_m", "look_at_base_m", "up_base"):
            v = np.array(getattr(self, name), dtype=float)
            if v.shape != (3,) or not np.all(np.isfinite(v)):
                raise ValueError(f"camera placement {name}: expected 3 finite numbers")
            v.setflags(write=False)
            object.__setattr__(self, name, v)
        if np.linalg.norm(self.look_at_base_m - self.position_base_m) < 1e-6:
            raise ValueError("camera placement: look_at must differ from the camera position")

    def T_base_cam(self) -> np.ndarray:
        """Pose of the camera (OpenCV axes) in the base frame, shape (4, 4)."""
        return look_at(self.position_base_m, self.look_at_base_m, self.up_base)

    def T_cam_base(self) -> np.ndarray:
        """Pose of the base plate in the camera frame, shape (4, 4)."""
        return invert(self.T_base_cam())

    def to_mapping(self) -> dict:
        """The ``camera_placement`` entry of dataset.yaml (base frame, m)."""
        return {"position_base_m": self.position_base_m.tolist(),
                "look_at_base_m": self.look_at_base_m.tolist(),
                "up_base": self.up_base.tolist()}


def nominal_model(robot: RobotSpec, placement: RigPlacement,
                  mount_row: np.ndarray | None = None) -> DHTable:
    """The nominal 9x4 table in the camera frame of a rig placed as ``placement``.

    Parameters
    ----------
    robot : RobotSpec
    placement : RigPlacement
    mount_row : array, shape (4,), optional
        Row ``n`` (flange to board: theta rad, d m, a m, alpha rad); default the robot's.

    Returns
    -------
    DHTable
        ``forward_kinematics(table, q) == placement.T_cam_base() @ robot'.base_fk(q)``, with
        ``robot'`` the robot carrying ``mount_row``.
    """
    if mount_row is not None:
        robot = RobotSpec(robot.name, robot.joint_rows, np.asarray(mount_row, dtype=float),
                          robot.joint_limits_rad, robot.link_radius_m)
    return nominal_table(robot, placement.T_cam_base())


__all__ = ["RigPlacement", "nominal_model"]
