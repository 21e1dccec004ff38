"""A robot description (data, not code) and the nominal DH table (docs/method.md §1): in the
camera frame (eye-to-hand) or in the board frame (eye-in-hand, `rmc.setup`)."""

from __future__ import annotations

from dataclasses import dataclass, field, replace

import numpy as np

from .dh import N_JOINTS, N_ROWS, THETA, D, DHTable, dh_link, forward_kinematics
from .geometry import invert

_EPS_PARALLEL = 1e-9


@dataclass(frozen=True)
class RobotSpec:
    """A serial arm as its manual gives it, before a camera is placed.

    Attributes
    ----------
    name : str
    joint_rows : array, shape (7, 4)
        DH rows 1..7 relative to the base plate (joint 1's axis is the base z-axis),
        columns theta0 [rad], d [m], a [m], alpha [rad].
    mount_row : array, shape (4,)
        Row ``n``: flange (frame 7) to board, theta [rad], d [m], a [m], alpha [rad].
    joint_limits_rad : array, shape (7, 2)
        Lower and upper limit of every joint.
    link_radius_m : array, shape (7,)
        Visual radius of each link, m.
    link_mass_kg : array, shape (7,), optional
        Mass of link k (the body joint k turns), kg.
    link_com_m : array, shape (7, 3), optional
        Its centre of mass in DH frame k (the frame after row k), m.
    link_inertia_kgm2 : array, shape (7, 3, 3), optional
        Its inertia about the centre of mass, axes of DH frame k, kg m^2.
        The three are given together or not at all (then only the kinematics is known).
    """

    name: str
    joint_rows: np.ndarray
    mount_row: np.ndarray
    joint_limits_rad: np.ndarray
    link_radius_m: np.ndarray = field(default_factory=lambda: np.full(N_JOINTS, 0.05))
    link_mass_kg: np.ndarray | None = None
    link_com_m: np.ndarray | None = None
    link_inertia_kgm2: np.ndarray | None = None

    def __post_init__(self) -> None:
        inertial = ("link_mass_kg", "link_com_m", "link_inertia_kgm2")
        given = [getattr(self, a) is not None for a in inertial]
        if any(given) and not all(given):
            raise ValueError(f"robot {self.name}: give {', '.join(inertial)} together")
        if all(given):
            self._check_inertials()
        for attr, shape in (("joint_rows", (N_JOINTS, 4)), ("mount_row", (4,)),
                            ("joint_limits_rad", (N_JOINTS, 2)), ("link_radius_m", (N_JOINTS,))):
            v = np.array(getattr(self, attr), dtype=float)
            if v.shape != shape:
                raise ValueError(f"robot {self.name}: {attr} must have shape {shape}, "
                                 f"got {v.shape}")
            if not np.all(np.isfinite(v)):
                raise ValueError(f"robot {self.name}: {attr} has a non-finite entry")
            v.setflags(write=False)
            object.__setattr__(self, attr, v)
        lo, hi = self.joint_limits_rad.T
        if np.any(lo >= hi):
            j = int(np.argmax(lo >= hi)) + 1
            raise ValueError(f"robot {self.name}: joint {j} limits must have lower < upper")

    def _check_inertials(self) -> None:
        for attr, shape in (("link_mass_kg", (N_JOINTS,)), ("link_com_m", (N_JOINTS, 3)),
                            ("link_inertia_kgm2", (N_JOINTS, 3, 3))):
            v = np.array(getattr(self, attr), dtype=float)
            if v.shape != shape or not np.all(np.isfinite(v)):
                raise ValueError(f"robot {self.name}: {attr} must be finite with shape {shape}, "
                                 f"got {v.shape}")
            v.setflags(write=False)
            object.__setattr__(self, attr, v)
        if np.any(self.link_mass_kg <= 0):
            raise ValueError(f"robot {self.name}: link_mass_kg must be positive")
        I = self.link_inertia_kgm2
        if not np.allclose(I, np.swapaxes(I, 1, 2), rtol=0, atol=1e-12) or \
                np.any(np.linalg.eigvalsh(I) <= 0):
            k = int(np.argmax([not np.allclose(x, x.T, atol=1e-12) or
                               np.any(np.linalg.eigvalsh(x) <= 0) for x in I])) + 1
            raise ValueError(f"robot {self.name}: link_inertia_kgm2 of link {k} must be "
                             "symmetric positive definite")

    @property
    def has_inertials(self) -> bool:
        """True when the link masses, centres of mass and inertias are known."""
        return self.link_mass_kg is not None

    def base_fk(self, q_rad: np.ndarray) -> np.ndarray:
        """Board pose in the base-plate frame, ``L_1 ... L_7 L_n``, shape (n_poses, 4, 4)."""
        return forward_kinematics(base_table(self), q_rad)


