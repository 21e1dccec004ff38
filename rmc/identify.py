"""SVD identification of the model's errors (docs/method.md; Lu & Hayes Eqs. 7-15).

Gauss-Newton on ``J dx = e``: SVD of the analytic Jacobian of a residual kind
(`rmc.residuals`), the Eq. 13 threshold ``sigma_i / sigma_max < n eps`` (with a configurable
floor), removal of the parameters that span the null space (the latest in the order of the
parameter set — ``b, 1..7, n`` for the DH block, then further blocks — of each dependent set),
the pseudo-inverse step on the rest, until the step is below tolerance. The parameters are
named blocks (`rmc.parameters`): the DH table, and optionally a joint model.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from .dh import IS_ANGLE, DHTable
from .exceptions import RankDeficiencyError, TooFewPosesError
from .kinematics import board_pose
from .metrics import error_rms
from .parameters import JOINT_MODELS, Parameters, as_parameters, joint_block
from .residuals import MODES, Mode, Observations, Pairs, PoseResidual, pose_errors, residual_kind

EPS = np.finfo(float).eps
#: Converged when the predicted decrease is below this fraction of the cost.
_STATIONARY = 1e-10


@dataclass(frozen=True)
class IdentifyOptions:
    """Settings of the identification.

    Attributes
    ----------
    mode : {'relative', 'absolute'}
    pairs : {'consecutive', 'star'}
        Pairing of relative measurements.
    max_iterations : int
    step_tol : float
        Converged when the largest parameter step is below this (m or rad), or when the
        Gauss-Newton step would lower the cost by less than 1e-10 of it (the minimum).
    sv_floor : float
        Floor of the relative singular-value threshold: ``sigma_i/sigma_max`` below
        ``max(n eps, sv_floor)`` counts as zero (Eq. 13 alone is ``n eps``; real data wants more).
    allow_rank_deficient : bool
        Identify what the poses can identify even when they identify less than the model
        could with generic poses (otherwise `RankDeficiencyError`).
    structural_poses : int
        Generic random poses used to find the model's own (structural) rank.
    seed : int
        Seed of those generic poses.
    joint_model : {'geometric', 'compliance', 'compliance_ratio'}
        Parameters of the effective joint angle identified beside the DH table
        (`rmc.parameters.joint_block`).
    """

    mode: Mode = "relative"
    pairs: Pairs = "consecutive"
    max_iterations: int = 50
    step_tol: float = 1e-10
    sv_floor: float = 1e-10
    allow_rank_deficient: bool = False
    structural_poses: int = 60
    seed: int = 0
    joint_model: str = "geometric"

    def __post_init__(self) -> None:
        residual_kind(self.mode, self.pairs)  # the strings are checked here, once
        joint_block(self.joint_model)
        if self.max_iterations < 1 or not self.step_tol > 0 or not 0 <= self.sv_floor < 1:
            raise ValueError("max_iterations >= 1, step_tol > 0 and 0 <= sv_floor < 1 required")

    @property
    def residual(self) -> PoseResidual:
        """The residual kind of ``mode`` and ``pairs``."""
        return residual_kind(self.mode, self.pairs)

    def parameters(self, nominal: DHTable | Parameters) -> Parameters:
        """The parameter set to identify: the nominal table and the joint model's block."""
        params = as_parameters(nominal)
        block = joint_block(self.joint_model)
        if block is None or params.has("joint"):
            return params
        return Parameters.from_dh(params.dh, [(block, np.zeros(len(block)))])


