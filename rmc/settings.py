"""Typed values from plain configuration mappings, with errors that name the key.

The Hydra apps hand `OmegaConf.to_container` output (plain dicts) to functions that build
the core's typed settings; a value of the wrong type or out of range is a `ConfigError`
like ``poses.max_angle_deg: expected a number, got 'abc'``.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any

import numpy as np

from .bag import BagTopics
from .camera import DISTORTION_MODELS, CameraIntrinsics
from .dh import N_JOINTS, DHTable
from .exceptions import ConfigError
from .identify import INTRINSICS, RESIDUALS, WEIGHTINGS, IdentifyOptions
from .nominal import BoardPlacement, RigPlacement, nominal_model, nominal_model_eye_in_hand
from .parameters import JOINT_MODELS
from .plan import PlanSettings
from .residuals import MODES, PAIRINGS  # noqa: F401  (choices of the keys)
from .robot import RobotSpec, robot_from_config
from .ros_images import IMAGE_BITS
from .setup import DEFAULT_SETUP, SETUPS
from .still import STILL_METHODS, StillOptions
from .targets import Target, target_from_mapping
from .visibility import ViewLimits

_REQUIRED = object()


class Section:
    """One config group (``name``, e.g. ``"poses"``) as a plain mapping."""

    def __init__(self, mapping: Mapping[str, Any] | None, name: str = ""):
        if mapping is not None and not isinstance(mapping, Mapping):
            raise ConfigError(f"{name}: expected a group of keys, got {mapping!r}")
        self.mapping = mapping or {}
        self.name = name

    def key(self, key: str) -> str:
        """The key's full name, ``group.key`` (``key`` at the top level)."""
        return f"{self.name}.{key}" if self.name else key

    def _value(self, key: str, default: Any):
        if key in self.mapping:
            return self.mapping[key]
        if default is not _REQUIRED:
            return default
        raise ConfigError(f"{self.key(key)}: missing")

    def float(self, key: str, default: Any = _REQUIRED, *, min: float | None = None,
              max: float | None = None, positive: bool = False) -> float:
        v = self._value(key, default)
        if isinstance(v, bool) or not isinstance(v, (int, float, str)):
            raise ConfigError(f"{self.key(key)}: expected a number, got {v!r}")
        try:
            x = float(v)
        except ValueError:
            raise ConfigError(f"{self.key(key)}: expected a number, got {v!r}") from None
        if not math.isfinite(x) or (positive and x <= 0) or (min is not None and x < min) \
                or (max is not None and x > max):
            if positive:
                rng = "a positive number"
            elif min is not None and max is not None:
                rng = f"a number from {min:g} to {max:g}"
            else:
                rng = "a number" + (f" >= {min:g}" if min is not None else "") + (
                    f" <= {max:g}" if max is not None else "")
            raise ConfigError(f"{self.key(key)}: expected {rng}, got {v!r}")
        return x

    def int(self, key: str, default: Any = _REQUIRED, *, min: int | None = None) -> int:
        v = self._value(key, default)
        if isinstance(v, bool) or not isinstance(v, (int, str, float)):
            raise ConfigError(f"{self.key(key)}: expected an integer, got {v!r}")
        try:
            x = int(v) if not isinstance(v, float) or v.is_integer() else None
        except ValueError:
            x = None
        if x is None:
            raise ConfigError(f"{self.key(key)}: expected an integer, got {v!r}")
        if min is not None and x < min:
            raise ConfigError(f"{self.key(key)}: expected an integer >= {min}, got {v!r}")
        return x

    def bool(self, key: str, default: Any = _REQUIRED) -> bool:
        v = self._value(key, default)
        if not isinstance(v, bool):
            raise ConfigError(f"{self.key(key)}: expected true or false, got {v!r}")
        return v

    def str(self, key: str, default: Any = _REQUIRED,
            choices: tuple[str, ...] | None = None) -> str:
        v = str(self._value(key, default))
        if choices is not None and v not in choices:
            raise ConfigError(f"{self.key(key)}: expected one of {', '.join(choices)}, "
                              f"got {v!r}")
        return v

    def array(self, key: str, shape: tuple[int, ...], default: Any = _REQUIRED) -> np.ndarray:
        v = self._value(key, default)
        what = f"list of {shape[0]} numbers" if len(shape) == 1 else \
            f"{'x'.join(map(str, shape))} list of numbers"
        try:
            a = np.array(v, dtype=float)
        except (TypeError, ValueError):
            raise ConfigError(f"{self.key(key)}: expected a {what}, got {v!r}") from None
        if a.shape != shape or not np.all(np.isfinite(a)):
            raise ConfigError(f"{self.key(key)}: expected a {what} (finite), got {v!r}")
        return a

    def section(self, key: str) -> Section:
        return Section(self.mapping.get(key), f"{self.key(key)}")