def common_normal(p1: np.ndarray, u1: np.ndarray, p2: np.ndarray, u2: np.ndarray,
                  reference: str = "camera") -> tuple[float, float, np.ndarray, float]:
    """The common normal of line 1 (through p1 along unit u1) and line 2 (p2, u2).

    Line 1 is the z-axis of the ``reference`` frame (the camera, or the board of an
    eye-in-hand rig), line 2 the joint-1 axis; parallel lines raise ValueError naming it.

    Returns
    -------
    s1 : float
        Foot of the normal on line 1: ``p1 + s1 u1``.
    s2 : float
        Foot on line 2: ``p2 + s2 u2``.
    x : array, shape (3,)
        Unit direction of the normal, from line 1 to line 2 (``u1 x u2`` when they intersect).
    length : float
        Distance between the lines, >= 0.
    """
    n = np.cross(u1, u2)
    nn = np.linalg.norm(n)
    if nn < _EPS_PARALLEL:
        raise ValueError(f"the {reference} z-axis and the joint-1 axis are parallel: the base "
                         f"row of the DH table is not defined (tilt the {reference})")
    w = p2 - p1
    # Solve p1 + s1 u1 + length x = p2 + s2 u2 in least squares (exact for skew lines).
    c = u1 @ u2
    s1 = (w @ u1 - c * (w @ u2)) / (1.0 - c * c)
    s2 = (c * (w @ u1) - w @ u2) / (1.0 - c * c)
    v = (p2 + s2 * u2) - (p1 + s1 * u1)
    length = float(np.linalg.norm(v))
    x = v / length if length > 1e-12 else n / nn
    return float(s1), float(s2), x, length


def base_table(robot: RobotSpec) -> DHTable:
    """The manual's own table: identity row ``b``, so the world frame is the base plate."""
    values = np.zeros((N_ROWS, 4))
    values[1:1 + N_JOINTS] = robot.joint_rows
    values[N_ROWS - 1] = robot.mount_row
    return DHTable(values)


def nominal_table(robot: RobotSpec, T_cam_base: np.ndarray, reference: str = "camera"
                  ) -> DHTable:
    """The nominal 9x4 table in the camera frame (docs/method.md §1).

    Row ``b`` takes the camera frame to frame 0 on the joint-1 axis at its common normal with
    the camera z-axis; row 1's theta and d absorb the rest, so that
    ``forward_kinematics(table, q) == T_cam_base @ robot.base_fk(q)`` to rounding.

    The construction holds for any reference frame: an eye-in-hand table
    (`nominal_table_eye_in_hand`) is this one with the board frame in the camera's role.

    Parameters
    ----------
    robot : RobotSpec
    T_cam_base : array, shape (4, 4)
        Pose of the robot's base plate in the camera (reference) frame.
    reference : str
        What the reference frame is, for the message when its z-axis is parallel to joint 1.
    """
    T_cam_base = np.asarray(T_cam_base, dtype=float)
    values = np.array(base_table(robot).values)
    z_cam = np.array([0.0, 0.0, 1.0])
    p_base, z_base = T_cam_base[:3, 3], T_cam_base[:3, 2]
    s_cam, s_base, x0, length = common_normal(np.zeros(3), z_cam, p_base, z_base, reference)
    b_theta = np.arctan2(x0[1], x0[0])
    # alpha turns z_cam onto z_base about x0
    b_alpha = np.arctan2(np.cross(z_cam, z_base) @ x0, z_cam @ z_base)
    values[0] = (b_theta, s_cam, length, b_alpha)
    # Frame 0 as built; the remaining offset to the base plate lies along z_base.
    T_cam_0 = dh_link(*values[0])
    T_0_base = invert(T_cam_0) @ T_cam_base  # a rotation about z and a shift along z
    values[1, THETA] += np.arctan2(T_0_base[1, 0], T_0_base[0, 0])
    values[1, D] += T_0_base[2, 3]
    return DHTable(values)


