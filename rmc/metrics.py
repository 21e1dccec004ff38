"""Accuracy figures: RMS of pose errors, before/after validation, in mm and degrees.

An RMS figure is ``sqrt(mean |dp|^2)`` over the pairs (or poses), in mm, and the same for the
rotation angle ``|dphi|``, in degrees. Validation reports, for the nominal and the calibrated
model, the relative (consecutive pairs, or the run's pairing) and the absolute figures on the
identification poses and on held-out poses.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .kinematics import board_pose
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
    pairing = pairs if isinstance(pairs, Pairing) else Pairing(pairs)
    T = board_pose(model, q_rad, tau_Nm)
    rel = error_rms(relative_errors(T, T_cam_board, pairing.pairs(len(T))))
    ab = error_rms(absolute_errors(T, T_cam_board))
    return ErrorFigures(*rel, *ab)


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


__all__ = ["error_rms", "ErrorFigures", "error_figures", "Validation", "validate"]
