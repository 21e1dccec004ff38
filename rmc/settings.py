"""Typed values from plain configuration mappings, with errors that name the key.

The Hydra apps hand `OmegaConf.to_container` output (plain dicts) to functions that build
the core's typed settings; a value of the wrong type or out of range is a `ConfigError`
like ``poses.max_angle_deg: expected a number, got 'abc'``.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from typing import Any

import numpy as np

from .camera import CameraIntrinsics
from .dh import N_JOINTS
from .exceptions import ConfigError
from .geometry import invert, look_at
from .identify import INTRINSICS, RESIDUALS, WEIGHTINGS, IdentifyOptions
from .residuals import MODES, PAIRINGS  # noqa: F401  (choices of the keys)
from .robot import RobotSpec, robot_from_config
from .targets import Target, target_from_mapping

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
    return robot_from_config(c.str("name"), c.array("joint_rows_deg_m", (N_JOINTS, 4)),
                             c.array("mount_row_deg_m", (4,)),
                             c.array("joint_limits_rad", (N_JOINTS, 2)), radius)


def camera_intrinsics(cfg: Mapping[str, Any]) -> CameraIntrinsics:
    """configs/camera: the MuJoCo camera's intrinsics (DESIGN.md §5)."""
    c = Section(cfg, "camera")
    return CameraIntrinsics.from_fovy(c.int("width", min=1), c.int("height", min=1),
                                      c.float("fovy_deg", min=1e-3, max=179.0))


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
    return invert(look_at(c.array("position_base_m", (3,)), c.array("target_base_m", (3,)),
                          c.array("up_base", (3,), (0.0, 0.0, 1.0))))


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
                           weighting=i.str("weighting", "auto", choices=WEIGHTINGS),
                           outlier_p=i.float("outlier_p", 1e-3, min=0.0, max=0.5),
                           residual=i.str("residual", "pose", choices=RESIDUALS),
                           intrinsics=i.str("intrinsics", "fixed", choices=INTRINSICS))
