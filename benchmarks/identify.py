"""Identification speed: one JSON line per case, the core alone (no Hydra start-up).

    .venv/bin/python benchmarks/identify.py [--repeats 7] [--cases pose pixels]

Each case identifies the WAM from N poses of a truth with Table II-sized random errors and
small measurement noise, as `rmc-identify` does (including the structural-rank check and the
view-level outlier test at its default). Pose cases run unweighted and, with per-view pose
covariances, weighted (two variance components estimated); pixel cases bundle-adjust 40 views
x 54 corners (0.1 px noise), weighted (pixel and joint noise estimated), with the intrinsics
fixed and free. Wall-clock and CPU-time (all threads of the process) medians: on a loaded
machine compare runs made together, and the CPU times.
"""

from __future__ import annotations

import argparse
import json
import time
import tracemalloc
from pathlib import Path

import numpy as np
import yaml

from rmc.camera import CameraIntrinsics, project
from rmc.dh import IS_ANGLE, forward_kinematics
from rmc.geometry import invert, look_at, so3_exp, transform
from rmc.identify import IdentifyOptions, identify
from rmc.pixels import CornerObservations
from rmc.robot import nominal_table, robot_from_config
from rmc.targets import BoardSpec

CONFIGS = Path(__file__).resolve().parents[1] / "configs"


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--repeats", type=int, default=7)
    ap.add_argument("--poses", type=int, nargs="*", default=[40, 400, 4000])
    ap.add_argument("--views", type=int, default=40, help="views of the pixel cases")
    ap.add_argument("--cases", nargs="*", choices=("pose", "pixels"), default=["pose", "pixels"])
    args = ap.parse_args()
    r = yaml.safe_load((CONFIGS / "robot/wam.yaml").read_text())
    c = yaml.safe_load((CONFIGS / "camera/default.yaml").read_text())
    robot = robot_from_config(r["name"], r["joint_rows_deg_m"], r["mount_row_deg_m"],
                              r["joint_limits_rad"], r["link_radius_m"])
    nominal = nominal_table(robot, invert(look_at(c["position_base_m"], c["target_base_m"])))
    rng = np.random.default_rng(0)
    true = nominal + np.where(IS_ANGLE, rng.normal(0, 0.01, 36), rng.normal(0, 0.005, 36))
    lo, hi = robot.joint_limits_rad.T
    def run(label: dict, q, T, opts, **kw) -> None:
        times, cpu = [], []
        for _ in range(args.repeats):
            t0, c0 = time.perf_counter(), time.process_time()
            res = identify(nominal, q, T, opts, robot.joint_limits_rad, **kw)
            times.append(time.perf_counter() - t0)
            cpu.append(time.process_time() - c0)
        tracemalloc.start()
        identify(nominal, q, T, opts, robot.joint_limits_rad, **kw)
        peak = tracemalloc.get_traced_memory()[1]
        tracemalloc.stop()
        print(json.dumps({**label, "identify_ms": round(1e3 * float(np.median(times)), 2),
                          "cpu_ms": round(1e3 * float(np.median(cpu)), 2),
                          "iterations": res.iterations, "rank": res.rank,
                          "outliers": len(res.outlier_views),
                          "outlier_sigmas": [round(o.normalised_residual, 2)
                                             for o in res.outlier_views],
                          "joint_sigma_rad": res.joint_sigma_rad,
                          "peak_mb": round(peak / 2**20, 2)}), flush=True)

    for mode in ("relative", "absolute"):
        for weighting in ("none", "per_view"):
            for n in args.poses if "pose" in args.cases else ():
                q = rng.uniform(lo, hi, (n, 7))
                noise = transform(so3_exp(rng.normal(0, 1e-4, (n, 3))),
                                  rng.normal(0, 1e-4, (n, 3)))
                T = forward_kinematics(true, q) @ noise
                cov = np.broadcast_to(np.eye(6) * 1e-8, (n, 6, 6))  # the noise drawn above
                run({"mode": mode, "weighting": weighting, "poses": n}, q, T,
                    IdentifyOptions(mode=mode, weighting=weighting),
                    covariance=cov if weighting == "per_view" else None)

    if "pixels" not in args.cases:
        return
    camera = CameraIntrinsics.from_fovy(c["width"], c["height"], c["fovy_deg"])
    board = BoardSpec(9, 6, 0.035)
    X = board.object_points()
    q_all = rng.uniform(lo, hi, (2000, 7))
    T_all = forward_kinematics(true, q_all)
    uv = project(camera, T_all, X)
    inside = np.all(np.isfinite(uv), axis=(1, 2)) & np.all(
        (uv[..., 0] > 0) & (uv[..., 0] < camera.width - 1) & (uv[..., 1] > 0)
        & (uv[..., 1] < camera.height - 1), axis=1)
    rows = np.flatnonzero(inside)[:args.views]
    uv = uv[rows] + rng.normal(0, 0.1, uv[rows].shape)
    n, k = rows.size, X.shape[0]
    corners = CornerObservations(np.repeat(np.arange(n), k), np.tile(np.arange(k), n),
                                 uv.reshape(-1, 2), X, camera)
    for intrinsics in ("fixed", "free"):
        run({"mode": "pixels", "intrinsics": intrinsics, "views": n, "corners": n * k},
            q_all[rows], T_all[rows],
            IdentifyOptions(mode="absolute", residual="pixels", intrinsics=intrinsics),
            corners=corners)


if __name__ == "__main__":
    main()
