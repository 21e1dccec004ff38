"""Eye-in-hand against eye-to-hand on the default run's poses, measured without images.

    .venv/bin/python benchmarks/eye_in_hand.py [--seeds 10] [--pixel-sigma 0.009]
                                               [--setups eye_in_hand eye_to_hand]

For each setup and seed: the default ``rmc-calibrate`` scenario (composed as the command
composes it, ``setup=...``, ``seed=...``), its true robot, random visible poses and joint noise
(`sim.simulate.simulate_dataset` with ``render=False``: the rendered run's own poses), and each
camera view measured with the Gaussian noise of PnP on ideal corners,

    [t, r] ~ N([t, r]_true, s^2 (J^T J)^-1)        (J: the corners' projections by [t, r])

at ``s = --pixel-sigma`` (0.009 px per coordinate: the rendered default views' PnP errors
against the truth have this size); the identifier is handed the covariance the measurement
states (its 0.02 px corner-noise floor, `rmc.measure.pose`), inverted for eye-in-hand
(`rmc.setup.chain_pose`, `rmc.setup.chain_covariance`), and runs with the command's options
(per-view weights: the measured covariance at a scale plus joint noise). Validation as
`rmc.pipeline`: the held-out relative error against the measurements and against the truth,
the noise floor (the true robot against the measurements), and what only a simulation knows:

* ``predicted_truth_mm``: the held-out error against the truth that the estimate's own
  covariance predicts, ``sqrt(mean_pairs tr(J_p Sigma J_p^T))`` (J_p: the position rows);
* ``z_rms``, ``within_3_sigma``: the identified errors against the injected ones in units of
  their sigma (7.theta and 7.d against their sums with n.theta, n.d);
* ``cross_term``: ``(after^2 - truth^2 - floor^2) / (2 floor^2)``, the held-out noise along
  the model's error (mean 0 when the validation noise is independent of the calibration).

One JSON line per identification, then one per setup with the RMS and shares over the seeds.
"""

from __future__ import annotations

import argparse
import json

import numpy as np
from hydra import compose, initialize_config_dir

from rmc.apps.calibrate import settings_from_config
from rmc.dh import parameter_index
from rmc.geometry import pose_from_vector, pose_vector
from rmc.identify import identify
from rmc.measure.pose import SIGMA_FLOOR_PX, white_noise_covariance
from rmc.metrics import truth_comparison, validate
from rmc.pose_errors import Pairing
from rmc.residuals import identification_jacobian
from rmc.setup import chain_covariance, chain_pose
from sim.config import CONFIG_DIR
from sim.simulate import simulate_dataset