# ----------------------------------------------------------------------------- config groups
# The conversions that need no simulator; sim.config adds those of the simulated rig.

def robot_spec(cfg: Mapping[str, Any]) -> RobotSpec:
    """configs/robot: DH rows in degrees and metres -> `RobotSpec` (radians)."""
    c = Section(cfg, "robot")
    radius = c.array("link_radius_m", (N_JOINTS,)) if "link_radius_m" in c.mapping else None
    inertial = {}
    if "link_mass_kg" in c.mapping:  # the dynamics: all three keys, or none
        inertial = dict(link_mass_kg=c.array("link_mass_kg", (N_JOINTS,)),
                        link_com_m=c.array("link_com_m", (N_JOINTS, 3)),
                        link_inertia_kgm2=c.array("link_inertia_kgm2", (N_JOINTS, 3, 3)))
    try:
        return robot_from_config(c.str("name"), c.array("joint_rows_deg_m", (N_JOINTS, 4)),
                                 c.array("mount_row_deg_m", (4,)),
                                 c.array("joint_limits_rad", (N_JOINTS, 2)), radius, **inertial)
    except ValueError as exc:  # "robot NAME: key ..." -> "robot: key ..."
        raise ConfigError(f"robot: {str(exc).partition(': ')[2]}") from None


def camera_intrinsics(cfg: Mapping[str, Any]) -> CameraIntrinsics:
    """configs/camera: the MuJoCo camera's intrinsics (docs/method.md §9), with the lens's
    ``distortion_model`` (``plumb_bob``, the default, or ``equidistant``: a fisheye) and
    ``dist`` (plumb_bob: OpenCV k1, k2, p1, p2, k3, zeros when absent, or the rational model's
    8; equidistant: k1..k4).
    A fisheye's ``fovy_deg`` sets its focal length as a pinhole's would."""
    c = Section(cfg, "camera")
    cam = CameraIntrinsics.from_fovy(c.int("width", min=1), c.int("height", min=1),
                                     c.float("fovy_deg", min=1e-3, max=179.0))
    model = c.str("distortion_model", "plumb_bob", choices=tuple(DISTORTION_MODELS))
    given = c.mapping.get("dist")
    n_given = np.size(given) if isinstance(given, (list, tuple)) else None
    if model == "equidistant":
        if n_given is not None and n_given != 4:
            raise ConfigError(f"camera.dist: expected the fisheye's 4 numbers k1..k4 "
                              f"(camera.distortion_model=equidistant), got {n_given}: {given!r}")
        return CameraIntrinsics(cam.width, cam.height, cam.K, c.array("dist", (4,)), model)
    if n_given is not None and n_given not in (5, 8):
        raise ConfigError(f"camera.dist: expected 5 numbers (OpenCV's k1, k2, p1, p2, k3) or 8 "
                          f"(the rational model, k1, k2, p1, p2, k3, k4, k5, k6), got {n_given}: "
                          f"{given!r}" + ("; a fisheye's 4 need camera.distortion_model="
                                          "equidistant" if n_given == 4 else ""))
    n = 8 if n_given == 8 else 5     # 8: the rational model
    dist = c.array("dist", (n,), (0.0,) * 5)
    return cam if not np.any(dist) else CameraIntrinsics(cam.width, cam.height, cam.K, dist)


def board_spec(cfg: Mapping[str, Any]) -> Target:
    """configs/board: the target (`rmc.targets`; a chessboard when ``type`` is absent)."""
    try:
        return target_from_mapping(cfg, "board")
    except ValueError as exc:
        raise ConfigError(str(exc)) from None


