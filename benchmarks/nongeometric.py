"""The non-geometric study's sweep (docs/nongeometric.md): where geometric calibration stops.

    .venv/bin/python benchmarks/nongeometric.py --out outputs/nongeometric
    .venv/bin/python docs/figures/make_nongeometric.py outputs/nongeometric/summary.csv

For every joint compliance magnitude, transmission-ratio error and seed it simulates the default
scenario (configs: the WAM, the default camera, random DH errors of configs/errors/random.yaml,
joint noise 1e-4 rad, 40 identification + 20 held-out random visible poses) with
`sim.simulate.simulate_dataset` (``render=False``: the very true robot, poses, joint noise and
gravity equilibrium that ``rmc-calibrate seed=S errors.joint_compliance_rad_per_Nm=C
errors.transmission_ratio=R`` renders), measures it without images (`sim.synthetic`: Gaussian
pose noise of the size the rendered measurement has; its own generator, the fifth child of the
seed's SeedSequence), and calibrates it with every joint model in both modes. One JSON line per
calibration on stdout, and ``summary.csv`` (one row per calibration) in ``--out``.
"""

from __future__ import annotations

import argparse
import json
import time
from pathlib import Path

import numpy as np

from rmc.dataset import atomic_write_text
from rmc.identify import IdentifyOptions
from rmc.joint_model import JOINT_MODELS
from sim import config
from sim.simulate import simulate_dataset
from sim.synthetic import PoseNoise, calibrate_without_images, measured_poses
from sim.truth import JointErrors, WithJointErrors

COLUMNS = ("compliance_rad_per_Nm", "transmission_ratio", "seed", "mode", "joint_model", "rank",
           "unidentified_joint", "validation_relative_mm", "validation_absolute_mm",
           "floor_relative_mm", "floor_absolute_mm", "truth_relative_mm", "truth_absolute_mm",
           "truth_relative_deg", "nominal_truth_relative_mm", "seconds")


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__,
                                 formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--out", type=Path, default=Path("outputs/nongeometric"))
    ap.add_argument("--compliance", type=float, nargs="*",
                    default=[0.0, 2.5e-5, 5e-5, 1e-4, 2e-4], help="rad/(N m) magnitudes")
    ap.add_argument("--ratio", type=float, nargs="*", default=[0.0, 5e-4, 1e-3],
                    help="transmission-ratio error magnitudes (1)")
    ap.add_argument("--seeds", type=int, nargs="*", default=[0, 1, 2])
    ap.add_argument("--modes", nargs="*", default=["relative", "absolute"])
    ap.add_argument("--poses", type=int, default=40, help="identification poses")
    ap.add_argument("--validation", type=int, default=20, help="held-out poses")
    args = ap.parse_args()

    robot = config.robot_spec(config.load_group("robot", "wam"))
    cam, board = config.load_group("camera", "default"), config.load_group("board", "default")
    rig = (robot, config.camera_placement(cam), config.camera_intrinsics(cam),
           config.board_spec(board), config.plate_spec(board),
           config.noise_spec(config.load_group("noise", "default")))
    geometric = config.error_model(config.load_group("errors", "random"))
    rows = []
    for c in args.compliance:
        for rho in args.ratio:
            errors = WithJointErrors(geometric, JointErrors(c, rho))
            for seed in args.seeds:
                sim = simulate_dataset(*rig, errors, seed, args.poses + args.validation,
                                       render=False)
                rng = np.random.default_rng(np.random.SeedSequence(seed).spawn(5)[4])
                T_meas = measured_poses(sim.T_cam_board, PoseNoise(), rng)
                for mode in args.modes:
                    for jm in JOINT_MODELS:
                        t = time.perf_counter()
                        r = calibrate_without_images(
                            sim, T_meas, args.poses, IdentifyOptions(mode=mode, joint_model=jm,
                                                                     seed=seed),
                            robot.joint_limits_rad)
                        va, tr = r.validation.validation_after, r.truth
                        ident = r.identification
                        row = {
                            "compliance_rad_per_Nm": c, "transmission_ratio": rho,
                            "seed": seed, "mode": mode, "joint_model": jm, "rank": ident.rank,
                            "unidentified_joint": " ".join(
                                n for n in ident.unidentified if "." in n and
                                n.split(".")[1] in ("ratio", "compliance")),
                            "validation_relative_mm": va.relative_position_mm,
                            "validation_absolute_mm": va.absolute_position_mm,
                            "floor_relative_mm": tr.true_model_vs_measurements
                            .relative_position_mm,
                            "floor_absolute_mm": tr.true_model_vs_measurements
                            .absolute_position_mm,
                            "truth_relative_mm": tr.calibrated_vs_truth.relative_position_mm,
                            "truth_absolute_mm": tr.calibrated_vs_truth.absolute_position_mm,
                            "truth_relative_deg": tr.calibrated_vs_truth
                            .relative_orientation_deg,
                            "nominal_truth_relative_mm": tr.nominal_vs_truth
                            .relative_position_mm,
                            "seconds": round(time.perf_counter() - t, 3)}
                        rows.append(row)
                        print(json.dumps(row), flush=True)
    args.out.mkdir(parents=True, exist_ok=True)
    lines = [",".join(COLUMNS)] + [",".join(str(r[k]) for k in COLUMNS) for r in rows]
    atomic_write_text(args.out / "summary.csv", "\n".join(lines) + "\n")


if __name__ == "__main__":
    main()
