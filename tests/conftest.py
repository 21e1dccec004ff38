"""Shared fixtures: the WAM of configs/robot/wam.yaml seen from configs/camera/default.yaml."""

from __future__ import annotations

import importlib.util
import os
import sys
from pathlib import Path

import numpy as np
import pytest
import yaml

os.environ.setdefault("MUJOCO_GL", "egl")

from rmc.geometry import invert, look_at  # noqa: E402
from rmc.robot import RobotSpec, nominal_table, robot_from_config  # noqa: E402

REPO = Path(__file__).resolve().parents[1]
CONFIGS = REPO / "configs"


def load_config(relpath: str) -> dict:
    return yaml.safe_load((CONFIGS / relpath).read_text())


def one_line_error(p, prog: str) -> str:
    """The message of a user error as a command prints it (exit status 2, one line of stderr,
    ``prog: error: ...``), without the prefix; ``p`` a subprocess.CompletedProcess."""
    assert p.returncode == 2, (p.returncode, p.stdout, p.stderr)
    lines = p.stderr.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith(f"{prog}: error: "), p.stderr
    return lines[0][len(f"{prog}: error: "):]


@pytest.fixture(scope="session")
def wam() -> RobotSpec:
    c = load_config("robot/wam.yaml")
    return robot_from_config(c["name"], c["joint_rows_deg_m"], c["mount_row_deg_m"],
                             c["joint_limits_rad"], c["link_radius_m"])


@pytest.fixture(scope="session")
def T_cam_base() -> np.ndarray:
    c = load_config("camera/default.yaml")
    return invert(look_at(c["position_base_m"], c["target_base_m"], c["up_base"]))


@pytest.fixture(scope="session")
def nominal(wam, T_cam_base):
    return nominal_table(wam, T_cam_base)


def random_q(robot: RobotSpec, n: int, rng: np.random.Generator) -> np.ndarray:
    lo, hi = robot.joint_limits_rad.T
    return rng.uniform(lo, hi, size=(n, lo.size))


def load_helper(relpath: str):
    """A helper module of the tests by its path under tests/ (e.g. ``rmc/synthetic_chessboard.py``),
    loaded once, whether or not tests/ is a package."""
    path = REPO / "tests" / relpath
    name = path.stem
    if name not in sys.modules:
        spec = importlib.util.spec_from_file_location(name, path)
        mod = importlib.util.module_from_spec(spec)
        sys.modules[name] = mod
        spec.loader.exec_module(mod)
    return sys.modules[name]
