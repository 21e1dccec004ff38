"""Accuracy figures: RMS of pose errors, before/after validation, in mm and degrees.

An RMS figure is ``sqrt(mean |dp|^2)`` over the pairs (or poses), in mm, and the same for the
rotation angle ``|dphi|``, in degrees. Validation reports, for the nominal and the calibrated
model, the relative (consecutive pairs, or the run's pairing) and the absolute figures on the
identification poses and on held-out poses.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .dh import PARAMETER_NAMES
from .kinematics import board_pose
from .parameters import Parameters
from .pose_errors import Pairing, absolute_errors, relative_errors


def error_rms(e: np.ndarray) -> tuple[float, float]:
    """RMS of the position error norm [mm] and of the orientation error angle [deg].

    Parameters
    ----------
    e : array, shape (k, 6) or (6k,)

    Returns
    -------
    position_mm, orientation_deg : float
        ``sqrt(mean |dp|^2)`` and ``sqrt(mean |dphi|^2)``; NaN for no rows.
    """
    e = np.asarray(e).reshape(-1, 6)
    if e.shape[0] == 0:
        return float("nan"), float("nan")
    pos = np.sqrt(np.mean(np.sum(e[:, :3] ** 2, axis=1))) * 1e3
    ang = np.rad2deg(np.sqrt(np.mean(np.sum(e[:, 3:] ** 2, axis=1))))
    return float(pos), float(ang)


@dataclass(frozen=True)
class ErrorFigures:
    """RMS errors of one model on one pose set: relative and absolute, mm and deg."""

    relative_position_mm: float
    relative_orientation_deg: float
    absolute_position_mm: float
    absolute_orientation_deg: float

    def as_dict(self) -> dict:
        return {k: float(v) for k, v in self.__dict__.items()}


def pose_figures(T_model: np.ndarray, T_ref: np.ndarray, pairs: str | Pairing = "consecutive"
                 ) -> ErrorFigures:
    """Relative and absolute RMS errors of predicted board poses against reference ones.

    Parameters
    ----------
    T_model, T_ref : array, shape (k, 4, 4)
        Predicted and measured (or true) board poses, camera frame.
    pairs : str or Pairing
    """
    pairing = pairs if isinstance(pairs, Pairing) else Pairing(pairs)
    rel = error_rms(relative_errors(T_model, T_ref, pairing.pairs(len(T_model))))
    ab = error_rms(absolute_errors(T_model, T_ref))
    return ErrorFigures(*rel, *ab)


def error_figures(model, q_rad: np.ndarray, T_cam_board: np.ndarray,
                  pairs: str | Pairing = "consecutive", tau_Nm: np.ndarray | None = None
                  ) -> ErrorFigures:
    """Relative and absolute RMS errors of ``model`` against board poses (k >= 2 poses).

    Parameters
    ----------
    model : DHTable or Parameters
    q_rad : array, shape (k, 7)
    T_cam_board : array, shape (k, 4, 4)
        Measured (or true) board poses.
    pairs : str or Pairing
    tau_Nm : array, shape (k, 7), optional
    """
    return pose_figures(board_pose(model, q_rad, tau_Nm), T_cam_board, pairs)


@dataclass(frozen=True)
class Validation:
    """Before/after figures on the identification poses and on held-out poses.

    ``validation_*`` are None when fewer than two poses were held out.
    """

    calibration_before: ErrorFigures
    calibration_after: ErrorFigures
    validation_before: ErrorFigures | None = None
    validation_after: ErrorFigures | None = None
    n_calibration: int = 0
    n_validation: int = 0

    def as_dict(self) -> dict:
        out: dict = {"n_calibration_poses": self.n_calibration,
                     "n_validation_poses": self.n_validation}
        for name in ("calibration_before", "calibration_after", "validation_before",
                     "validation_after"):
            v = getattr(self, name)
            out[name] = None if v is None else v.as_dict()
        return out


def validate(nominal, calibrated, q_cal: np.ndarray, T_cal: np.ndarray,
             q_val: np.ndarray | None = None, T_val: np.ndarray | None = None,
             pairs: str | Pairing = "consecutive", tau_cal: np.ndarray | None = None,
             tau_val: np.ndarray | None = None) -> Validation:
    """Figures of the nominal and the calibrated model on both pose sets."""
    has_val = q_val is not None and len(q_val) >= 2
    return Validation(
        error_figures(nominal, q_cal, T_cal, pairs, tau_cal),
        error_figures(calibrated, q_cal, T_cal, pairs, tau_cal),
        error_figures(nominal, q_val, T_val, pairs, tau_val) if has_val else None,
        error_figures(calibrated, q_val, T_val, pairs, tau_val) if has_val else None,
        len(q_cal), len(q_val) if has_val else 0)


@dataclass(frozen=True)
class TruthComparison:
    """Held-out figures only a simulation has: each model against the true robot at the
    commanded joints, and the true robot against the measurements (the noise floor)."""

    nominal_vs_truth: ErrorFigures
    calibrated_vs_truth: ErrorFigures
    true_model_vs_measurements: ErrorFigures

    def as_dict(self) -> dict:
        return {k: v.as_dict() for k, v in self.__dict__.items()}


def truth_comparison(nominal, calibrated, q_val_rad: np.ndarray, T_true_commanded: np.ndarray,
                     T_val_meas: np.ndarray, pairs: str | Pairing = "consecutive",
                     tau_val_Nm: np.ndarray | None = None) -> TruthComparison | None:
    """Held-out figures against the true robot.

    Parameters
    ----------
    nominal, calibrated : DHTable or Parameters
    q_val_rad : array, shape (k, 7)
        Commanded joint angles of the held-out poses.
    T_true_commanded : array, shape (k, 4, 4)
        The true robot's board poses at those commanded joints (no joint noise).
    T_val_meas : array, shape (k, 4, 4)
        The measured board poses.
    pairs : str or Pairing
    tau_val_Nm : array, shape (k, 7), optional
        Joint torques (for a calibrated joint model).

    Returns
    -------
    TruthComparison or None
        None for fewer than two held-out poses.
    """
    if len(q_val_rad) < 2:
        return None
    return TruthComparison(
        error_figures(nominal, q_val_rad, T_true_commanded, pairs),
        error_figures(calibrated, q_val_rad, T_true_commanded, pairs, tau_val_Nm),
        pose_figures(T_true_commanded, T_val_meas, pairs))


@dataclass(frozen=True)
class HeldOutReprojection:
    """Where each model puts the held-out views' detected corners (a pixel fit's validation):
    ``sqrt(mean_j |u_j - pi(K, d; T(q) X_j)|^2)`` over every detected corner of the held-out
    views, px.

    Attributes
    ----------
    nominal_px, calibrated_px : float
        The nominal and the calibrated model at the commanded joints (the calibrated one with
        its own intrinsics when they were free).
    true_model_px : float or None
        The true robot at the commanded joints with the dataset's camera (simulations: the
        noise floor in px, joint and detection noise); None without the truth.
    corners : int
        Corners over which the RMS is taken.
    """

    nominal_px: float
    calibrated_px: float
    true_model_px: float | None
    corners: int

    def as_dict(self) -> dict:
        return {"nominal": float(self.nominal_px), "calibrated": float(self.calibrated_px),
                "true_model": None if self.true_model_px is None else float(self.true_model_px),
                "corners": int(self.corners)}


def held_out_reprojection(nominal, calibrated, q_val_rad: np.ndarray, corners,
                          tau_val_Nm: np.ndarray | None = None,
                          T_true_commanded: np.ndarray | None = None) -> HeldOutReprojection:
    """`HeldOutReprojection` of the held-out views.

    Parameters
    ----------
    nominal, calibrated : DHTable or Parameters
    q_val_rad : array, shape (k, 7)
        Commanded joint angles of the held-out views.
    corners : CornerObservations
        Their detected corners (``view`` = row of ``q_val_rad``).
    tau_val_Nm : array, shape (k, 7), optional
    T_true_commanded : array, shape (k, 4, 4), optional
        The true robot's chain poses at the commanded joints (`rmc.setup.chain_pose`).
    """
    from .pixels import chain_reprojection_rms

    def of(model, tau):
        cam = model.block("intrinsics") if isinstance(model, Parameters) \
            and model.has("intrinsics") else None
        return chain_reprojection_rms(corners, board_pose(model, q_val_rad, tau), cam)

    return HeldOutReprojection(
        of(nominal, None), of(calibrated, tau_val_Nm),
        None if T_true_commanded is None else chain_reprojection_rms(corners, T_true_commanded),
        len(corners))


def effective_truth(injected: np.ndarray, identified: np.ndarray) -> np.ndarray:
    """Injected errors as the identification can see them: a removed duplicate's error is
    added to its partner (n.theta -> 7.theta, n.d -> 7.d), as docs/method.md §5 compares sums."""
    eff = np.array(injected, dtype=float)
    for dup, partner in (("n.theta", "7.theta"), ("n.d", "7.d")):
        i, j = PARAMETER_NAMES.index(dup), PARAMETER_NAMES.index(partner)
        if not identified[i] and identified[j]:
            eff[j] += eff[i]
            eff[i] = 0.0
    return eff


#: |z| beyond which an identified error is outside its 3 sigma.
_THREE_SIGMA = 3.0


@dataclass(frozen=True)
class SigmaCheck:
    """Whether a calibration's sigma is honest, where the truth is known (simulations).

    ``z_k = (x_k - x*_k) / sigma_k`` over every identified parameter whose injected error
    ``x*_k`` is known: the DH table (a removed duplicate's error added to its partner,
    `effective_truth`) and the joint model's terms when they were injected. For honest sigma
    ``z`` is standard normal: the RMS near 1, 99.7 % within 3.

    Attributes
    ----------
    normalised_rms : float
        ``sqrt(mean z_k^2)``.
    within_3sigma : float
        Share of ``|z_k| <= 3``.
    n : int
        Parameters compared.
    worst_name : str
    worst_z : float
        The parameter with the largest ``|z|``, and its ``z``.
    """

    normalised_rms: float
    within_3sigma: float
    n: int
    worst_name: str
    worst_z: float

    def as_dict(self) -> dict:
        return {"normalised_rms": float(self.normalised_rms),
                "within_3sigma": float(self.within_3sigma), "parameters": int(self.n),
                "worst": {"name": self.worst_name, "z": float(self.worst_z)}}


def sigma_check(names: tuple[str, ...] | list[str], error: np.ndarray, std: np.ndarray,
                identified: np.ndarray, injected_dh: np.ndarray,
                injected_extra: dict[str, float] | None = None) -> SigmaCheck | None:
    """`SigmaCheck` of an identification.

    Parameters
    ----------
    names : sequence of str, length n_params
        The parameters, the DH table's first (`rmc.dh.PARAMETER_NAMES`).
    error, std : array, shape (n_params,)
        Identified errors and their sigma (NaN where not identified).
    identified : array of bool, shape (n_params,)
    injected_dh : array, shape (36,)
        The injected DH errors.
    injected_extra : dict of str -> float, optional
        Injected values of further parameters by name (joint terms); the others (the
        intrinsics, a joint term not injected) are left out.

    Returns
    -------
    SigmaCheck or None
        None when no identified parameter has a known truth.
    """
    n_dh = len(PARAMETER_NAMES)
    truth = np.full(len(names), np.nan)
    truth[:n_dh] = effective_truth(injected_dh, identified[:n_dh])
    for k, name in enumerate(names[n_dh:], start=n_dh):
        if injected_extra and name in injected_extra:
            truth[k] = injected_extra[name]
    use = identified & np.isfinite(truth) & np.isfinite(std) & (std > 0)
    if not use.any():
        return None
    z = (error[use] - truth[use]) / std[use]
    k = int(np.argmax(np.abs(z)))
    return SigmaCheck(float(np.sqrt(np.mean(z * z))), float(np.mean(np.abs(z) <= _THREE_SIGMA)),
                      int(use.sum()), str(np.asarray(names)[use][k]), float(z[k]))


__all__ = ["error_rms", "ErrorFigures", "error_figures", "pose_figures", "Validation",
           "validate", "TruthComparison", "truth_comparison", "HeldOutReprojection",
           "held_out_reprojection", "effective_truth", "SigmaCheck", "sigma_check"]