def camera_pose(cfg: Mapping[str, Any]) -> np.ndarray:
    """configs/camera: the nominal placement as the base plate in the camera frame.

    Returns
    -------
    T_cam_base : array, shape (4, 4)
    """
    c = Section(cfg, "camera")
    return RigPlacement(placement_m(c, "position_base_m"), placement_m(c, "target_base_m"),
                        c.array("up_base", (3,), (0.0, 0.0, 1.0))).T_cam_base()


def identify_options(cfg: Mapping[str, Any]) -> IdentifyOptions:
    """The top level (``mode``, ``pairs``, ``seed``) and configs/identify -> options."""
    top, i = Section(cfg), Section(cfg.get("identify"), "identify")
    return IdentifyOptions(mode=top.str("mode", choices=MODES),
                           pairs=top.str("pairs", choices=PAIRINGS),
                           max_iterations=i.int("max_iterations", min=1),
                           step_tol=i.float("step_tol", positive=True),
                           sv_floor=i.float("sv_floor", min=0.0, max=0.5),
                           allow_rank_deficient=i.bool("allow_rank_deficient"),
                           structural_poses=i.int("structural_poses", min=2),
                           seed=top.int("seed"),
                           joint_model=i.str("joint_model", "geometric", choices=JOINT_MODELS),
                           weighting=i.str("weighting", "auto", choices=WEIGHTINGS),
                           outlier_p=i.float("outlier_p", 1e-3, min=0.0, max=0.5),
                           joint_model_p=i.float("joint_model_p", 0.0, min=0.0, max=0.5),
                           residual=i.str("residual", "pose", choices=RESIDUALS),
                           intrinsics=i.str("intrinsics", "fixed", choices=INTRINSICS))


def pose_sigma_limit_m(section: Section, key: str = "max_pose_sigma_mm") -> float:
    """``max_pose_sigma_mm`` (a view whose position sigma along its least certain direction
    exceeds it is rejected as "pose too uncertain"; null: no limit) -> m."""
    if section.mapping.get(key) is None:
        return math.inf
    return section.float(key, positive=True) * 1e-3


# ----------------------------------------------------------------------------- a real rig
#: A placement farther than this from the base (m) is in millimetres, not metres.
MAX_PLACEMENT_M = 20.0
#: A mount row's d or a beyond this (m) is in millimetres.
MAX_MOUNT_LENGTH_M = 2.0


def placement_m(c: Section, key: str) -> np.ndarray:
    """A base-frame point of a placement (m, shape (3,)), refused beyond `MAX_PLACEMENT_M`
    from the base: only millimetres explain it (a 35 mm square spans 3 px at 20 m through
    the default camera)."""
    p = c.array(key, (3,))
    if np.linalg.norm(p) > MAX_PLACEMENT_M:
        raise ConfigError(f"{c.key(key)}: {p.tolist()} is {np.linalg.norm(p):.4g} m from the "
                          "base (millimetres? the placement is in m)")
    return p


def _mount_row(c: Section, key: str) -> np.ndarray:
    """``[theta deg, d m, a m, alpha deg]`` -> radians and metres, shape (4,)."""
    row = c.array(key, (4,))
    if np.any(np.abs(row[1:3]) > MAX_MOUNT_LENGTH_M):
        k = 1 + int(np.argmax(np.abs(row[1:3]) > MAX_MOUNT_LENGTH_M))
        raise ConfigError(f"{c.key(key)}: {('d', 'a')[k - 1]} = {row[k]:g} m (millimetres? "
                          "expected [theta deg, d m, a m, alpha deg])")
    row[[0, 3]] = np.deg2rad(row[[0, 3]])
    return row


