"""Typed values from plain configuration mappings (a YAML file or ``OmegaConf.to_container``).

One function per config group of ``configs/``; each reads exactly the keys of that group's
files and converts units where a key says so (``*_deg*`` to radians).
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import replace
from pathlib import Path
from typing import Any

import yaml

from rmc import settings
from rmc.exceptions import ConfigError
from rmc.resources import CONFIG_DIR as _CONFIG_DIR
from rmc.settings import Section, board_spec, camera_intrinsics, robot_spec  # noqa: F401

from .noise import NoiseSpec
from .occlusion import OCCLUSION_MODES, OcclusionSpec
from .scene import PlateSpec, RenderSpec
from .truth import (
    BoardPlacement,
    CameraPlacement,
    ErrorModel,
    JointErrors,
    RandomErrors,
    TableErrors,
    WithJointErrors,
)

#: The configs folder: the repository's configs/ (editable install) or the wheel's copy.
CONFIG_DIR = _CONFIG_DIR


def load_yaml(path: str | Path) -> dict[str, Any]:
    """A YAML file as a dict."""
    with open(path, encoding="utf-8") as f:
        return yaml.safe_load(f)


def load_group(group: str, name: str = "default", config_dir: str | Path = CONFIG_DIR
               ) -> dict[str, Any]:
    """``configs/<group>/<name>.yaml`` as a dict."""
    return load_yaml(Path(config_dir) / group / f"{name}.yaml")


def camera_placement(cfg: Mapping[str, Any]) -> CameraPlacement:
    """configs/camera: planned pose and placement error."""
    c = Section(cfg, "camera")
    err = c.section("placement_error")
    return CameraPlacement(tuple(settings.placement_m(c, "position_base_m")),
                           tuple(settings.placement_m(c, "target_base_m")),
                           tuple(c.array("up_base", (3,), (0.0, 0.0, 1.0))),
                           err.float("position_sigma_m", 0.0, min=0.0),
                           err.float("angle_sigma_rad", 0.0, min=0.0))


def board_placement(cfg: Mapping[str, Any]) -> BoardPlacement:
    """configs/setup/eye_in_hand.yaml's ``board.placement``: the fixed board in the base
    frame and its placement error."""
    planned = settings.board_placement(Section(cfg, "board").mapping.get("placement"))
    c = Section(cfg, "board").section("placement")
    return BoardPlacement(tuple(planned.position_base_m), tuple(planned.facing_base),
                          None if planned.x_axis_base is None else tuple(planned.x_axis_base),
                          c.float("position_sigma_m", 0.0, min=0.0),
                          c.float("angle_sigma_rad", 0.0, min=0.0))


def rig(cfg: Mapping[str, Any]) -> tuple[str, Any, CameraPlacement | BoardPlacement]:
    """The robot and what stands still, by the config's ``setup``.

    Returns
    -------
    setup : str
    robot : RobotSpec
        configs/robot; for eye-in-hand carrying the camera mount as its row ``n``.
    placement : CameraPlacement or BoardPlacement
        configs/camera's placement, or for eye-in-hand ``board.placement``.
    """
    setup = settings.setup_name(cfg)
    robot = robot_spec(cfg["robot"])
    if setup == "eye_in_hand":
        return setup, replace(robot, mount_row=settings.camera_mount_row(cfg["camera"])), \
            board_placement(cfg["board"])
    return setup, robot, camera_placement(cfg["camera"])


def plate_spec(cfg: Mapping[str, Any]) -> PlateSpec:
    """configs/board: the plate's margin, thickness, texture resolution and print scale."""
    c = Section(cfg, "board")
    texels = c.int("texels_per_square", 64, min=8)
    if texels % 8:
        raise ConfigError(f"board.texels_per_square: expected a multiple of 8, got {texels}")
    return PlateSpec(c.float("margin_m", min=0.0), c.float("thickness_m", positive=True),
                     texels, c.float("print_scale", 1.0, min=0.5, max=2.0))