@dataclass(frozen=True)
class Identification:
    """Result of `identify`.

    Attributes
    ----------
    nominal, calibrated : DHTable
        The DH block of the nominal and the calibrated model.
    error : array, shape (n_params,)
        ``calibrated - nominal`` in internal units (m, rad, ...); 0 for unidentified
        parameters; in the order of ``parameters.names`` (the 36 DH parameters first).
    std : array, shape (n_params,)
        Standard deviation of each identified error; NaN where unidentified. For absolute
        errors with equal position/orientation noise it is ``sqrt(diag(s^2 (J^T J)^-1))``;
        in general it accounts for the two noise levels and for the noise that relative
        pairs share (`rmc.uncertainty`).
    identified : array of bool, shape (n_params,)
    rank : int
        Rank of J after removing the unidentified columns.
    condition_number, condition_number_scaled : float
        kappa of the reduced J raw (m, rad columns) and with unit-norm columns.
    singular_values : array, shape (n_params,)
        Of the full J at the start (raw), descending.
    iterations : int
    converged : bool
    stop_reason : str
        'converged', 'max_iterations' or 'diverging'.
    n_rows : int
        Equations m.
    sigma_hat : float
        ``s = sqrt(|e|^2 / (m - r))``, the residual standard error after the fit.
    sigma_position_m, sigma_orientation_rad : float
        Per-pose measurement noise estimated from the residual (`rmc.uncertainty`).
    cost_history : array, shape (iterations + 1,)
        ``|e|^2`` before each iteration and at the end.
    rms_before, rms_after : tuple of float
        Residual RMS (position mm, orientation deg) of the mode's own errors.
    covariance : array, shape (n_params, n_params)
        Of the identified errors (NaN rows/columns where unidentified).
    nominal_parameters, calibrated_parameters : Parameters
        The whole parameter sets (every block).
    """

    mode: str
    pairs: str
    nominal: DHTable
    calibrated: DHTable
    error: np.ndarray
    std: np.ndarray
    identified: np.ndarray
    rank: int
    condition_number: float
    condition_number_scaled: float
    singular_values: np.ndarray
    iterations: int
    converged: bool
    stop_reason: str
    n_rows: int
    sigma_hat: float
    sigma_position_m: float
    sigma_orientation_rad: float
    cost_history: np.ndarray
    rms_before: tuple[float, float]
    rms_after: tuple[float, float]
    covariance: np.ndarray = field(repr=False, default=None)
    nominal_parameters: Parameters | None = field(repr=False, default=None)
    calibrated_parameters: Parameters | None = field(repr=False, default=None)

    @property
    def names(self) -> tuple[str, ...]:
        return self.nominal_parameters.names

    @property
    def unidentified(self) -> list[str]:
        return [n for n, ok in zip(self.names, self.identified) if not ok]


def singular_threshold(n_cols: int, sv_floor: float) -> float:
    """Relative threshold of Eq. 13 with its floor: ``max(n eps, floor)``."""
    return max(n_cols * EPS, sv_floor)


def identifiable_columns(J: np.ndarray, sv_floor: float = 1e-10) -> tuple[np.ndarray, int]:
    """Which parameters to keep: the rank of J and, per null direction, the latest one removed.

    Going from the last parameter to the first, a parameter is removed while removing it
    leaves the rank unchanged, so the kept columns are full rank and every dependent set
    loses its latest member (docs/method.md, "Identifiability").

    Parameters
    ----------
    J : array, shape (m, n)
    sv_floor : float

    Returns
    -------
    keep : array of bool, shape (n,)
    rank : int
    """
    n = J.shape[1]
    if J.shape[0] > n:
        J = np.linalg.qr(J, mode="r")  # same singular values, n x n
    s = np.linalg.svd(J, compute_uv=False)
    if s.size == 0 or s[0] == 0:
        return np.zeros(n, dtype=bool), 0
    tol = singular_threshold(n, sv_floor) * s[0]
    rank = int(np.sum(s > tol))
    # Fast path: in QR without pivoting |R_kk| is what column k adds to the span of the
    # columns before it, so the columns with a non-negligible |R_kk| are the earliest basis.
    R = np.linalg.qr(J, mode="r")
    keep = np.abs(np.diag(R)) > tol
    if keep.sum() == rank and _rank(J[:, keep], tol) == rank:
        return keep, rank
    # Borderline numerics: remove from the end while the rank stays.
    keep = np.ones(n, dtype=bool)
    removed = 0
    for p in range(n - 1, -1, -1):
        if removed == n - rank:
            break
        keep[p] = False
        if _rank(J[:, keep], tol) == rank:
            removed += 1
        else:
            keep[p] = True
    return keep, rank


def _rank(J: np.ndarray, tol: float) -> int:
    return int(np.sum(np.linalg.svd(J, compute_uv=False) > tol))


_STRUCTURAL_CACHE: dict[bytes, tuple[np.ndarray, int]] = {}
#: Scale of the generic joint torques (N m) of the structural rank of a compliance model.
_GENERIC_TAU_NM = 20.0