def rig_placement(cfg: Mapping[str, Any]) -> RigPlacement:
    """``camera.position``, ``camera.look_at`` [, ``camera.up``] (base frame, m) of rmc-nominal
    and rmc-import."""
    c = Section(cfg, "camera")
    eye, target = placement_m(c, "position"), placement_m(c, "look_at")
    up = c.array("up", (3,), (0.0, 0.0, 1.0))
    if not np.linalg.norm(up) > 0:
        raise ConfigError("camera.up: expected the direction that is up in the image, got a "
                          "zero vector")
    view = target - eye
    if np.linalg.norm(view) < 1e-6:
        raise ConfigError("camera.look_at: expected a point other than camera.position")
    if np.linalg.norm(np.cross(view, up)) < 1e-9 * np.linalg.norm(view) * np.linalg.norm(up):
        raise ConfigError("camera.up: parallel to the view direction (camera.look_at - "
                          "camera.position); give the direction that is up in the image")
    return RigPlacement(eye, target, up)


def board_mount_row(cfg: Mapping[str, Any]) -> np.ndarray | None:
    """``board.mount``: row ``n`` as ``[theta deg, d m, a m, alpha deg]`` (the units of
    ``robot.mount_row_deg_m``) -> radians and metres, shape (4,); None when not given."""
    c = Section(cfg, "board")
    if c.mapping.get("mount") is None:
        return None
    return _mount_row(c, "mount")


def setup_name(cfg: Mapping[str, Any]) -> str:
    """The top-level ``setup`` (eye_to_hand | eye_in_hand; absent: eye_to_hand)."""
    return Section(cfg).str("setup", DEFAULT_SETUP, choices=SETUPS)


def camera_mount_row(cfg: Mapping[str, Any]) -> np.ndarray:
    """``camera.mount``: row ``n`` of an eye-in-hand rig (flange -> camera, OpenCV axes) as
    ``[theta deg, d m, a m, alpha deg]`` (the units of ``robot.mount_row_deg_m``) -> radians
    and metres, shape (4,)."""
    return _mount_row(Section(cfg, "camera"), "mount")


#: The keys of an eye-in-hand board placement under ``board.placement`` (every app).
SIM_BOARD_PLACEMENT_KEYS = ("position_base_m", "facing_base", "x_axis_base")


def board_placement(cfg: Mapping[str, Any], keys: tuple[str, str, str] = SIM_BOARD_PLACEMENT_KEYS,
                    where: str = "board.placement") -> BoardPlacement:
    """An eye-in-hand board placement in the base frame (m): ``board.placement.
    position_base_m``, ``facing_base`` [, ``x_axis_base``] (configs/setup/eye_in_hand.yaml).

    ``cfg`` is the ``board.placement`` mapping (``where`` names it in messages).
    """
    c = Section(cfg, where)
    pos, facing, x = keys
    hint = None if c.mapping.get(x) is None else c.array(x, (3,))
    p, f = placement_m(c, pos), c.array(facing, (3,))
    if np.linalg.norm(f) < 1e-9:
        raise ConfigError(f"{c.key(facing)}: expected a non-zero direction")
    if np.linalg.norm(f[:2]) < 1e-6 * np.linalg.norm(f):
        raise ConfigError(f"{c.key(facing)}: {f.tolist()} is straight up or down: a board lying "
                          "flat has its z-axis along joint 1, so the base row of the DH table "
                          "is not defined (tilt the board, e.g. on a wedge)")
    if hint is not None and np.linalg.norm(np.cross(hint, f)) < 1e-9 * np.linalg.norm(hint) * \
            np.linalg.norm(f):
        raise ConfigError(f"{c.key(x)}: parallel to {c.key(facing)}; give a direction along "
                          "the board")
    return BoardPlacement(p, f, hint)


def _missing_value(key: str, why: str = "") -> str:
    """The project-wide message of a missing mandatory value (`rmc.apps._common`'s wording)."""
    return (f"missing value for '{key}': give {key}=... on the command line"
            + (f" ({why})" if why else ""))


@dataclass(frozen=True)
class RigNominal:
    """The nominal model of a real rig from its rough placement (rmc-nominal, rmc-import).

    Attributes
    ----------
    setup : {'eye_to_hand', 'eye_in_hand'}
    nominal : DHTable
        In the camera frame, or for eye-in-hand in the board frame (`rmc.setup`).
    info : dict
        dataset.yaml's informative entries: ``camera_placement``, or ``board_placement`` and
        ``camera_mount`` (row n: theta rad, d m, a m, alpha rad).
    """

    setup: str
    nominal: DHTable
    info: dict


