"""Residual kinds: one interface between what was measured and the identifier.

A residual kind turns a parameter set (`rmc.parameters`) and the observations of the poses
into stacked errors ``e`` (m,) and the identification Jacobian ``J`` (m, n_params) with
``e(x + dx) = e(x) - J dx + O(dx^2)``; it also says how many rows one observation gives, how
few poses it needs, and how its measurement noise propagates into the estimate
(`rmc.uncertainty`). The solver (`rmc.identify`) knows nothing else about it, so a new kind
(reprojection errors of the raw corners, say) is one new class here.

Kinds:

* `AbsolutePoses`: 6 rows per pose (`rmc.pose_errors.absolute_errors`);
* `RelativePoses`: 6 rows per pair of a `Pairing` (the paper's Eqs. 3-6).

`residual_kind` parses the user's strings (``mode``, ``pairs``) once, at the edge.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Literal, Protocol

import numpy as np

from .dh import DHTable
from .kinematics import board_motion, board_pose, board_twists
from .metrics import error_rms
from .parameters import Parameters, as_parameters
from .pose_errors import (
    PAIRINGS,
    Pairing,
    absolute_errors,
    absolute_jacobian,
    relative_errors,
    relative_jacobian,
)

Mode = Literal["relative", "absolute"]
Pairs = Literal["consecutive", "star"]
MODES: tuple[str, ...] = ("relative", "absolute")


@dataclass(frozen=True)
class Observations:
    """What was measured at the poses.

    Attributes
    ----------
    q_rad : array, shape (n_poses, 7)
        Joint angles the controller reported, in the order the robot visited the poses.
    T_cam_board : array, shape (n_poses, 4, 4)
        Measured board poses in the camera frame.
    tau_Nm : array, shape (n_poses, 7), optional
        Joint torques at rest (for a compliance joint model).
    """

    q_rad: np.ndarray
    T_cam_board: np.ndarray
    tau_Nm: np.ndarray | None = None

    def __post_init__(self) -> None:
        q = np.asarray(self.q_rad, dtype=float)
        T = np.asarray(self.T_cam_board, dtype=float)
        if q.ndim != 2 or T.shape != (q.shape[0], 4, 4):
            raise ValueError(f"q_rad (n, 7) and T_cam_board (n, 4, 4) must describe the same "
                             f"poses, got {q.shape} and {T.shape}")
        object.__setattr__(self, "q_rad", q)
        object.__setattr__(self, "T_cam_board", T)
        if self.tau_Nm is not None:
            tau = np.asarray(self.tau_Nm, dtype=float)
            if tau.shape != q.shape:
                raise ValueError(f"tau_Nm must have the shape of q_rad {q.shape}, got {tau.shape}")
            object.__setattr__(self, "tau_Nm", tau)

    def __len__(self) -> int:
        return int(self.q_rad.shape[0])

    def subset(self, rows: np.ndarray) -> Observations:
        return Observations(self.q_rad[rows], self.T_cam_board[rows],
                            None if self.tau_Nm is None else self.tau_Nm[rows])


class ResidualKind(Protocol):
    """What the identifier needs of a kind of residual."""

    #: 'relative', 'absolute', ...: written into calibration.yaml as ``mode``.
    name: str
    #: Rows one observation (pose or pair) contributes.
    rows_per_observation: int

    @property
    def label(self) -> str:
        """For people: ``'relative (consecutive pairs)'``."""

    def n_observations(self, n_poses: int) -> int:
        """Poses or pairs that ``n_poses`` poses give."""

    def min_poses(self, n_identifiable: int) -> int:
        """Fewest poses whose rows reach ``n_identifiable`` equations."""

    def errors(self, params: Parameters, obs: Observations) -> np.ndarray:
        """Stacked errors, shape (m,)."""

    def errors_and_jacobian(self, params: Parameters, obs: Observations
                            ) -> tuple[np.ndarray, np.ndarray]:
        """Stacked errors (m,) and the identification Jacobian (m, n_params)."""

    def noise_covariance(self, J: np.ndarray, e: np.ndarray, obs: Observations
                         ) -> tuple[np.ndarray, float, float]:
        """Covariance of the estimate ``J^+ e`` under the kind's noise model, and the noise
        levels (position m, orientation rad) estimated from the residual."""


@dataclass(frozen=True)
class AbsolutePoses:
    """Absolute pose errors, 6 rows per pose."""

    name = "absolute"
    rows_per_observation = 6
    pairing = None

    @property
    def label(self) -> str:
        return "absolute (one error per pose)"

    @property
    def pairs(self) -> str:
        return "consecutive"  # not used; the record keeps the configured key

    def n_observations(self, n_poses: int) -> int:
        return n_poses

    def min_poses(self, n_identifiable: int) -> int:
        return -(-n_identifiable // 6)

    def errors(self, params, obs: Observations) -> np.ndarray:
        T = board_pose(params, obs.q_rad, obs.tau_Nm)
        return absolute_errors(T, obs.T_cam_board).reshape(-1)

    def errors_and_jacobian(self, params, obs: Observations) -> tuple[np.ndarray, np.ndarray]:
        m = board_motion(params, obs.q_rad, obs.tau_Nm)
        e = absolute_errors(m.T_cam_board, obs.T_cam_board)
        J = absolute_jacobian(m.T_cam_board, m.dp, m.dphi, e)
        return e.reshape(-1), J.reshape(-1, J.shape[2])

    def noise_covariance(self, J, e, obs):
        from .uncertainty import pose_noise_covariance

        return pose_noise_covariance(J, e, obs.T_cam_board, None)


@dataclass(frozen=True)
class RelativePoses:
    """Relative pose errors, 6 rows per pair of ``pairing``."""

    pairing: Pairing = Pairing()

    name = "relative"
    rows_per_observation = 6

    @property
    def label(self) -> str:
        return f"relative ({self.pairing.label})"

    @property
    def pairs(self) -> str:
        return self.pairing.kind

    def n_observations(self, n_poses: int) -> int:
        return len(self.pairing.pairs(n_poses))

    def min_poses(self, n_identifiable: int) -> int:
        return -(-n_identifiable // 6) + 1

    def errors(self, params, obs: Observations) -> np.ndarray:
        T = board_pose(params, obs.q_rad, obs.tau_Nm)
        return relative_errors(T, obs.T_cam_board, self.pairing.pairs(len(obs))).reshape(-1)

    def errors_and_jacobian(self, params, obs: Observations) -> tuple[np.ndarray, np.ndarray]:
        ij = self.pairing.pairs(len(obs))
        m = board_motion(params, obs.q_rad, obs.tau_Nm)
        e = relative_errors(m.T_cam_board, obs.T_cam_board, ij)
        J = relative_jacobian(m.T_cam_board, m.dp, m.dphi, e, ij)
        return e.reshape(-1), J.reshape(-1, J.shape[2])

    def noise_covariance(self, J, e, obs):
        from .uncertainty import pose_noise_covariance

        return pose_noise_covariance(J, e, obs.T_cam_board, self.pairing.pairs(len(obs)))


PoseResidual = AbsolutePoses | RelativePoses


def residual_kind(mode: str, pairs: str = "consecutive") -> PoseResidual:
    """The residual kind of the user's ``mode`` and ``pairs`` strings (parsed here only)."""
    if mode == "absolute":
        Pairing(pairs)  # the key is still checked
        return AbsolutePoses()
    if mode == "relative":
        return RelativePoses(Pairing(pairs))
    raise ValueError(f"mode must be one of {MODES}, got {mode!r}")


