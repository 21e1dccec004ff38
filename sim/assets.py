"""Regenerate the model folder ``assets/wam/`` from the configs: ``python -m sim.assets``.

The committed XML is this module's output for the nominal robot (configs/robot/wam.yaml),
camera (configs/camera/default.yaml) and board (configs/board/default.yaml); a test checks that
they still agree.
"""

from __future__ import annotations

import sys
from pathlib import Path

from rmc.dh import DHTable
from rmc.geometry import invert
from rmc.resources import ASSET_DIR as _ASSET_DIR
from rmc.robot import nominal_table

from . import config
from .scene import asset_files, write_asset_folder

#: The model folder: the repository's assets/wam (editable install) or the wheel's copy.
ASSET_DIR = _ASSET_DIR


def nominal_asset_files(config_dir: str | Path = config.CONFIG_DIR) -> dict[str, bytes]:
    """The model folder's files for the default configs, by file name."""
    return asset_files(*_nominal(config_dir))


def _nominal(config_dir):
    robot = config.robot_spec(config.load_group("robot", "wam", config_dir))
    cam_cfg = config.load_group("camera", "default", config_dir)
    board_cfg = config.load_group("board", "default", config_dir)
    dh: DHTable = nominal_table(robot,
                                invert(config.camera_placement(cam_cfg).T_base_cam()))
    return (dh, robot, config.camera_intrinsics(cam_cfg), config.board_spec(board_cfg),
            config.plate_spec(board_cfg))


def main(folder: str | Path = ASSET_DIR) -> None:
    """Write the nominal model folder (default: ``assets/wam/``)."""
    for path in write_asset_folder(folder, *_nominal(config.CONFIG_DIR)):
        print(path)


if __name__ == "__main__":
    main(*sys.argv[1:2])
