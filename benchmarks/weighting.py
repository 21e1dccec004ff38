"""Weighted against unweighted identification on the same image-free measurements.

    .venv/bin/python benchmarks/weighting.py [--seeds 0 1 2 3 4 5 6 7] [--distance 1 2]

For every camera distance factor and seed it simulates the default scenario (configs: the WAM,
the default camera moved away from its target by the factor horizontally at its own height,
random DH errors of configs/errors/random.yaml, joint noise 1e-4 rad, 40 identification + 20
held-out random visible poses; `sim.simulate.simulate_dataset` with ``render=False``), measures
it without images (`sim.synthetic.measured_poses`: the rendered default's pose noise, scaled
as a camera at ``k`` times the distance sees it: lateral position and rotation by ``k``,
depth by ``k^2``) and hands the identifier that noise's covariance, as the measurement would.
Each pose set is identified relative and absolute, ``identify.weighting=none`` and
``per_view`` (the measured covariances at a scale plus joint noise, both components estimated;
docs/method.md §11). One JSON line per identification, then one per (distance, mode,
weighting) with the medians over the seeds of the held-out error against the truth.
"""

from __future__ import annotations

import argparse
import json

import numpy as np

from rmc.geometry import so3_log, so3_right_jacobian
from rmc.identify import IdentifyOptions, identify
from rmc.metrics import truth_comparison
from sim import config
from sim.simulate import simulate_dataset
from sim.synthetic import PoseNoise, measured_poses


def pose_covariance(T_meas: np.ndarray, noise: PoseNoise) -> np.ndarray:
    """Covariance of ``[t, r]`` (measurements.csv's coordinates) of `measured_poses`' noise:
    the body-frame rotation noise ``dr_b`` is ``Jr(r) dr`` in rotation-vector coordinates."""
    n = T_meas.shape[0]
    C = np.zeros((n, 6, 6))
    C[:, :3, :3] = np.diag(np.square(noise.position_sigma_m))
    Jinv = np.linalg.inv(so3_right_jacobian(so3_log(T_meas[:, :3, :3])))
    C[:, 3:, 3:] = Jinv @ np.diag(np.square(noise.rotation_sigma_rad)) @ np.swapaxes(Jinv, 1, 2)
    return C


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__,
                                 formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--seeds", type=int, nargs="*", default=list(range(8)))
    ap.add_argument("--distance", type=float, nargs="*", default=[1.0, 2.0],
                    help="camera distance factors")
    ap.add_argument("--poses", type=int, default=40)
    ap.add_argument("--validation", type=int, default=20)
    args = ap.parse_args()
    robot = config.robot_spec(config.load_group("robot", "wam"))
    board = config.load_group("board", "default")
    errors = config.error_model(config.load_group("errors", "random"))
    noise_spec = config.noise_spec(config.load_group("noise", "default"))
    base = PoseNoise()
    rows = []
    for k in args.distance:
        cam = dict(config.load_group("camera", "default"))
        pos, target = np.array(cam["position_base_m"]), np.array(cam["target_base_m"])
        pos[:2] = target[:2] + k * (pos[:2] - target[:2])
        cam["position_base_m"] = pos.tolist()
        sigma_p = np.array(base.position_sigma_m) * np.array([k, k, k * k])
        noise = PoseNoise(tuple(sigma_p), tuple(np.array(base.rotation_sigma_rad) * k))
        for seed in args.seeds:
            sim = simulate_dataset(robot, config.camera_placement(cam),
                                   config.camera_intrinsics(cam), config.board_spec(board),
                                   config.plate_spec(board), noise_spec, errors, seed,
                                   args.poses + args.validation, render=False)
            rng = np.random.default_rng(np.random.SeedSequence(seed).spawn(5)[4])
            T_meas = measured_poses(sim.T_cam_board, noise, rng)
            C = pose_covariance(T_meas, noise)
            q = np.asarray(sim.q_commanded_rad)
            cal, val = slice(0, args.poses), slice(args.poses, None)
            for mode in ("relative", "absolute"):
                for weighting in ("none", "per_view"):
                    res = identify(sim.nominal_dh, q[cal], T_meas[cal],
                                   IdentifyOptions(mode=mode, weighting=weighting, seed=seed),
                                   robot.joint_limits_rad, covariance=C[cal])
                    tr = truth_comparison(sim.nominal_dh, res.calibrated_parameters, q[val],
                                          np.asarray(sim.T_cam_board_commanded)[val],
                                          T_meas[val]).calibrated_vs_truth
                    row = {"distance": k, "seed": seed, "mode": mode, "weighting": weighting,
                           "truth_mm": tr.relative_position_mm,
                           "truth_deg": tr.relative_orientation_deg,
                           "truth_absolute_mm": tr.absolute_position_mm,
                           "measurement_scale": res.measurement_scale,
                           "joint_sigma_rad": res.joint_sigma_rad,
                           "outliers": len(res.outlier_views)}
                    rows.append(row)
                    print(json.dumps(row), flush=True)
    for k in args.distance:
        for mode in ("relative", "absolute"):
            for weighting in ("none", "per_view"):
                sel = [r for r in rows if r["distance"] == k and r["mode"] == mode
                       and r["weighting"] == weighting]
                print(json.dumps({"summary": True, "distance": k, "mode": mode,
                                  "weighting": weighting, "seeds": len(sel),
                                  "median_truth_mm": float(np.median([r["truth_mm"]
                                                                      for r in sel])),
                                  "median_truth_deg": float(np.median([r["truth_deg"]
                                                                       for r in sel]))}),
                      flush=True)


if __name__ == "__main__":
    main()
