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

Eye-in-hand (`rmc.setup`): the camera rides on the flange (row ``n``, the camera mount) and
the board stands still. The user measures the board in the base frame: its origin
(``position_base_m``, the target's object-point origin), the direction its printed face
looks (``facing_base``: the board's -z axis) and roughly the direction of its x-axis
(``x_axis_base``, made orthogonal). With

    T_base_board = [x, z × x, z ; position],   z = -facing / |facing|

the table is `rmc.robot.nominal_table_eye_in_hand`: the board's z-axis takes the camera
z-axis's role in the common-normal rule, so the board must not lie flat (its z-axis parallel
to joint 1): tilt it, e.g. on a wedge.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .dh import DHTable
from .geometry import invert, look_at
from .robot import RobotSpec, nominal_table, nominal_table_eye_in_hand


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


def board_frame(position_base_m: np.ndarray, facing_base: np.ndarray,
                x_axis_base: np.ndarray | None = None) -> np.ndarray:
    """The board pose in the base frame from its origin, facing and rough x direction.

    Parameters
    ----------
    position_base_m : array, shape (3,)
        The board frame's origin, m.
    facing_base : array, shape (3,)
        The direction the printed face looks (the board's -z axis), any length.
    x_axis_base : array, shape (3,), optional
        Roughly the board's x-axis (the columns); its part along the normal is removed.
        Default: horizontal, ``base_z × facing``: a viewer in front of the board sees its x
        to the right and its y downwards, as in an image.

    Returns
    -------
    T_base_board : array, shape (4, 4)
    """
    z = -np.asarray(facing_base, dtype=float)
    z = z / np.linalg.norm(z)
    hint = np.cross((0.0, 0.0, 1.0), -z) if x_axis_base is None else \
        np.asarray(x_axis_base, dtype=float)
    x = hint - (hint @ z) * z
    if np.linalg.norm(x) < 1e-9 * max(np.linalg.norm(hint), 1.0):
        raise ValueError("board placement: the x-axis direction is parallel to the facing "
                         "direction (give another x_axis_base)")
    x = x / np.linalg.norm(x)
    T = np.eye(4)
    T[:3, :3] = np.stack([x, np.cross(z, x), z], axis=1)
    T[:3, 3] = position_base_m
    return T


@dataclass(frozen=True)
class BoardPlacement:
    """Where the board stands (eye-in-hand), in the robot's base-plate frame.

    Attributes
    ----------
    position_base_m : array, shape (3,)
        The board frame's origin (a chessboard's first inner corner), m.
    facing_base : array, shape (3,)
        The direction its printed face looks (towards where the camera will be).
    x_axis_base : array, shape (3,), optional
        Roughly the board's x-axis; None: horizontal (`board_frame`).
    """

    position_base_m: np.ndarray
    facing_base: np.ndarray
    x_axis_base: np.ndarray | None = None

    def __post_init__(self) -> None:
        for name in ("position_base_m", "facing_base", "x_axis_base"):
            if name == "x_axis_base" and self.x_axis_base is None:
                continue
            v = np.array(getattr(self, name), dtype=float)
            if v.shape != (3,) or not np.all(np.isfinite(v)):
                raise ValueError(f"board placement {name}: expected 3 finite numbers")
            v.setflags(write=False)
            object.__setattr__(self, name, v)
        if np.linalg.norm(self.facing_base) < 1e-9:
            raise ValueError("board placement facing_base: expected a non-zero direction")
        board_frame(self.position_base_m, self.facing_base, self.x_axis_base)  # checks x

    def T_base_board(self) -> np.ndarray:
        """Pose of the board in the base frame, shape (4, 4)."""
        return board_frame(self.position_base_m, self.facing_base, self.x_axis_base)

    def T_board_base(self) -> np.ndarray:
        """Pose of the base plate in the board frame, shape (4, 4)."""
        return invert(self.T_base_board())

    def to_mapping(self) -> dict:
        """The ``board_placement`` entry of dataset.yaml (base frame, m)."""
        out = {"position_base_m": self.position_base_m.tolist(),
               "facing_base": self.facing_base.tolist()}
        if self.x_axis_base is not None:
            out["x_axis_base"] = self.x_axis_base.tolist()
        return out


def nominal_model_eye_in_hand(robot: RobotSpec, placement: BoardPlacement,
                              camera_mount_row: np.ndarray) -> DHTable:
    """The nominal 9x4 table in the board frame of an eye-in-hand rig.

    Parameters
    ----------
    robot : RobotSpec
    placement : BoardPlacement
    camera_mount_row : array, shape (4,)
        Row ``n`` (flange to camera: theta rad, d m, a m, alpha rad).

    Returns
    -------
    DHTable
        ``forward_kinematics(table, q) == placement.T_board_base() @ robot'.base_fk(q)``,
        ``robot'`` carrying the camera: the camera pose in the board frame.
    """
    return nominal_table_eye_in_hand(robot, placement.T_board_base(), camera_mount_row)


__all__ = ["RigPlacement", "nominal_model", "BoardPlacement", "board_frame",
           "nominal_model_eye_in_hand"]