#: How far beyond the arm's reach (m) the camera's axis may pass the shoulder: the board
#: rides on the flange, so a view that passes farther never shows it.
VIEW_REACH_MARGIN_M = 0.5


def _check_view_reaches_the_arm(placement: RigPlacement, robot: RobotSpec,
                                mount_row: np.ndarray) -> None:
    """Refuse a fixed camera whose axis (from ``position`` through ``look_at``, in front of the
    camera) passes the shoulder farther than the arm reaches, or only behind the camera: it
    looks away. A camera within the arm's reach of the shoulder may look anywhere."""
    rows = np.asarray(robot.joint_rows, float)
    shoulder = np.array([0.0, 0.0, rows[0, 1]])  # on joint 1, at the first joint's d
    reach = float(np.sum(np.abs(rows[1:, 1:3])) + abs(rows[0, 2])
                  + np.sum(np.abs(np.asarray(mount_row, float)[1:3])))
    eye = np.asarray(placement.position_base_m, float)
    axis = np.asarray(placement.look_at_base_m, float) - eye
    axis /= np.linalg.norm(axis)
    if np.linalg.norm(shoulder - eye) <= reach:
        return
    along = float((shoulder - eye) @ axis)      # > 0: the closest approach is in front
    miss = float(np.linalg.norm(shoulder - eye - max(along, 0.0) * axis))
    if along <= 0 or miss > reach + VIEW_REACH_MARGIN_M:
        where = ("the arm's shoulder lies behind the camera's image plane" if along <= 0 else
                 f"its axis passes {miss:.3g} m from the arm's shoulder")
        raise ConfigError(f"camera.look_at: the camera looks away from the arm ({where}; the "
                          f"arm reaches {reach:.3g} m), so it would not see the board; give a "
                          "point where the board goes, in the middle of the view")


def rig_nominal(cfg: Mapping[str, Any], robot: RobotSpec) -> RigNominal:
    """``setup`` and the placement keys of rmc-nominal and rmc-import -> the nominal model.

    eye_to_hand: ``camera.position``, ``camera.look_at`` [, ``camera.up``] and the optional
    ``board.mount`` (row n); eye_in_hand (configs/setup/eye_in_hand.yaml): ``board.placement.
    position_base_m``, ``board.placement.facing_base`` [, ``board.placement.x_axis_base``]
    and ``camera.mount`` (row n, flange -> camera, deg and m).
    """
    setup = setup_name(cfg)
    cam, board = Section(cfg.get("camera"), "camera"), Section(cfg.get("board"), "board")
    if setup == "eye_in_hand":
        where = board.section("placement")
        for sec, key in ((where, "position_base_m"), (where, "facing_base"), (cam, "mount")):
            if sec.mapping.get(key) is None:
                raise ConfigError(_missing_value(sec.key(key), "setup=eye_in_hand"))
        placement = board_placement(where.mapping, SIM_BOARD_PLACEMENT_KEYS, where.name)
        mount = camera_mount_row(cam.mapping)
        try:
            nominal = nominal_model_eye_in_hand(robot, placement, mount)
        except ValueError as exc:  # the board lies flat
            raise ConfigError(f"{where.key('facing_base')}: {exc}") from None
        return RigNominal(setup, nominal, {"board_placement": placement.to_mapping(),
                                           "camera_mount": mount.tolist()})
    for key in ("look_at", "position"):
        if cam.mapping.get(key) is None:
            raise ConfigError(_missing_value(f"camera.{key}"))
    placement = rig_placement(cam.mapping)
    mount = board_mount_row(board.mapping)
    _check_view_reaches_the_arm(placement, robot, robot.mount_row if mount is None else mount)
    return RigNominal(setup, nominal_model(robot, placement, mount),
                      {"camera_placement": placement.to_mapping()})