def structural_identifiability(nominal: DHTable | Parameters, joint_limits_rad: np.ndarray,
                               mode: Mode | PoseResidual, pairs: Pairs = "consecutive",
                               n_poses: int = 60, seed: int = 0, sv_floor: float = 1e-10,
                               loaded_joints: np.ndarray | None = None
                               ) -> tuple[np.ndarray, int]:
    """What the model can identify at all: `identifiable_columns` at generic random poses.

    Parameters
    ----------
    nominal : DHTable or Parameters
    joint_limits_rad : array, shape (7, 2)
    mode : str or residual kind
        ``'relative'``/``'absolute'`` (with ``pairs``), or a residual kind.
    loaded_joints : array of bool, shape (7,), optional
        Joints that carry a torque (`loaded_joints`); the generic torques of the others are
        zero, so that their compliances count as not identifiable (joint 1 of an upright arm
        never holds a gravity torque). Default: all joints.

    Returns
    -------
    keep : array of bool, shape (n_params,)
    rank : int
    """
    params = as_parameters(nominal)
    kind = residual_kind(mode, pairs) if isinstance(mode, str) else mode
    lo, hi = np.asarray(joint_limits_rad, dtype=float).T
    loaded = (np.ones(lo.size, dtype=bool) if loaded_joints is None
              else np.asarray(loaded_joints, dtype=bool).reshape(lo.size))
    key = b"".join([params.values.tobytes(), "|".join(params.names).encode(), lo.tobytes(),
                    hi.tobytes(), repr(kind).encode(), loaded.tobytes(),
                    np.array([n_poses, seed, sv_floor]).tobytes()])
    if key not in _STRUCTURAL_CACHE:
        rng = np.random.default_rng(seed)
        q = rng.uniform(lo, hi, size=(n_poses, lo.size))
        tau = None
        if params.has("joint"):
            tau = rng.normal(0.0, _GENERIC_TAU_NM, size=q.shape) * loaded
        obs = Observations(q, board_pose(params, q, tau), tau)
        _, J = kind.errors_and_jacobian(params, obs)
        if len(_STRUCTURAL_CACHE) > 64:
            _STRUCTURAL_CACHE.clear()
        _STRUCTURAL_CACHE[key] = identifiable_columns(J, sv_floor)
    keep, rank = _STRUCTURAL_CACHE[key]
    return keep.copy(), rank


def loaded_joints(tau_Nm: np.ndarray | None, rel_tol: float = 1e-9) -> np.ndarray | None:
    """Joints whose torque is not zero at some pose, shape (7,) of bool (None without torques).

    A torque counts as zero below ``rel_tol`` of the largest one: a joint whose axis is along
    gravity (joint 1 of an upright arm) holds nothing, and its compliance moves no pose.
    """
    if tau_Nm is None:
        return None
    peak = np.abs(np.asarray(tau_Nm, dtype=float)).max(axis=0)
    return peak > rel_tol * max(float(peak.max()), np.finfo(float).tiny)


def _scaled_condition(J: np.ndarray) -> float:
    norms = np.linalg.norm(J, axis=0)
    s = np.linalg.svd(J / np.where(norms > 0, norms, 1.0), compute_uv=False)
    return float(s[0] / s[-1]) if s[-1] > 0 else float("inf")


def min_poses(n_identifiable: int, mode: Mode | PoseResidual, pairs: Pairs = "consecutive"
              ) -> int:
    """Fewest poses whose 6 rows per pose (or pair) reach ``n_identifiable`` equations."""
    kind = residual_kind(mode, pairs) if isinstance(mode, str) else mode
    return kind.min_poses(n_identifiable)


