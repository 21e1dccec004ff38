"""Typed values from plain configuration mappings (a YAML file or ``OmegaConf.to_container``).

One function per config group of ``configs/``; each reads exactly the keys of that group's
files and converts units where a key says so (``*_deg*`` to radians).
"""

from __future__ import annotations

from collections.abc import Mapping
from pathlib import Path
from typing import Any

import yaml

from rmc.exceptions import ConfigError
from rmc.resources import CONFIG_DIR as _CONFIG_DIR
from rmc.settings import Section, board_spec, camera_intrinsics, robot_spec  # noqa: F401

from .noise import NoiseSpec
from .scene import PlateSpec
from .truth import CameraPlacement, ErrorModel, RandomErrors, TableErrors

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
    return CameraPlacement(tuple(c.array("position_base_m", (3,))),
                           tuple(c.array("target_base_m", (3,))),
                           tuple(c.array("up_base", (3,), (0.0, 0.0, 1.0))),
                           err.float("position_sigma_m", 0.0, min=0.0),
                           err.float("angle_sigma_rad", 0.0, min=0.0))


def plate_spec(cfg: Mapping[str, Any]) -> PlateSpec:
    """configs/board: the plate's margin and thickness."""
    c = Section(cfg, "board")
    return PlateSpec(c.float("margin_m", min=0.0), c.float("thickness_m", positive=True))


def noise_spec(cfg: Mapping[str, Any]) -> NoiseSpec:
    """configs/noise."""
    c = Section(cfg, "noise")
    return NoiseSpec(c.float("joint_sigma_rad", min=0.0), c.float("pixel_sigma", min=0.0),
                     c.float("blur_sigma_px", min=0.0), c.float("light_jitter", min=0.0))


def error_model(cfg: Mapping[str, Any]) -> ErrorModel:
    """configs/errors: ``kind: random`` or ``kind: table``."""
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