def optional_camera(cfg: Mapping[str, Any]) -> CameraIntrinsics | None:
    """``camera.width, height, K[, dist, distortion_model]`` of rmc-nominal; None when
    ``camera.K`` is not given."""
    c = Section(cfg, "camera")
    if c.mapping.get("K") is None:
        return None
    try:
        return CameraIntrinsics(c.int("width", min=1), c.int("height", min=1),
                                c.array("K", (3, 3)),
                                np.array(c.mapping.get("dist") or [], dtype=float),
                                c.str("distortion_model", "plumb_bob",
                                      choices=tuple(DISTORTION_MODELS)))
    except ValueError as exc:
        raise ConfigError(f"camera: {exc}") from None


def bag_topics(cfg: Mapping[str, Any]) -> BagTopics:
    """``topics.joints``, ``topics.image``, ``topics.camera_info`` of rmc-import."""
    c = Section(cfg, "topics")
    return BagTopics(c.str("joints"), c.str("image"), c.str("camera_info"))


def image_rectified(cfg: Mapping[str, Any]) -> bool | None:
    """``image_rectified`` of rmc-import: true, false, or auto (None: by the topic's name)."""
    v = cfg.get("image_rectified", "auto")
    if v == "auto" or v is None:
        return None
    if isinstance(v, bool):
        return v
    raise ConfigError(f"image_rectified: expected auto, true or false, got {v!r}")


def time_offset(cfg: Mapping[str, Any]) -> tuple[float | None, float]:
    """``time_offset_s`` (a number of seconds, or auto: None) and ``max_time_offset_s`` of
    rmc-import."""
    v = cfg.get("time_offset_s", 0.0)
    top = Section(cfg)
    limit = top.float("max_time_offset_s", 2.0, positive=True)
    if v == "auto":
        return None, limit
    try:
        return top.float("time_offset_s", 0.0), limit
    except ConfigError:
        raise ConfigError(f"time_offset_s: expected a number of seconds or auto, got {v!r}"
                          ) from None


def image_bits(cfg: Mapping[str, Any]) -> int | None:
    """``image_bits`` of rmc-import: the bits a 16-bit image's samples hold, or auto (None)."""
    v = cfg.get("image_bits", "auto")
    if v == "auto" or v is None:
        return None
    if isinstance(v, int) and not isinstance(v, bool) and v in IMAGE_BITS:
        return v
    raise ConfigError(f"image_bits: expected auto or one of {', '.join(map(str, IMAGE_BITS))}, "
                      f"got {v!r}")


def still_options(cfg: Mapping[str, Any]) -> StillOptions:
    """``settle_s`` and ``still.*`` of rmc-import (the top level)."""
    c = Section(cfg.get("still"), "still")
    return StillOptions(Section(cfg).float("settle_s", positive=True),
                        c.float("velocity_tol_rad_s", positive=True),
                        c.float("position_tol_rad", positive=True),
                        c.str("method", choices=STILL_METHODS))


def joint_names(cfg: Mapping[str, Any]) -> tuple[str, ...]:
    """``joints``: the joint-state names of joints 1..7, in the robot's order."""
    names = cfg.get("joints")
    if not isinstance(names, (list, tuple)) or len(names) != N_JOINTS or \
            len({str(n) for n in names}) != N_JOINTS:
        raise ConfigError(f"joints: expected {N_JOINTS} distinct joint names (joints 1..7 in "
                          f"the robot's order), got {names!r}")
    return tuple(str(n) for n in names)


def plan_settings(cfg: Mapping[str, Any]) -> PlanSettings:
    """configs/plan -> `rmc.plan.PlanSettings` (its view limits in radians; ranges are checked
    by `PlanSettings`, ``plan.occlusion`` is the entry point's)."""
    p = Section(cfg, "plan")
    limits = ViewLimits(margin_px=p.float("margin_px"),
                        max_angle_rad=float(np.deg2rad(p.float("max_angle_deg"))),
                        joint_margin_rad=p.float("margin_rad"),
                        floor_clearance_m=p.float("floor_clearance_m"))
    return PlanSettings(candidates=p.int("candidates"), index=p.str("index"), limits=limits,
                        max_draws=p.int("max_draws"), screen=p.int("screen"),
                        max_passes=p.int("max_passes"), rel_tol=p.float("rel_tol"),
                        random_draws=p.int("random_draws"), curve_points=p.int("curve_points"))