# ------------------------------------------------------------------ convenience (string API)
# For scripts and tests: the same computations with the user's strings.

def pair_indices(n_poses: int, pairs: Pairs = "consecutive", reference: int = 0) -> np.ndarray:
    """Index pairs (i, j) of the relative measurements, shape (n_pairs, 2)."""
    return Pairing(pairs, reference).pairs(n_poses)


def pose_errors(dh: DHTable | Parameters, q_rad: np.ndarray, T_cam_board: np.ndarray,
                mode: Mode = "relative", pairs: Pairs = "consecutive") -> np.ndarray:
    """Absolute or relative pose errors of a model against measured board poses.

    Returns
    -------
    e : array, shape (n_poses or n_pairs, 6)
        ``[dp (m), dphi (rad)]`` per pose or pair.
    """
    kind = residual_kind(mode, pairs)
    return kind.errors(as_parameters(dh), Observations(q_rad, T_cam_board)).reshape(-1, 6)


def errors_and_jacobian(dh: DHTable | Parameters, q_rad: np.ndarray, T_cam_board: np.ndarray,
                        mode: Mode = "relative", pairs: Pairs = "consecutive"
                        ) -> tuple[np.ndarray, np.ndarray]:
    """Stacked pose errors (m,) and the analytic identification Jacobian (m, n_params)."""
    return residual_kind(mode, pairs).errors_and_jacobian(as_parameters(dh),
                                                          Observations(q_rad, T_cam_board))


def identification_jacobian(dh: DHTable | Parameters, q_rad: np.ndarray,
                            T_cam_board: np.ndarray | None = None, mode: Mode = "relative",
                            pairs: Pairs = "consecutive") -> np.ndarray:
    """The identification Jacobian alone, shape (m, n_params).

    Without measurements it is taken at zero residual (the measurements equal the model),
    which is what pose planning needs.
    """
    if T_cam_board is None:
        T_cam_board = board_pose(dh, q_rad)
    return errors_and_jacobian(dh, q_rad, T_cam_board, mode, pairs)[1]


__all__ = ["Observations", "ResidualKind", "AbsolutePoses", "RelativePoses", "PoseResidual",
           "residual_kind", "Pairing", "PAIRINGS", "MODES", "Mode", "Pairs", "pair_indices",
           "pose_errors", "errors_and_jacobian", "identification_jacobian", "board_twists",
           "error_rms"]
