"""Fixtures of the simulator tests: the default configs as typed values, scenes built once."""

from __future__ import annotations

import numpy as np
import pytest

from rmc.geometry import invert
from rmc.robot import nominal_table
from sim import config
from sim.scene import build_scene


@pytest.fixture(scope="session")
def robot():
    return config.robot_spec(config.load_group("robot", "wam"))


@pytest.fixture(scope="session")
def camera_cfg():
    return config.load_group("camera", "default")


@pytest.fixture(scope="session")
def camera(camera_cfg):
    return config.camera_intrinsics(camera_cfg)


@pytest.fixture(scope="session")
def placement(camera_cfg):
    return config.camera_placement(camera_cfg)


@pytest.fixture(scope="session")
def board():
    return config.board_spec(config.load_group("board", "default"))


@pytest.fixture(scope="session")
def plate():
    return config.plate_spec(config.load_group("board", "default"))


@pytest.fixture(scope="session")
def nominal_dh(robot, placement):
    return nominal_table(robot, invert(placement.T_base_cam()))


@pytest.fixture(scope="session")
def nominal_scene(nominal_dh, robot, camera, board, plate):
    return build_scene(nominal_dh, robot, camera, board, plate)


@pytest.fixture(scope="session")
def rng_factory():
    return lambda seed: np.random.default_rng(seed)


@pytest.fixture(scope="session")
def args(robot, placement, camera, board, plate):
    """The keyword arguments of `sim.simulate.simulate_dataset` for the default rig (random
    errors, default noise): the simulate and stream tests'."""
    errors = config.error_model(config.load_group("errors", "random"))
    noise = config.noise_spec(config.load_group("noise", "default"))
    return dict(robot=robot, placement=placement, camera=camera, board=board, plate=plate,
                noise=noise, errors=errors)