def identify(nominal: DHTable | Parameters, q_rad: np.ndarray, T_cam_board: np.ndarray,
             options: IdentifyOptions = IdentifyOptions(),
             joint_limits_rad: np.ndarray | None = None,
             tau_Nm: np.ndarray | None = None) -> Identification:
    """Identify the model's errors from joint angles and measured board poses.

    Parameters
    ----------
    nominal : DHTable or Parameters
        The model in the controller; the iteration starts here. A DH table gets the joint
        model's block of ``options`` (starting at zero).
    q_rad : array, shape (n_poses, 7)
        Reported joint angles.
    T_cam_board : array, shape (n_poses, 4, 4)
        Measured board poses in the camera frame.
    options : IdentifyOptions
    joint_limits_rad : array, shape (7, 2), optional
        When given, the data's rank is compared with the model's structural rank, and a pose
        set that identifies less raises `RankDeficiencyError` naming the parameters.
    tau_Nm : array, shape (n_poses, 7), optional
        Joint torques at rest; required by a compliance joint model.

    Returns
    -------
    Identification

    Raises
    ------
    TooFewPosesError
        Fewer poses than equations need.
    RankDeficiencyError
        The poses leave parameters unidentified that generic poses would identify.
    """
    q_rad = np.asarray(q_rad, dtype=float)
    T_cam_board = np.asarray(T_cam_board, dtype=float)
    if q_rad.shape[0] != T_cam_board.shape[0]:
        raise ValueError("q_rad and T_cam_board must have the same number of poses")
    params0 = options.parameters(nominal)
    if params0.has("joint") and any(n.endswith(".compliance") for n in params0.names) \
            and tau_Nm is None:
        raise ValueError(f"identify.joint_model={options.joint_model} needs the joint torques "
                         "at rest (poses.csv columns tau1..tau7); the dataset has none")
    obs = Observations(q_rad, T_cam_board, tau_Nm)
    kind = options.residual
    names = params0.names
    n_params = params0.size

    structural_keep = None
    if joint_limits_rad is not None:
        structural_keep, structural_rank = structural_identifiability(
            params0, joint_limits_rad, kind, n_poses=options.structural_poses,
            seed=options.seed, sv_floor=options.sv_floor, loaded_joints=loaded_joints(tau_Nm))
        need = kind.min_poses(structural_rank)
        if len(obs) < need and not options.allow_rank_deficient:
            raise TooFewPosesError(
                f"{len(obs)} poses give {kind.rows_per_observation * kind.n_observations(len(obs))}"
                f" equations; the {structural_rank} identifiable parameters of {kind.name} mode "
                f"need at least {need} poses")

    x = params0
    e, J = kind.errors_and_jacobian(x, obs)
    m = e.size
    keep, rank = identifiable_columns(J, options.sv_floor)
    singular_values = np.linalg.svd(J, compute_uv=False)
    if structural_keep is not None and rank < structural_rank and not options.allow_rank_deficient:
        affected = [n for n, s, k in zip(names, structural_keep, keep) if s and not k]
        raise RankDeficiencyError(
            f"rank deficient pose set: rank {rank} of the {structural_rank} that {kind.name} "
            f"mode reaches with generic poses; not identifiable from these poses: "
            f"{', '.join(affected)}", rank, structural_rank, affected)
    if rank == 0:
        raise RankDeficiencyError("rank deficient pose set: the Jacobian is zero", 0,
                                  n_params, list(names))

    rms_before = error_rms(e)
    cost = float(e @ e)
    history = [cost]
    stop_reason, iterations = "max_iterations", 0
    for iterations in range(1, options.max_iterations + 1):
        Jk = J[:, keep]
        U, s, Vt = np.linalg.svd(Jk, full_matrices=False)
        tol = singular_threshold(Jk.shape[1], options.sv_floor) * s[0]
        s_inv = np.where(s > tol, 1.0 / np.where(s > tol, s, 1.0), 0.0)  # Eqs. 11-13
        Ue = U.T @ e
        step = np.zeros(n_params)
        step[keep] = Vt.T @ (s_inv * Ue)
        # Gauss-Newton's predicted decrease |U^T e|^2 vanishes at the least-squares minimum;
        # near it, rounding keeps the step from reaching step_tol when J is ill-conditioned.
        predicted = float(np.sum(Ue[s > tol] ** 2))
        if np.abs(step).max() < options.step_tol or predicted <= _STATIONARY * cost:
            stop_reason = "converged"
            break
        # Backtracking keeps Gauss-Newton monotone from far starts (7.theta ~ 60 deg).
        t = 1.0
        for _ in range(20):
            trial = x + t * step
            e_trial, J_trial = kind.errors_and_jacobian(trial, obs)
            cost_trial = float(e_trial @ e_trial)
            if cost_trial <= cost:
                break
            t *= 0.5
        if cost_trial > cost:
            stop_reason = "diverging"
            break
        x, e, J, cost = trial, e_trial, J_trial, cost_trial
        history.append(cost)
        if t * np.abs(step).max() < options.step_tol:
            stop_reason = "converged"
            break

    Jk = J[:, keep]
    s = np.linalg.svd(Jk, compute_uv=False)
    dof = m - rank
    sigma_hat2 = cost / dof if dof > 0 else float("nan")
    cov_k, sigma_p, sigma_r = kind.noise_covariance(Jk, e, obs)
    cov = np.full((n_params, n_params), np.nan)
    cov[np.ix_(keep, keep)] = cov_k
    std = np.full(n_params, np.nan)
    std[keep] = np.sqrt(np.diag(cov_k))
    return Identification(
        mode=kind.name, pairs=options.pairs, nominal=params0.dh, calibrated=x.dh,
        error=x - params0, std=std, identified=keep,
        rank=int(np.sum(s > singular_threshold(s.size, options.sv_floor) * s[0])),
        condition_number=float(s[0] / s[-1]), condition_number_scaled=_scaled_condition(Jk),
        singular_values=singular_values, iterations=iterations,
        converged=stop_reason == "converged", stop_reason=stop_reason, n_rows=m,
        sigma_hat=float(np.sqrt(sigma_hat2)), sigma_position_m=sigma_p,
        sigma_orientation_rad=sigma_r, cost_history=np.array(history),
        rms_before=rms_before, rms_after=error_rms(e), covariance=cov,
        nominal_parameters=params0, calibrated_parameters=x)


def validation_rms(dh: DHTable, q_rad: np.ndarray, T_cam_board: np.ndarray, mode: Mode,
                   pairs: Pairs = "consecutive") -> tuple[float, float]:
    """RMS position [mm] and orientation [deg] error of a model against measured poses."""
    return error_rms(pose_errors(dh, q_rad, T_cam_board, mode, pairs))


__all__ = ["IdentifyOptions", "Identification", "identify", "identifiable_columns",
           "structural_identifiability", "loaded_joints", "validation_rms", "min_poses", "IS_ANGLE",
           "JOINT_MODELS", "MODES"]
