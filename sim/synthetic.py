"""A simulated experiment measured without images: true board poses plus Gaussian pose noise.

Rendering and detecting a view is what takes a calibration's time; where a study asks about the
*model* (which parameters a joint model needs, where geometric calibration stops), the board
poses the measurement would return can be drawn directly. The truth is the simulator's own
(`sim.simulate.simulate_dataset` with ``render=False``: the same true robot, poses, joint noise
and gravity equilibrium a rendered run of the seed has), and a measured pose is the true one
moved by independent Gaussian errors per axis,

    p_meas = p_true + N(0, diag(sigma_p^2))                   (camera frame, m)
    R_meas = R_true exp([N(0, diag(sigma_r^2))]x)             (board frame, rad)

whose default sizes are what the rendered default scenario measures (1920x1440, 1 grey level:
per-axis spread of measured against true poses, 60 views of ``errors=nongeometric`` seed 0):
0.013, 0.013, 0.082 mm (depth the worst) and 0.0089, 0.0098, 0.0021 deg (about the board
normal the best). PnP's real errors are correlated with the board's tilt; this is a stand-in
of the right size, and the joint repeatability (0.11 mm at the board) dominates it anyway.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from rmc.geometry import so3_exp
from rmc.identify import Identification, IdentifyOptions, identify
from rmc.metrics import TruthComparison, Validation, truth_comparison, validate

from .simulate import SimulatedDataset


@dataclass(frozen=True)
class PoseNoise:
    """Per-axis standard deviations of a measured board pose.

    Attributes
    ----------
    position_sigma_m : tuple of 3 float
        Of the board origin, camera-frame axes x, y, z (z: depth), m.
    rotation_sigma_rad : tuple of 3 float
        Of the rotation vector ``log(R_true^T R_meas)``, board-frame axes, rad.
    """

    position_sigma_m: tuple[float, float, float] = (1.3e-5, 1.3e-5, 8.2e-5)
    rotation_sigma_rad: tuple[float, float, float] = tuple(
        np.deg2rad([0.0089, 0.0098, 0.0021]).tolist())

    def __post_init__(self) -> None:
        for name in ("position_sigma_m", "rotation_sigma_rad"):
            v = tuple(float(x) for x in getattr(self, name))
            if len(v) != 3 or not all(x >= 0 for x in v):
                raise ValueError(f"PoseNoise.{name} must be 3 values >= 0, got {v}")
            object.__setattr__(self, name, v)


def measured_poses(T_cam_board: np.ndarray, noise: PoseNoise, rng: np.random.Generator
                   ) -> np.ndarray:
    """True board poses moved by `PoseNoise` (see the module docstring).

    Parameters
    ----------
    T_cam_board : array, shape (n, 4, 4)
        True board poses, camera frame.
    noise : PoseNoise
    rng : numpy.random.Generator
        Drawn from once: positions (n, 3), then rotations (n, 3).

    Returns
    -------
    T_meas : array, shape (n, 4, 4)
    """
    T = np.array(T_cam_board, dtype=float)
    n = T.shape[0]
    dp = rng.normal(0.0, 1.0, (n, 3)) * np.asarray(noise.position_sigma_m)
    dr = rng.normal(0.0, 1.0, (n, 3)) * np.asarray(noise.rotation_sigma_rad)
    T[:, :3, 3] += dp
    T[:, :3, :3] = T[:, :3, :3] @ so3_exp(dr)
    return T


@dataclass(frozen=True)
class ImagelessCalibration:
    """One identification of image-free measurements and what only a simulation knows.

    Attributes
    ----------
    identification : Identification
    validation : Validation
        Against the (synthetic) measurements, identification and held-out poses.
    truth : TruthComparison
        Held-out: each model against the true robot at the commanded joints (at its gravity
        equilibrium), and the true robot against the measurements (the noise floor).
    """

    identification: Identification
    validation: Validation
    truth: TruthComparison


def calibrate_without_images(sim: SimulatedDataset, T_meas: np.ndarray, n_calibration: int,
                             options: IdentifyOptions, joint_limits_rad: np.ndarray | None
                             ) -> ImagelessCalibration:
    """Identify from the first ``n_calibration`` poses, validate on the rest.

    As `rmc.pipeline.run_pipeline` does with a dataset: the reported joints are the commanded
    ones, the torques those of the nominal dynamic model at the commanded pose (poses.csv's
    ``tau1..tau7``), the truth the true robot at the commanded joints.

    Parameters
    ----------
    sim : SimulatedDataset
        With ``tau_nominal_Nm`` and ``T_cam_board_commanded`` (any ``render``).
    T_meas : array, shape (n_poses, 4, 4)
        Measured board poses (`measured_poses`).
    n_calibration : int
        The rest (at least two poses) are held out.
    options : IdentifyOptions
    joint_limits_rad : array, shape (7, 2), optional
        For the structural rank check of `rmc.identify.identify`.

    Returns
    -------
    ImagelessCalibration
    """
    q, tau = np.asarray(sim.q_commanded_rad), np.asarray(sim.tau_nominal_Nm)
    cal, val = slice(0, n_calibration), slice(n_calibration, None)
    ident = identify(sim.nominal_dh, q[cal], T_meas[cal], options, joint_limits_rad, tau[cal])
    model = ident.calibrated_parameters
    validation = validate(sim.nominal_dh, model, q[cal], T_meas[cal], q[val], T_meas[val],
                          options.pairs, tau[cal], tau[val])
    truth = truth_comparison(sim.nominal_dh, model, q[val],
                             np.asarray(sim.T_cam_board_commanded)[val], T_meas[val],
                             options.pairs, tau[val])
    return ImagelessCalibration(ident, validation, truth)


__all__ = ["PoseNoise", "measured_poses", "ImagelessCalibration", "calibrate_without_images"]
