"""Speed of the simulated joint errors: one JSON line per case (no Hydra start-up).

    .venv/bin/python benchmarks/gravity.py [--repeats 5]

Cases: compiling the scene of a table (the simulator builds the true and the nominal one),
MuJoCo's gravity torques per pose, and the compliant joints' equilibrium (errors=nongeometric
at seed 0) for N poses, with the iterations it took and its residual.
"""

from __future__ import annotations

import argparse
import json
import time

import numpy as np

from sim import config
from sim.gravity import GravityModel, joint_equilibrium
from sim.scene import build_scene
from sim.truth import true_robot


def _best(repeats: int, f, *args) -> float:
    times = []
    for _ in range(repeats):
        t = time.perf_counter()
        f(*args)
        times.append(time.perf_counter() - t)
    return min(times)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--repeats", type=int, default=5)
    ap.add_argument("--poses", type=int, nargs="*", default=[60, 600])
    args = ap.parse_args()
    robot = config.robot_spec(config.load_group("robot", "wam"))
    cam, board = config.load_group("camera", "default"), config.load_group("board", "default")
    truth = true_robot(robot, config.camera_placement(cam),
                       config.error_model(config.load_group("errors", "nongeometric")),
                       np.random.default_rng(0))
    parts = (robot, config.camera_intrinsics(cam), config.board_spec(board),
             config.plate_spec(board))
    t = _best(args.repeats, build_scene, truth.true, *parts)
    print(json.dumps({"case": "build_scene", "seconds": round(t, 5)}))
    gravity = GravityModel(build_scene(truth.true, *parts).model)
    lo, hi = robot.joint_limits_rad.T
    for n in args.poses:
        q = np.random.default_rng(1).uniform(lo, hi, (n, 7))
        t = _best(args.repeats, gravity.torques, q)
        print(json.dumps({"case": "gravity_torques", "poses": n, "seconds": round(t, 5),
                          "us_per_pose": round(t / n * 1e6, 2)}))
        c, rho = truth.joint_compliance_rad_per_Nm, truth.transmission_ratio
        t = _best(args.repeats, joint_equilibrium, gravity, q, c, rho)
        eq = joint_equilibrium(gravity, q, c, rho)
        print(json.dumps({"case": "joint_equilibrium", "poses": n, "seconds": round(t, 5),
                          "iterations": eq.iterations, "residual_rad": eq.residual_rad}))


if __name__ == "__main__":
    main()
