"""Residual kinds: one interface between what was measured and the identifier.

A residual kind turns a parameter set (`rmc.parameters`) and the observations of the poses
into stacked errors ``e`` (m,) and the identification Jacobian ``J`` (m, n_params) with
``e(x + dx) = e(x) - J dx + O(dx^2)``; it also says how many rows one observation gives, how
few poses it needs, and how its measurement noise propagates into the estimate
(`rmc.uncertainty`). The solver (`rmc.identify`) knows nothing else about it, so a new kind
(reprojection errors of the raw corners, say) is one new class here.

Kinds:

* `AbsolutePoses`: 6 rows per pose (`rmc.pose_errors.absolute_errors`);
* `RelativePoses`: 6 rows per pair of a `Pairing` (the paper's Eqs. 3-6);
* `rmc.pixels.Pixels`: 2 rows per detected corner (bundle adjustment).

Weighting (docs/method.md §11): a pose kind builds the whitening of its errors from per-view
noise covariances (`whitening`, `rmc.weighting`), and gives the view-level outlier test its
terms (`view_terms`, `rmc.robust`), so the solver stays generic.

`residual_kind` parses the user's strings (``mode``, ``pairs``) once, at the edge.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Literal, Protocol

import numpy as np

from .dh import THETA, DHTable
from .kinematics import JOINT_ROWS, BoardMotion, board_motion, board_pose, board_twists
from .metrics import error_rms
from .parameters import Parameters, as_parameters
from .pixels import CornerObservations, Pixels
from .pose_errors import (
    PAIRINGS,
    Pairing,
    absolute_errors,
    absolute_jacobian,
    relative_errors,
    relative_jacobian,
)
from .robust import ViewTerms
from .weighting import (
    Whitening,
    error_noise_covariance,
    estimate_components,
    joint_noise_covariance,
)

#: Start of the joint-noise component: the WAM's repeatability (docs/method.md §10).
JOINT_SIGMA0_RAD = 1e-4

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
    covariance : array, shape (n_poses, 6, 6), optional
        Covariance of each measured pose in measurements.csv's coordinates
        ``[tx, ty, tz (m), rx, ry, rz (rotation vector, rad)]`` (per-view weighting).
    corners : CornerObservations, optional
        The detected corners of the views (`rmc.pixels`, the ``pixels`` residual).
    pose_id : array of int, shape (n_poses,), optional
        Ids of the poses (for the outlier list); 0..n-1 when absent.
    """

    q_rad: np.ndarray
    T_cam_board: np.ndarray
    tau_Nm: np.ndarray | None = None
    covariance: np.ndarray | None = None
    corners: CornerObservations | None = None
    pose_id: np.ndarray | None = None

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
        if self.covariance is not None:
            C = np.asarray(self.covariance, dtype=float)
            if C.shape != (q.shape[0], 6, 6):
                raise ValueError(f"covariance must have shape ({q.shape[0]}, 6, 6), got {C.shape}")
            object.__setattr__(self, "covariance", C)
        pid = np.arange(q.shape[0]) if self.pose_id is None else \
            np.asarray(self.pose_id, dtype=np.int64).reshape(-1)
        if pid.shape != (q.shape[0],):
            raise ValueError(f"pose_id must have shape ({q.shape[0]},), got {pid.shape}")
        object.__setattr__(self, "pose_id", pid)

    def __len__(self) -> int:
        return int(self.q_rad.shape[0])

    def subset(self, rows: np.ndarray) -> Observations:
        """The views ``rows`` (indices or a mask), every field alike."""
        rows = np.asarray(rows)
        if rows.dtype == bool:
            rows = np.flatnonzero(rows)
        return Observations(self.q_rad[rows], self.T_cam_board[rows],
                            None if self.tau_Nm is None else self.tau_Nm[rows],
                            None if self.covariance is None else self.covariance[rows],
                            None if self.corners is None else self.corners.subset(rows),
                            self.pose_id[rows])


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

    def noise_covariance(self, J: np.ndarray, e: np.ndarray, obs: Observations,
                         svd: tuple | None = None) -> tuple[np.ndarray, float, float]:
        """Covariance of the estimate ``J^+ e`` under the kind's noise model, and the noise
        levels (position m, orientation rad) estimated from the residual (``svd``: J's thin
        SVD when the caller has it)."""

    def generic_observations(self, params: Parameters, q_rad: np.ndarray,
                             tau_Nm: np.ndarray | None, like: Observations) -> Observations:
        """Noise-free observations at generic poses (the structural rank), shaped like
        ``like`` (its target and camera for corners)."""

    def view_terms(self, params: Parameters, obs: Observations, keep: np.ndarray,
                   e: np.ndarray, J: np.ndarray, whitening) -> ViewTerms:
        """Terms of the view-level outlier test (`rmc.robust`) at the fit ``(e, J)``."""

    def row_scale(self, m: int) -> np.ndarray:
        """Factor per row to mm and degrees (kappa comparable with the paper)."""