def render_spec(cfg: Mapping[str, Any]) -> RenderSpec:
    """configs/camera: how its views are rendered (``msaa``, ``supersample``, ``light_*``,
    ``glare_*``)."""
    c = Section(cfg, "camera")
    light_dir = c.mapping.get("light_dir_base")
    return RenderSpec(msaa_samples=8 if c.bool("msaa", True) else 0,
                      supersample=c.int("supersample", 2, min=1),
                      light_dir_base=None if light_dir is None else
                      tuple(c.array("light_dir_base", (3,))),
                      light_scale=c.float("light_scale", 1.0, positive=True),
                      glare_share=c.float("glare_share", 0.0, min=0.0, max=1.0),
                      glare_radius_m=_glare_radius(c))


def _glare_radius(c: Section) -> tuple[float, float]:
    """``camera.glare_radius_m``: [min, max] m, 0 < min <= max (default [0.03, 0.08])."""
    if c.mapping.get("glare_radius_m") is None:
        return (0.03, 0.08)
    lo, hi = c.array("glare_radius_m", (2,))
    if not 0 < lo <= hi:
        raise ConfigError(f"camera.glare_radius_m: expected [min, max] with 0 < min <= max, "
                          f"got [{lo}, {hi}]")
    return (float(lo), float(hi))


def occlusion_spec(cfg: Mapping[str, Any]) -> OcclusionSpec:
    """configs/poses: ``occlusion`` (reject | keep), ``max_hidden_corners``,
    ``occluded_share`` (both null when absent)."""
    c = Section(cfg, "poses")
    mode = c.str("occlusion", "reject", choices=OCCLUSION_MODES)
    m = c.mapping
    return OcclusionSpec(mode,
                         None if m.get("max_hidden_corners") is None else
                         c.int("max_hidden_corners", min=1),
                         None if m.get("occluded_share") is None else
                         c.float("occluded_share", min=0.0, max=1.0))


def noise_spec(cfg: Mapping[str, Any]) -> NoiseSpec:
    """configs/noise."""
    c = Section(cfg, "noise")
    return NoiseSpec(c.float("joint_sigma_rad", min=0.0), c.float("pixel_sigma", min=0.0),
                     c.float("blur_sigma_px", min=0.0), c.float("light_jitter", min=0.0))


def error_model(cfg: Mapping[str, Any]) -> ErrorModel:
    """configs/errors: ``kind: random`` or ``kind: table``, optionally with joint errors
    (``joint_compliance_rad_per_Nm``, ``transmission_ratio``: a magnitude or 7 values)."""
    geometric = _geometric_errors(cfg)
    c = Section(cfg, "errors")
    keys = ("joint_compliance_rad_per_Nm", "transmission_ratio")
    if not any(k in c.mapping for k in keys):
        return geometric
    given = {}
    for key in keys:
        v = c.mapping.get(key, 0.0)
        given[key] = c.float(key, 0.0, min=0.0) if not isinstance(v, (list, tuple)) else \
            c.array(key, (7,))
    try:
        joint = JointErrors(given[keys[0]], given[keys[1]])
    except ValueError as exc:  # "NAME must ..." -> "errors.NAME: must ..."
        name, _, what = str(exc).partition(" ")
        raise ConfigError(f"errors.{name}: {what}") from None
    return WithJointErrors(geometric, joint)


def _geometric_errors(cfg: Mapping[str, Any]) -> RandomErrors | TableErrors:
    c = Section(cfg, "errors")
    kind = c.str("kind", choices=("random", "table"))
    if kind == "random":
        return RandomErrors(c.float("length_sigma_m", min=0.0),
                            c.float("angle_sigma_rad", min=0.0))
    values = c.mapping.get("values") or {}
    if not isinstance(values, Mapping):
        raise ConfigError("errors.values: expected a mapping FRAME.NAME -> error (m, rad)")
    for name, v in values.items():
        c.section("values").float(str(name))
    return TableErrors.from_mapping(values)