def one_run(setup: str, seed: int, sigma_px: float) -> dict:
    """One image-free calibration of the default scenario (module docstring)."""
    with initialize_config_dir(config_dir=str(CONFIG_DIR), version_base=None):
        s = settings_from_config(compose("rmc_calibrate",
                                         overrides=[f"setup={setup}", f"seed={seed}"]))
    sim = simulate_dataset(s.robot, s.placement, s.camera, s.board, s.plate, s.noise, s.errors,
                           s.seed, s.n_calibration + s.n_validation, view_limits=s.view_limits,
                           render=False, occlusion=s.occlusion, render_spec=s.render,
                           n_validation=s.n_validation)
    T_true = np.asarray(sim.T_cam_board)
    C = white_noise_covariance(T_true, s.board.object_points(), s.camera, sigma_px)
    # moved by N(0, C) on [t, r]
    xi = np.random.default_rng(np.random.SeedSequence(seed, spawn_key=(9,))).standard_normal(
        (len(C), 6))
    T_view = pose_from_vector(pose_vector(T_true) + np.einsum("nij,nj->ni",
                                                              np.linalg.cholesky(C), xi))
    T = chain_pose(setup, T_view)
    cov = chain_covariance(setup, T_view, C * (max(SIGMA_FLOOR_PX, sigma_px) / sigma_px) ** 2)
    q, tau = np.asarray(sim.q_commanded_rad), np.asarray(sim.tau_nominal_Nm)
    cal, val = slice(0, s.n_calibration), slice(s.n_calibration, None)
    opt = s.identify
    ident = identify(sim.nominal_dh, q[cal], T[cal], opt, s.robot.joint_limits_rad, tau[cal],
                     covariance=cov[cal])
    model = ident.calibrated_parameters
    pairing = Pairing(opt.pairs)
    after = validate(sim.nominal_dh, model, q[cal], T[cal], q[val], T[val], pairing,
                     tau[cal], tau[val]).validation_after
    t = truth_comparison(sim.nominal_dh, model, q[val],
                         chain_pose(setup, np.asarray(sim.T_cam_board_commanded))[val], T[val],
                         pairing, tau[val])
    truth, floor = t.calibrated_vs_truth, t.true_model_vs_measurements
    ok = np.asarray(ident.identified)[:36]
    injected = np.asarray(sim.injected_errors, dtype=float).copy()
    for kept, removed in (("7.theta", "n.theta"), ("7.d", "n.d")):
        injected[parameter_index(kept)] += injected[parameter_index(removed)]
    z = (np.asarray(ident.error)[:36] - injected)[ok] / np.asarray(ident.std)[:36][ok]
    Jp = identification_jacobian(model, q[val], None, "relative", opt.pairs)[:, ident.identified]
    Sigma = ident.covariance[np.ix_(ident.identified, ident.identified)]
    var = np.einsum("ij,jk,ik->i", Jp, Sigma, Jp).reshape(-1, 6)[:, :3].sum(axis=1)
    fp = floor.relative_position_mm
    return {"setup": setup, "seed": seed, "truth_mm": truth.relative_position_mm,
            "truth_deg": truth.relative_orientation_deg,
            "predicted_truth_mm": float(np.sqrt(var.mean()) * 1e3),
            "floor_mm": fp, "ratio_position": after.relative_position_mm / fp,
            "ratio_orientation": after.relative_orientation_deg / floor.relative_orientation_deg,
            "cross_term": (after.relative_position_mm**2 - truth.relative_position_mm**2
                           - fp**2) / (2 * fp**2),
            "z_rms": float(np.sqrt(np.mean(z**2))),
            "within_3_sigma": float(np.mean(np.abs(z) < 3)),
            "measurement_scale": ident.measurement_scale,
            "joint_sigma_rad": ident.joint_sigma_rad, "outliers": len(ident.outlier_views)}


def summary(setup: str, rows: list[dict], sigma_px: float) -> dict:
    """RMS and shares over the seeds of one setup (module docstring)."""
    def col(k):
        return np.array([r[k] for r in rows])

    def rms(k):
        return float(np.sqrt(np.mean(col(k) ** 2)))

    cross = col("cross_term")
    return {"summary": True, "setup": setup, "seeds": len(rows), "pixel_sigma_px": sigma_px,
            "truth_mm_rms": rms("truth_mm"), "predicted_truth_mm_rms": rms("predicted_truth_mm"),
            "truth_deg_rms": rms("truth_deg"), "z_rms": rms("z_rms"),
            "within_3_sigma": float(col("within_3_sigma").mean()),
            "cross_term_mean": float(cross.mean()),
            "cross_term_sem": float(cross.std(ddof=1) / np.sqrt(len(rows))),
            "share_within_1_2x": float(np.mean((col("ratio_position") <= 1.2)
                                               & (col("ratio_orientation") <= 1.2))),
            "floor_mm_median": float(np.median(col("floor_mm")))}


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__,
                                 formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--seeds", type=int, default=10, help="seeds 0..N-1")
    ap.add_argument("--pixel-sigma", type=float, default=0.009,
                    help="corner noise of the drawn PnP errors, px per coordinate")
    ap.add_argument("--setups", nargs="*", default=["eye_in_hand", "eye_to_hand"])
    args = ap.parse_args()
    for setup in args.setups:
        rows = []
        for seed in range(args.seeds):
            rows.append(one_run(setup, seed, args.pixel_sigma))
            print(json.dumps(rows[-1]), flush=True)
        print(json.dumps(summary(setup, rows, args.pixel_sigma)), flush=True)


if __name__ == "__main__":
    main()