def nominal_table_eye_in_hand(robot: RobotSpec, T_board_base: np.ndarray,
                              camera_mount_row: np.ndarray) -> DHTable:
    """The nominal 9x4 table of an eye-in-hand rig, in the board frame (`rmc.setup`).

    The same common-normal rule as `nominal_table` with the board's z-axis in the camera
    z-axis's role (row ``b`` from the board to frame 0, rows 1..7 the arm) and row ``n`` the
    camera mount, so that ``forward_kinematics(table, q) == T_board_base @ mounted.base_fk(q)``
    (``mounted`` the robot carrying the camera): ``T_board_cam(q)``, the camera in the board
    frame.

    Parameters
    ----------
    robot : RobotSpec
        Its own ``mount_row`` (a board mount) is replaced by ``camera_mount_row``.
    T_board_base : array, shape (4, 4)
        Pose of the base plate in the board frame (the inverse of the board's placement in
        the base frame).
    camera_mount_row : array, shape (4,)
        Row ``n``: flange to camera (OpenCV axes), theta rad, d m, a m, alpha rad.

    Raises
    ------
    ValueError
        When the board's z-axis is parallel to the joint-1 axis (a board lying flat).
    """
    mounted = replace(robot, mount_row=np.asarray(camera_mount_row, dtype=float))
    return nominal_table(mounted, T_board_base, reference="board")


def robot_from_config(name: str, joint_rows_deg_m, mount_row_deg_m, joint_limits_rad,
                      link_radius_m=None, link_mass_kg=None, link_com_m=None,
                      link_inertia_kgm2=None) -> RobotSpec:
    """A `RobotSpec` from the units of configs/robot/*.yaml (theta and alpha in degrees).

    Parameters
    ----------
    joint_rows_deg_m : array-like, shape (7, 4)
        ``[theta0 deg, d m, a m, alpha deg]`` per joint.
    mount_row_deg_m : array-like, shape (4,)
    joint_limits_rad : array-like, shape (7, 2)
    link_radius_m : array-like, shape (7,), optional
    link_mass_kg, link_com_m, link_inertia_kgm2 : array-like, optional
        Shapes (7,), (7, 3), (7, 3, 3); see `RobotSpec`.
    """
    rows = np.array(joint_rows_deg_m, dtype=float)
    mount = np.array(mount_row_deg_m, dtype=float)
    if rows.ndim != 2 or rows.shape[1] != 4 or mount.shape != (4,):
        raise ValueError(f"robot {name}: joint_rows_deg_m must be 7x4 and mount_row_deg_m 4 long")
    rows[:, [0, 3]] = np.deg2rad(rows[:, [0, 3]])
    mount[[0, 3]] = np.deg2rad(mount[[0, 3]])
    extra = {} if link_radius_m is None else {"link_radius_m": np.array(link_radius_m, float)}
    if link_mass_kg is not None or link_com_m is not None or link_inertia_kgm2 is not None:
        extra.update(link_mass_kg=link_mass_kg, link_com_m=link_com_m,
                     link_inertia_kgm2=link_inertia_kgm2)
    return RobotSpec(name, rows, mount, np.array(joint_limits_rad, dtype=float), **extra)