#: The first board motion of the observations at hand (the fit's start) and the last one.
_MOTIONS: dict[str, tuple] = {}


def _board_motion(params, obs: Observations) -> BoardMotion:
    """`rmc.kinematics.board_motion` of ``obs`` at ``params``; the first one of each ``obs``
    and the last one are kept (the variance components need the joint twists at the start of
    the fit, which evaluated them there). Read-only arrays."""
    if not isinstance(params, Parameters):
        return board_motion(params, obs.q_rad, obs.tau_Nm)
    for p, o, q, tau, m in _MOTIONS.values():
        if (o is obs and p.names == params.names and np.array_equal(p.values, params.values)
                and np.array_equal(q, obs.q_rad)
                and (tau is None if obs.tau_Nm is None else np.array_equal(tau, obs.tau_Nm))):
            return m
    m = board_motion(params, obs.q_rad, obs.tau_Nm)
    for a in (m.T_cam_board, m.dp, m.dphi):
        a.flags.writeable = False
    first = _MOTIONS.get("first")
    _MOTIONS["first" if first is None or first[1] is not obs else "last"] = (
        params, obs, obs.q_rad.copy(), None if obs.tau_Nm is None else obs.tau_Nm.copy(), m)
    return m


class _PoseKind:
    """What absolute and relative pose errors share: weights and the view test."""

    def pair_indices(self, n_poses: int) -> np.ndarray | None:
        return None if self.pairing is None else self.pairing.pairs(n_poses)

    def whitening(self, obs: Observations, view_cov: np.ndarray | None = None) -> Whitening:
        """``W`` with ``W C_e W^T = I`` from per-view noise covariances in noise coordinates
        (default: the measured covariances, `rmc.weighting.error_noise_covariance`)."""
        if view_cov is None:
            if obs.covariance is None:
                raise ValueError("identify.weighting=per_view needs pose covariances; the "
                                 "measurements have none")
            view_cov = error_noise_covariance(obs.T_cam_board, obs.covariance)
        kind = "consecutive" if self.pairing is None else self.pairing.kind
        return Whitening.build(view_cov, obs.T_cam_board, self.pair_indices(len(obs)), kind)

    def noise_components(self, params, obs: Observations) -> np.ndarray:
        """The two noises of a measured pose in noise coordinates, shape (2, n_poses, 6, 6):
        the measured covariance ``C'_i`` and ``A_i A_i^T`` per rad^2 of joint noise, with
        ``A_i`` the board twist per joint angle at ``params`` (`rmc.weighting`)."""
        if obs.covariance is None:
            raise ValueError("identify.weighting=per_view needs pose covariances; the "
                             "measurements have none")
        m = _board_motion(params, obs)
        cols = JOINT_ROWS * 4 + THETA
        return np.stack([error_noise_covariance(obs.T_cam_board, obs.covariance),
                         joint_noise_covariance(obs.T_cam_board, m.dp[:, cols],
                                                m.dphi[:, cols])])

    def variance_components(self, params, obs: Observations, J: np.ndarray, e: np.ndarray,
                            keep: np.ndarray) -> tuple[Whitening, np.ndarray, tuple | None]:
        """Weights from the measured covariance at a scale plus joint noise, both estimated at
        the fit ``(e, J)`` (`rmc.weighting.estimate_components`): ``(whitening, (a, b),
        linear_fit)``, the last the weighted step from the fit when the estimate has it."""
        S = self.noise_components(params, obs)
        # start: the camera's covariance as stated, the joints at the WAM's repeatability
        layout = Whitening.layout(S[0], obs.T_cam_board, self.pair_indices(len(obs)),
                                  "consecutive" if self.pairing is None else self.pairing.kind)
        comp = estimate_components(J[:, keep], e, S, lambda C: self.whitening(obs, C),
                                   np.array([1.0, JOINT_SIGMA0_RAD**2]), layout=layout)
        return comp.whitening, comp.theta, comp.linear_fit

    def view_terms(self, params, obs: Observations, keep: np.ndarray, e: np.ndarray,
                   J: np.ndarray, whitening: Whitening,
                   whitened: tuple[np.ndarray, np.ndarray] | None = None) -> ViewTerms:
        """Data snooping of each view through D and the whitening (`rmc.robust`);
        ``whitened``: ``(W e, W J[:, keep])`` when the fit has them."""
        Jk = J[:, keep]
        if whitened is None:                           # C_e^-1 [J | e], one solve
            CJe = whitening.solve(np.column_stack([Jk, e]))
        else:
            CJe = whitening.solve_whitened(np.column_stack([whitened[1], whitened[0]]))
        CJ, Ce = CJe[:, :-1], CJe[:, -1]
        info = Jk.T @ CJ                               # Jw^T Jw (kept columns: full rank)
        delta = np.linalg.solve(info, CJ.T @ e)        # the weighted step of the linear model
        g = whitening.apply_Dt(Ce - CJ @ delta)        # D^T C_e^-1 (e - J delta)
        G = whitening.apply_Dt(CJ)
        return ViewTerms(g, G, whitening.view_information(), info)

    def generic_observations(self, params, q_rad, tau_Nm, like=None) -> Observations:
        return Observations(q_rad, board_pose(params, q_rad, tau_Nm), tau_Nm)

    def row_scale(self, m: int) -> np.ndarray:
        return np.tile(np.r_[np.full(3, 1e3), np.full(3, 180.0 / np.pi)], m // 6)


@dataclass(frozen=True)
class AbsolutePoses(_PoseKind):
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
        m = _board_motion(params, obs)
        e = absolute_errors(m.T_cam_board, obs.T_cam_board)
        J = absolute_jacobian(m.T_cam_board, m.dp, m.dphi, e)
        return e.reshape(-1), J.reshape(-1, J.shape[2])

    def noise_covariance(self, J, e, obs, svd=None):
        from .uncertainty import pose_noise_covariance

        return pose_noise_covariance(J, e, obs.T_cam_board, None, svd)


@dataclass(frozen=True)
class RelativePoses(_PoseKind):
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
        m = _board_motion(params, obs)
        e = relative_errors(m.T_cam_board, obs.T_cam_board, ij)
        J = relative_jacobian(m.T_cam_board, m.dp, m.dphi, e, ij)
        return e.reshape(-1), J.reshape(-1, J.shape[2])

    def noise_covariance(self, J, e, obs, svd=None):
        from .uncertainty import pose_noise_covariance

        return pose_noise_covariance(J, e, obs.T_cam_board, self.pairing.pairs(len(obs)), svd)


PoseResidual = AbsolutePoses | RelativePoses
RESIDUALS: tuple[str, ...] = ("pose", "pixels")


def residual_kind(mode: str, pairs: str = "consecutive", residual: str = "pose",
                  intrinsics: str = "fixed") -> PoseResidual | Pixels:
    """The residual kind of the user's ``mode``, ``pairs``, ``identify.residual`` and
    ``identify.intrinsics`` strings (parsed here only). ``pixels`` is absolute in structure
    and ignores ``mode``."""
    if residual not in RESIDUALS:
        raise ValueError(f"identify.residual must be one of {', '.join(RESIDUALS)}, "
                         f"got {residual!r}")
    if residual == "pixels":
        Pairing(pairs)
        if mode not in MODES:
            raise ValueError(f"mode must be one of {MODES}, got {mode!r}")
        return Pixels(intrinsics)
    if intrinsics != "fixed":
        raise ValueError("identify.intrinsics=free needs identify.residual=pixels")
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
           "Pixels", "CornerObservations", "RESIDUALS",
           "residual_kind", "Pairing", "PAIRINGS", "MODES", "Mode", "Pairs", "pair_indices",
           "pose_errors", "errors_and_jacobian", "identification_jacobian", "board_twists",
           "error_rms"]
