"""The true robot of a simulation: the nominal table plus injected errors of all 36 parameters.

Two sources of error add up:

* the camera may stand elsewhere than planned (`CameraPlacement` sigmas): the true
  ``T_cam_base`` differs, and since the camera frame is the world frame this moves the true rows
  ``b`` and ``1.theta``, ``1.d`` (`rmc.robot.nominal_table` of the true placement);
* the arm's parameters differ from the manual (`RandomErrors` or `TableErrors`), added to the
  table.

The injected error vector is ``true - nominal`` (36,), both sources together, angles wrapped to
(-pi, pi].

Non-geometric errors of the joints (`JointErrors`, configs/errors keys
``joint_compliance_rad_per_Nm`` and ``transmission_ratio``; `WithJointErrors` adds them to a
geometric model) are drawn after the parameters: a joint's true link angle at rest is
``(1 + rho_k) q_k - c_k g_k(q_link)`` (`sim.gravity`). A magnitude ``m`` instead of seven values
draws ``c_k = m |N(0, 1)|`` (a compliance is never negative) and ``rho_k = N(0, m)``.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass, field

import numpy as np

from rmc.dh import IS_ANGLE, N_PARAMS, PARAMETER_NAMES, DHTable, parameter_index
from rmc.geometry import invert, so3_exp, transform
from rmc.nominal import RigPlacement, board_frame
from rmc.robot import RobotSpec, nominal_table


@dataclass(frozen=True)
class CameraPlacement:
    """Where the camera is planned to stand, and how far off it may really be
    (configs/camera/*.yaml).

    Attributes
    ----------
    position_base_m : array, shape (3,)
        Optical centre in the robot's base-plate frame, m.
    target_base_m : array, shape (3,)
        Point the optical axis goes through, base frame, m.
    up_base : array, shape (3,)
        Direction that appears up in the image, base frame.
    position_sigma_m : float
        Standard deviation of the true optical centre about the planned one, per axis, m.
    angle_sigma_rad : float
        Standard deviation of the true orientation's rotation vector, per axis, rad.
    """

    position_base_m: tuple[float, float, float]
    target_base_m: tuple[float, float, float]
    up_base: tuple[float, float, float] = (0.0, 0.0, 1.0)
    position_sigma_m: float = 0.0
    angle_sigma_rad: float = 0.0

    def __post_init__(self) -> None:
        for name in ("position_base_m", "target_base_m", "up_base"):
            v = tuple(float(x) for x in getattr(self, name))
            if len(v) != 3:
                raise ValueError(f"camera {name} must have 3 entries, got {len(v)}")
            object.__setattr__(self, name, v)
        if not (self.position_sigma_m >= 0 and self.angle_sigma_rad >= 0):
            raise ValueError("camera placement sigmas must be >= 0")

    def T_base_cam(self) -> np.ndarray:
        """The planned camera pose in the base frame (OpenCV axes), shape (4, 4)."""
        return RigPlacement(self.position_base_m, self.target_base_m, self.up_base).T_base_cam()


@dataclass(frozen=True)
class BoardPlacement:
    """Eye-in-hand (`rmc.setup`): where the fixed board is planned to stand, and how far off it
    may really be (configs/setup/eye_in_hand.yaml, ``board.placement``).

    The board is the reference frame of an eye-in-hand table: its placement moves the true
    rows ``b`` and ``1.theta``, ``1.d`` as the camera's placement does for eye-to-hand.

    Attributes
    ----------
    position_base_m : array, shape (3,)
        The board frame's origin in the base-plate frame, m.
    facing_base : array, shape (3,)
        The direction the printed face looks (the board's -z axis), base frame.
    x_axis_base : array, shape (3,), optional
        Roughly the board's x-axis; None: horizontal (`rmc.nominal.board_frame`).
    position_sigma_m, angle_sigma_rad : float
        Standard deviations of the true placement about the planned one, per axis (m, rad;
        the rotation applied in the board's own frame).
    """

    position_base_m: tuple[float, float, float]
    facing_base: tuple[float, float, float]
    x_axis_base: tuple[float, float, float] | None = None
    position_sigma_m: float = 0.0
    angle_sigma_rad: float = 0.0

    def __post_init__(self) -> None:
        for name in ("position_base_m", "facing_base", "x_axis_base"):
            if getattr(self, name) is None:
                continue
            v = tuple(float(x) for x in getattr(self, name))
            if len(v) != 3:
                raise ValueError(f"board {name} must have 3 entries, got {len(v)}")
            object.__setattr__(self, name, v)
        if not (self.position_sigma_m >= 0 and self.angle_sigma_rad >= 0):
            raise ValueError("board placement sigmas must be >= 0")
        self.T_base_board()  # a facing parallel to the x-axis hint fails here

    def T_base_board(self) -> np.ndarray:
        """The planned board pose in the base frame, shape (4, 4)."""
        return board_frame(self.position_base_m, self.facing_base, self.x_axis_base)

    def T_base_ref(self) -> np.ndarray:
        """The reference frame of the table (the board) in the base frame."""
        return self.T_base_board()


def setup_of(placement: CameraPlacement | BoardPlacement) -> str:
    """``eye_to_hand`` for a camera placement, ``eye_in_hand`` for a board placement: what is
    placed in the world is the reference frame (`rmc.setup`)."""
    return "eye_in_hand" if isinstance(placement, BoardPlacement) else "eye_to_hand"


def _T_base_ref(placement: CameraPlacement | BoardPlacement) -> np.ndarray:
    return placement.T_base_ref() if isinstance(placement, BoardPlacement) else \
        placement.T_base_cam()


def nominal_of(robot: RobotSpec, placement: CameraPlacement | BoardPlacement) -> DHTable:
    """The planned (nominal) table of a rig: in the camera frame, or for a board placement in
    the board frame (``robot.mount_row`` is then the camera mount)."""
    reference = "board" if isinstance(placement, BoardPlacement) else "camera"
    return nominal_table(robot, invert(_T_base_ref(placement)), reference)


@dataclass(frozen=True)
class RandomErrors:
    """Independent Gaussian errors of every parameter (configs/errors/random.yaml).

    Attributes
    ----------
    length_sigma_m : float
        Standard deviation of the ``d`` and ``a`` errors, m.
    angle_sigma_rad : float
        Standard deviation of the ``theta`` and ``alpha`` errors, rad.
    """

    length_sigma_m: float
    angle_sigma_rad: float

    def __post_init__(self) -> None:
        if not (self.length_sigma_m >= 0 and self.angle_sigma_rad >= 0):
            raise ValueError("error sigmas must be >= 0")

    def draw(self, rng: np.random.Generator) -> np.ndarray:
        """One error vector, shape (36,), in the order of `rmc.dh.PARAMETER_NAMES`."""
        sigma = np.where(IS_ANGLE, self.angle_sigma_rad, self.length_sigma_m)
        return rng.normal(0.0, 1.0, N_PARAMS) * sigma


@dataclass(frozen=True)
class TableErrors:
    """Explicit errors by parameter name (configs/errors/table.yaml); the rest are zero.

    Attributes
    ----------
    errors : array, shape (36,)
        In the order of `rmc.dh.PARAMETER_NAMES`, m and rad.
    """

    errors: np.ndarray

    def __post_init__(self) -> None:
        e = np.array(self.errors, dtype=float).reshape(-1)
        if e.shape != (N_PARAMS,) or not np.all(np.isfinite(e)):
            raise ValueError(f"table errors must be {N_PARAMS} finite numbers")
        e.setflags(write=False)
        object.__setattr__(self, "errors", e)

    @classmethod
    def from_mapping(cls, values: Mapping[str, float]) -> TableErrors:
        """From ``{"3.d": -0.0176, ...}``; an unknown name raises KeyError naming it."""
        e = np.zeros(N_PARAMS)
        for name, value in values.items():
            e[parameter_index(str(name))] = float(value)
        return cls(e)

    def draw(self, rng: np.random.Generator) -> np.ndarray:
        """The table's errors, shape (36,) (``rng`` is not drawn from)."""
        return np.array(self.errors)


def _seven_or_magnitude(value, name: str) -> float | np.ndarray:
    a = np.array(value, dtype=float)
    if a.shape not in ((), (7,)) or not np.all(np.isfinite(a)):
        raise ValueError(f"{name} must be one magnitude or 7 finite values, got {value!r}")
    if a.shape == ():
        return float(a)
    a.setflags(write=False)
    return a


@dataclass(frozen=True)
class JointErrors:
    """Joint compliance and transmission-ratio errors of the true robot.

    Attributes
    ----------
    compliance_rad_per_Nm : float or array, shape (7,)
        Seven compliances ``c`` (>= 0, rad/(N m)), or a magnitude ``m``: ``c_k = m |N(0, 1)|``.
    transmission_ratio : float or array, shape (7,)
        Seven relative ratio errors ``rho`` (1), or a magnitude ``m``: ``rho_k = N(0, m)``.
    """

    compliance_rad_per_Nm: float | np.ndarray = 0.0
    transmission_ratio: float | np.ndarray = 0.0

    def __post_init__(self) -> None:
        c = _seven_or_magnitude(self.compliance_rad_per_Nm, "joint_compliance_rad_per_Nm")
        rho = _seven_or_magnitude(self.transmission_ratio, "transmission_ratio")
        if np.any(np.asarray(c) < 0):
            raise ValueError("joint_compliance_rad_per_Nm must be >= 0")
        if np.ndim(rho) == 0 and rho < 0:
            raise ValueError("transmission_ratio as a magnitude must be >= 0")
        if np.any(np.asarray(rho) <= -1):
            raise ValueError("transmission_ratio errors must be > -1")
        object.__setattr__(self, "compliance_rad_per_Nm", c)
        object.__setattr__(self, "transmission_ratio", rho)

    def draw(self, rng: np.random.Generator) -> tuple[np.ndarray, np.ndarray]:
        """Compliances (rad/(N m)) and ratio errors (1), each shape (7,); a magnitude draws
        seven values from ``rng`` (compliance first), explicit values draw nothing."""
        c, rho = self.compliance_rad_per_Nm, self.transmission_ratio
        if np.ndim(c) == 0:
            c = np.abs(rng.normal(0.0, 1.0, 7)) * c if c > 0 else np.zeros(7)
        if np.ndim(rho) == 0:
            rho = rng.normal(0.0, 1.0, 7) * rho if rho > 0 else np.zeros(7)
        return np.array(c, dtype=float), np.array(rho, dtype=float)


@dataclass(frozen=True)
class WithJointErrors:
    """A geometric error model plus `JointErrors` (configs/errors/nongeometric.yaml).

    Attributes
    ----------
    geometric : RandomErrors or TableErrors
    joint : JointErrors
    """

    geometric: RandomErrors | TableErrors
    joint: JointErrors

    def draw(self, rng: np.random.Generator) -> np.ndarray:
        """The geometric part's error vector, shape (36,)."""
        return self.geometric.draw(rng)


ErrorModel = RandomErrors | TableErrors | WithJointErrors


@dataclass(frozen=True)
class TrueRobot:
    """Nominal and true kinematics of a simulated experiment.

    Attributes
    ----------
    nominal : DHTable
        From the manual and the planned camera placement.
    true : DHTable
        The robot the simulator renders.
    injected_errors : array, shape (36,)
        ``true - nominal``, m and rad (angles wrapped to (-pi, pi]).
    parameter_errors : array, shape (36,)
        The part that the error model added to the table (without the camera's share).
    T_cam_base_nominal, T_cam_base_true : array, shape (4, 4)
        The base plate in the planned and in the true camera frame (for an eye-in-hand rig
        the reference frame is the board's: these are ``T_board_base``).
    joint_compliance_rad_per_Nm : array, shape (7,)
        ``c`` of the joints, rad/(N m) (zero: rigid).
    transmission_ratio : array, shape (7,)
        ``rho``: relative errors of the joints' ratios (zero: exact).
    """

    nominal: DHTable
    true: DHTable
    injected_errors: np.ndarray
    parameter_errors: np.ndarray
    T_cam_base_nominal: np.ndarray
    T_cam_base_true: np.ndarray
    joint_compliance_rad_per_Nm: np.ndarray = field(default_factory=lambda: np.zeros(7))
    transmission_ratio: np.ndarray = field(default_factory=lambda: np.zeros(7))

    @property
    def has_joint_errors(self) -> bool:
        """True when a compliance or a ratio error is not zero."""
        return bool(np.any(self.joint_compliance_rad_per_Nm != 0)
                    or np.any(self.transmission_ratio != 0))

    def joint_parameters(self) -> dict[str, float]:
        """The joint errors by the identifier's parameter names (``K.compliance`` in
        rad/(N m), ``K.ratio``); empty without joint errors (docs/method.md §8)."""
        if not self.has_joint_errors:
            return {}
        out = {f"{k + 1}.compliance": float(c)
               for k, c in enumerate(self.joint_compliance_rad_per_Nm)}
        out.update({f"{k + 1}.ratio": float(r) for k, r in enumerate(self.transmission_ratio)})
        return out

    def errors_by_name(self) -> dict[str, float]:
        """The injected errors keyed by parameter name (for truth.yaml)."""
        return {n: float(e) for n, e in zip(PARAMETER_NAMES, self.injected_errors)}


def wrap_angle(x_rad: np.ndarray) -> np.ndarray:
    """Angles wrapped to (-pi, pi]."""
    return np.pi - np.mod(np.pi - np.asarray(x_rad, dtype=float), 2.0 * np.pi)


def perturbed_camera_pose(T_base_cam: np.ndarray, position_sigma_m: float,
                          angle_sigma_rad: float, rng: np.random.Generator) -> np.ndarray:
    """A camera pose moved by ``N(0, sigma)`` per axis and turned by a rotation vector
    ``N(0, sigma)`` per axis (applied in the camera's own frame).

    Returns
    -------
    T_base_cam_true : array, shape (4, 4)
    """
    dp = rng.normal(0.0, 1.0, 3) * position_sigma_m
    dphi = rng.normal(0.0, 1.0, 3) * angle_sigma_rad
    T = np.array(T_base_cam, dtype=float)
    return transform(T[:3, :3] @ so3_exp(dphi), T[:3, 3] + dp)


def true_robot(robot: RobotSpec, placement: CameraPlacement | BoardPlacement,
               errors: ErrorModel, rng: np.random.Generator) -> TrueRobot:
    """Draw the true robot of a simulation.

    Parameters
    ----------
    robot : RobotSpec
        For an eye-in-hand rig its ``mount_row`` is the camera mount.
    placement : CameraPlacement or BoardPlacement
        The placed reference frame: the camera (eye-to-hand) or the board (eye-in-hand).
    errors : RandomErrors, TableErrors or WithJointErrors
    rng : numpy.random.Generator
        Drawn from in a fixed order (camera, then parameters, then joint errors): the same
        seed gives the same truth whatever else the simulation does, and the same DH errors
        with or without joint errors.

    Returns
    -------
    truth : TrueRobot
    """
    T_base_cam = _T_base_ref(placement)  # the camera, or an eye-in-hand rig's board
    T_base_cam_true = perturbed_camera_pose(T_base_cam, placement.position_sigma_m,
                                            placement.angle_sigma_rad, rng)
    parameter_errors = errors.draw(rng)
    compliance, ratio = (errors.joint.draw(rng) if isinstance(errors, WithJointErrors)
                         else (np.zeros(7), np.zeros(7)))
    reference = "board" if isinstance(placement, BoardPlacement) else "camera"
    nominal = nominal_table(robot, invert(T_base_cam), reference)
    placed = nominal_table(robot, invert(T_base_cam_true), reference)
    true_flat = placed.flat + parameter_errors
    # Keep every true angle within half a turn of its nominal so that true - nominal is small.
    delta = true_flat - nominal.flat
    delta[IS_ANGLE] = wrap_angle(delta[IS_ANGLE])
    true = DHTable.from_flat(nominal.flat + delta)
    delta.setflags(write=False)
    parameter_errors.setflags(write=False)
    return TrueRobot(nominal=nominal, true=true, injected_errors=delta,
                     parameter_errors=parameter_errors,
                     T_cam_base_nominal=invert(T_base_cam),
                     T_cam_base_true=invert(T_base_cam_true),
                     joint_compliance_rad_per_Nm=compliance, transmission_ratio=ratio)
