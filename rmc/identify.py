"""SVD identification of the model's errors (docs/method.md; Lu & Hayes Eqs. 7-15).

Gauss-Newton on ``J dx = e``: SVD of the analytic Jacobian of a residual kind
(`rmc.residuals`), the Eq. 13 threshold ``sigma_i / sigma_max < n eps`` (with a configurable
floor), removal of the parameters that span the null space (the latest in the order of the
parameter set — ``b, 1..7, n`` for the DH block, then further blocks — of each dependent set),
the pseudo-inverse step on the rest, until the step is below tolerance. A step shorter than
0.001 sigma of the estimate (``|U^T e|^2 (m - r) / |e|^2 < 1e-6``) is the last: the next would be
O(step^2), so the errors after it are their linear prediction ``e - J dx`` and J is kept (one
evaluation and one factorisation fewer; the parameters are those of the full iteration). The
parameters are
named blocks (`rmc.parameters`): the DH table, and optionally a joint model or the camera.

Weighting and outliers (docs/method.md §11). With ``weighting='per_view'`` the solver runs on
whitened errors ``W e`` and ``W J`` (``W C_e W^T = I`` from the measured pose covariances,
`rmc.weighting`); the covariance of the estimate is ``s^2 (Jw^T Jw)^-1`` with the variance
factor ``s^2 = |W e|^2 / (m - r)`` (1 when the covariances are right). With ``'none'`` the
errors are unweighted and the covariance is that of §6 (`rmc.uncertainty`). With
``outlier_p > 0`` each fit is followed by the view-level test of `rmc.robust`: the worst view
beyond the chi^2_6 quantile is left out, the fit is repeated from the nominal model without it,
until no view fails (a view whose removal would lose a parameter stays in); the result is the
fit of the remaining views and the list of those left out. With ``joint_model_p > 0`` a joint
model's terms that the data do not support are fixed at their nominal 0 by backward
elimination (docs/nongeometric.md): while the smallest ``|x_k| / sigma_k`` of the identified
joint terms is below the two-sided normal quantile ``z_(1 - p/2)`` (Wald test of ``x_k = 0``),
that term is fixed (the linear estimate and its covariance conditioned on ``x_k = 0``); then
the fit and the outlier test are repeated with the fixed terms held at 0. The reported
covariance of the kept parameters is that of the same fit with the fixed terms free: a term
fixed at 0 whose true value is 1-2.6 sigma biases the others by what the conditioned
covariance leaves out, so sigma after a selection is not that of a model chosen in advance
(docs/nongeometric.md: over 100 seeds the conditioned sigma was up to 1.39x optimistic). The DH
parameters are never tested. kappa is reported on the unweighted Jacobian of the kept columns: raw
(m, rad), with unit-norm columns, and in mm and degrees on rows and columns alike
(`condition_number_mm_deg`, the units of the paper's tables).
"""

from __future__ import annotations

from dataclasses import dataclass, field, replace
from statistics import NormalDist

import numpy as np

from .blas import one_blas_thread
from .dh import IS_ANGLE, DHTable
from .exceptions import ConfigError, RankDeficiencyError, TooFewPosesError
from .kinematics import board_pose
from .metrics import error_rms
from .parameters import JOINT_MODELS, Parameters, as_parameters, joint_block
from .pixels import INTRINSICS, CornerObservations, OutlierCorners, Pixels
from .pose_errors import absolute_errors
from .residuals import (
    MODES,
    RESIDUALS,
    Mode,
    Observations,
    Pairs,
    PoseResidual,
    pose_errors,
    residual_kind,
)
from .robust import OutlierView, outlier_view, view_statistics
from .weighting import isotropic_noise_covariance

WEIGHTINGS: tuple[str, ...] = ("auto", "none", "per_view")
#: kappa quoted by Lu & Hayes for their 40 poses (units not stated; their tables: mm, deg).
PAPER_CONDITION_NUMBER = 208.88

EPS = np.finfo(float).eps
#: Converged when the predicted decrease is below this fraction of the cost.
_STATIONARY = 1e-10
#: A step shorter than this many sigma of the estimate (Mahalanobis) is the last: the errors
#: after it are predicted linearly, the Jacobian kept (the next step is O(step^2)).
_LINEAR_FINISH_SIGMA = 1e-3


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
    weighting : {'auto', 'none', 'per_view'}
        ``per_view``: whitened errors from the measured pose covariances; ``none``: unweighted
        (§6 noise model); ``auto``: ``per_view`` when the observations carry covariances
        (`effective_weighting`). Pixels: ``per_view`` (and ``auto``) weigh each view's
        corner rows by pixel noise plus joint noise, both estimated (`rmc.pixels`).
    outlier_p : float
        False-alarm probability of the view-level outlier test (chi^2, 6 dof); 0 turns it off.
    residual : {'pose', 'pixels'}
        Pose errors of measured board poses, or reprojection errors of the raw corners.
    intrinsics : {'fixed', 'free'}
        With ``pixels``: estimate fx, fy, cx, cy and the distortion jointly.
    joint_model_p : float
        Significance level of the test that keeps a joint-model term (two-sided Wald test of
        ``x_k = 0``, module docstring): terms the data do not support at this level are fixed
        at 0, one at a time, least significant first; 0 keeps every identifiable term.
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
    weighting: str = "auto"
    outlier_p: float = 1e-3
    residual: str = "pose"
    intrinsics: str = "fixed"
    joint_model_p: float = 0.0

    def __post_init__(self) -> None:
        # the strings are checked here, once
        residual_kind(self.mode, self.pairs, self.residual, self.intrinsics)
        joint_block(self.joint_model)
        if self.max_iterations < 1 or not self.step_tol > 0 or not 0 <= self.sv_floor < 1:
            raise ValueError("max_iterations >= 1, step_tol > 0 and 0 <= sv_floor < 1 required")
        if self.weighting not in WEIGHTINGS:
            raise ValueError(f"identify.weighting must be one of {', '.join(WEIGHTINGS)}, "
                             f"got {self.weighting!r}")
        if not 0 <= self.outlier_p < 1:
            raise ValueError(f"identify.outlier_p must be in [0, 1), got {self.outlier_p}")
        if not 0 <= self.joint_model_p < 1:
            raise ValueError(f"identify.joint_model_p must be in [0, 1), got "
                             f"{self.joint_model_p}")

    @property
    def kind(self) -> PoseResidual | Pixels:
        """The residual kind of ``mode``, ``pairs``, ``residual`` and ``intrinsics`` (pixels:
        with ``outlier_p`` for its corner test)."""
        kind = residual_kind(self.mode, self.pairs, self.residual, self.intrinsics)
        return replace(kind, outlier_p=self.outlier_p) if isinstance(kind, Pixels) else kind

    def parameters(self, nominal: DHTable | Parameters) -> Parameters:
        """The parameter set to identify: the nominal table and the joint model's block."""
        params = as_parameters(nominal)
        block = joint_block(self.joint_model)
        if block is None or params.has("joint"):
            return params
        return Parameters.from_dh(params.dh, [(block, np.zeros(len(block)))])


def effective_weighting(options: IdentifyOptions, has_covariance: bool) -> str:
    """``'none'`` or ``'per_view'``: what ``options.weighting`` means for these measurements.

    ``auto`` is ``per_view`` exactly when the measurements carry pose covariances; an explicit
    ``per_view`` without them is an error; the pixel residual's weights need no covariances
    (pixel and joint noise, both estimated), so it is ``per_view`` unless ``none``.
    """
    if options.residual == "pixels":        # corner weights need no covariances
        return "none" if options.weighting == "none" else "per_view"
    if options.weighting == "auto":
        return "per_view" if has_covariance else "none"
    if options.weighting == "per_view" and not has_covariance:
        raise ConfigError("identify.weighting=per_view needs pose covariances in the "
                         "measurements; these have none (use identify.weighting=none)")
    return options.weighting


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
        Residual RMS (position mm, orientation deg) of the mode's own errors (pixels: of
        absolute pose errors against the measured poses).
    reprojection_rms_px : tuple of float, or None
        Pixels: ``sqrt(mean_j |e_j|^2)`` of the corners' reprojection errors (px) with the
        nominal and with the calibrated model, over the corners the fit used (the views not
        left out; a weighted fit's corners that passed the corner test); None for poses.
    reprojection_corners : int
        How many corners that is (0 for poses).
    covariance : array, shape (n_params, n_params)
        Of the identified errors (NaN rows/columns where unidentified).
    nominal_parameters, calibrated_parameters : Parameters
        The whole parameter sets (every block).
    weighting : {'none', 'per_view'}
        The weighting used (`effective_weighting`).
    residual : {'pose', 'pixels'}
    variance_factor : float
        ``s^2 = |W e|^2 / (m - r)`` of a weighted fit (NaN unweighted).
    outlier_views : tuple of OutlierView
        Views left out by the outlier test, in the order they were found.
    outlier_corners : tuple of OutlierCorners
        Pixels, weighted: corners left out by the corner test (`rmc.pixels.screen_corners`),
        per view of the final fit.
    view_sigma_px : float
        Pixels, weighted: ``sqrt(c)``, the noise (px) a view's corners share along its rigid
        motions (`rmc.pixels`); NaN otherwise.
    condition_number_mm_deg : float
        kappa with rows and columns in mm and degrees (px and unit-1 columns as they are).
    joint_terms_fixed : tuple of (str, float)
        Joint-model terms fixed at 0 by the significance test (``joint_model_p``), in the
        order fixed, each with its ``|x| / sigma`` when it was fixed; they are not identified.
    measurement_scale, joint_sigma_rad : float
        The variance components of a weighted fit (`rmc.weighting.estimate_components`):
        the factor ``a`` on the measured pose covariances (1 when the camera's covariances
        are right; for pixels the corner variance in px^2) and the joint noise ``sqrt(b)``
        (rad); NaN unweighted.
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
    weighting: str = "none"
    residual: str = "pose"
    variance_factor: float = float("nan")
    outlier_views: tuple[OutlierView, ...] = ()
    outlier_corners: tuple[OutlierCorners, ...] = ()
    view_sigma_px: float = float("nan")
    condition_number_mm_deg: float = float("nan")
    measurement_scale: float = float("nan")
    joint_sigma_rad: float = float("nan")
    joint_terms_fixed: tuple[tuple[str, float], ...] = ()
    reprojection_rms_px: tuple[float, float] | None = None
    reprojection_corners: int = 0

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
    keep, rank, _ = _identifiable_columns(J, sv_floor)
    return keep, rank


def _identifiable_columns(J: np.ndarray, sv_floor: float) -> tuple[np.ndarray, int, np.ndarray]:
    """`identifiable_columns` and the singular values of J (descending)."""
    n = J.shape[1]
    if J.shape[0] > n:
        J = np.linalg.qr(J, mode="r")  # same singular values, n x n
    s = np.linalg.svd(J, compute_uv=False)
    if s.size == 0 or s[0] == 0:
        return np.zeros(n, dtype=bool), 0, s
    tol = singular_threshold(n, sv_floor) * s[0]
    rank = int(np.sum(s > tol))
    # Fast path: in QR without pivoting |R_kk| is what column k adds to the span of the
    # columns before it, so the columns with a non-negligible |R_kk| are the earliest basis.
    R = J if J.shape[0] == n and not np.tril(J, -1).any() else np.linalg.qr(J, mode="r")
    keep = np.abs(np.diag(R)) > tol
    if keep.sum() == rank and _rank(R[:, keep], tol) == rank:
        return keep, rank, s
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
    return keep, rank, s


def _rank(J: np.ndarray, tol: float) -> int:
    return int(np.sum(np.linalg.svd(J, compute_uv=False) > tol))


_STRUCTURAL_CACHE: dict[bytes, tuple[np.ndarray, int]] = {}
#: Scale of the generic joint torques (N m) of the structural rank of a compliance model.
_GENERIC_TAU_NM = 20.0


def structural_identifiability(nominal: DHTable | Parameters, joint_limits_rad: np.ndarray,
                               mode: Mode | PoseResidual | Pixels, pairs: Pairs = "consecutive",
                               n_poses: int = 60, seed: int = 0, sv_floor: float = 1e-10,
                               like: Observations | None = None,
                               loaded_joints: np.ndarray | None = None
                               ) -> tuple[np.ndarray, int]:
    """What the model can identify at all: `identifiable_columns` at generic random poses.

    Parameters
    ----------
    nominal : DHTable or Parameters
    joint_limits_rad : array, shape (7, 2)
    mode : str or residual kind
        ``'relative'``/``'absolute'`` (with ``pairs``), or a residual kind.
    like : Observations, optional
        Observations whose target and camera a pixel residual's generic views use.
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
                    np.array([n_poses, seed, sv_floor]).tobytes(),
                    b"" if like is None or like.corners is None else like.corners.fingerprint()])
    if key not in _STRUCTURAL_CACHE:
        rng = np.random.default_rng(seed)
        q = rng.uniform(lo, hi, size=(n_poses, lo.size))
        tau = None
        if params.has("joint"):
            tau = rng.normal(0.0, _GENERIC_TAU_NM, size=q.shape) * loaded
        obs = kind.generic_observations(params, q, tau, like)
        _, J = kind.errors_and_jacobian(params, obs)
        if len(_STRUCTURAL_CACHE) > 64:
            _STRUCTURAL_CACHE.clear()
        _STRUCTURAL_CACHE[key] = identifiable_columns(J, sv_floor)
    keep, rank = _STRUCTURAL_CACHE[key]
    return keep.copy(), rank


def condition_number_mm_deg(J: np.ndarray, row_scale: np.ndarray, units: tuple[str, ...]
                            ) -> float:
    """kappa of J in the units of the paper's tables: rows and columns in mm and degrees.

    Parameters
    ----------
    J : array, shape (m, n)
        Jacobian in internal units (rows m/rad or px; columns per m, rad, ...).
    row_scale : array, shape (m,)
        Factor of each row to mm or degrees (1 for px).
    units : tuple of str, length n
        Column units (`rmc.parameters`): ``m`` columns are divided by 1e3 (per mm), ``rad``
        columns by 180/pi (per degree), others kept.

    Returns
    -------
    float
    """
    col = np.array([1e3 if u == "m" else 180.0 / np.pi if u == "rad" else 1.0 for u in units])
    s = np.linalg.svd(row_scale[:, None] * J / col, compute_uv=False)
    return float(s[0] / s[-1]) if s[-1] > 0 else float("inf")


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
             tau_Nm: np.ndarray | None = None, *,
             covariance: np.ndarray | None = None,
             corners: CornerObservations | None = None,
             pose_id: np.ndarray | None = None) -> Identification:
    """Identify the model's errors from joint angles and measured board poses (or corners).

    Parameters
    ----------
    nominal : DHTable or Parameters
        The model in the controller; the iteration starts here. A DH table gets the joint
        model's block of ``options`` (starting at zero), and with free intrinsics the camera's.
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
    covariance : array, shape (n_poses, 6, 6), optional
        Pose covariances ``[t (m), r (rad)]`` (per-view weighting).
    corners : CornerObservations, optional
        Detected corners (``options.residual='pixels'``).
    pose_id : array of int, shape (n_poses,), optional
        Pose ids for the list of outlier views (default 0..n-1).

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
    obs = Observations(q_rad, T_cam_board, tau_Nm, covariance, corners, pose_id)
    return identify_observations(nominal, obs, options, joint_limits_rad)


def identify_observations(nominal: DHTable | Parameters, obs: Observations,
                          options: IdentifyOptions = IdentifyOptions(),
                          joint_limits_rad: np.ndarray | None = None) -> Identification:
    """`identify` on an `Observations` (every field: torques, covariances, corners, ids).

    BLAS runs on one thread meanwhile (`rmc.blas`: the products are a few dozen columns wide).
    """
    with one_blas_thread():
        return _identify_observations(nominal, obs, options, joint_limits_rad)


def _identify_observations(nominal: DHTable | Parameters, obs: Observations,
                           options: IdentifyOptions, joint_limits_rad: np.ndarray | None
                           ) -> Identification:
    kind = options.kind
    params0 = options.parameters(nominal)
    if isinstance(kind, Pixels) and obs.corners is None:
        raise ConfigError("identify.residual=pixels needs the detected corners (corners.csv); "
                          "these measurements have none (use identify.residual=pose)")
    if isinstance(kind, Pixels):
        params0 = kind.parameters(params0, obs.corners)
    if params0.has("joint") and any(n.endswith(".compliance") for n in params0.names) \
            and obs.tau_Nm is None:
        raise ValueError(f"identify.joint_model={options.joint_model} needs the joint torques "
                         "at rest (poses.csv columns tau1..tau7); the dataset has none")
    weighting = effective_weighting(options, obs.covariance is not None)

    structural = None
    if joint_limits_rad is not None:
        structural = structural_identifiability(
            params0, joint_limits_rad, kind, n_poses=options.structural_poses,
            seed=options.seed, sv_floor=options.sv_floor, like=obs,
            loaded_joints=loaded_joints(obs.tau_Nm))
        need = kind.min_poses(structural[1])
        if len(obs) < need and not options.allow_rank_deficient:
            raise TooFewPosesError(
                f"{len(obs)} poses give {kind.rows_per_observation * kind.n_observations(len(obs))}"
                f" equations; the {structural[1]} identifiable parameters of {kind.name} mode "
                f"need at least {need} poses")

    sub, fit, noise, outliers = _fit_without_outliers(params0, obs, kind, options, weighting,
                                                      structural)
    fixed_terms: list[tuple[str, float]] = []
    if options.joint_model_p > 0 and params0.has("joint"):
        fixed, fixed_terms = _unsupported_joint_terms(fit, noise, params0,
                                                      options.joint_model_p)
        if fixed.any():        # the views are tested again under the reduced model
            sub, fit, noise, outliers = _fit_without_outliers(params0, obs, kind, options,
                                                              weighting, structural, fixed)
            noise = (_covariance_with_terms_free(fit, kind, fixed), *noise[1:])
    return _identification(fit, kind, options, weighting, tuple(outliers), noise,
                           tuple(fixed_terms))


def _covariance_with_terms_free(fit: _Fit, kind, fixed: np.ndarray) -> np.ndarray:
    """The covariance of ``fit``'s kept parameters (r, r) as if the ``fixed`` columns were
    free: the same rows, weights and residual, the fixed terms' columns added (module
    docstring: sigma after the significance test)."""
    freed = fit.keep | fixed
    cov = _noise(replace(fit, keep=freed, svd=None, full_rank=False), kind)[0]
    sel = fit.keep[freed]
    return cov[np.ix_(sel, sel)]


def _fit_without_outliers(params0: Parameters, obs: Observations, kind,
                          options: IdentifyOptions, weighting: str, structural,
                          fixed: np.ndarray | None = None) -> tuple:
    """The fit, and the view-level outlier test until no view fails (module docstring):
    ``(observations kept, fit, noise, outlier views)``."""
    sub = obs
    fit = _fit(params0, sub, kind, options, weighting, structural, fixed)
    noise = _noise(fit, kind)
    outliers: list[OutlierView] = []
    while options.outlier_p > 0 and len(sub) > max(kind.min_poses(fit.rank) + 1, 3):
        test = view_statistics(_view_terms(fit, sub, kind, noise), options.outlier_p)
        worst = test.worst()
        if worst is None:
            break
        reduced = sub.subset(np.delete(np.arange(len(sub)), worst))
        try:
            fit_reduced = _fit(params0, reduced, kind, options, weighting, structural, fixed)
        except RankDeficiencyError:
            break              # without it a parameter is lost: the view stays in
        outliers.append(outlier_view(int(sub.pose_id[worst]), test, worst))
        sub, fit = reduced, fit_reduced
        noise = _noise(fit, kind)
    return sub, fit, noise, outliers


def _unsupported_joint_terms(fit, noise, params0: Parameters, p: float
                             ) -> tuple[np.ndarray, list[tuple[str, float]]]:
    """Backward elimination of joint-model terms by the Wald test at level ``p`` (module
    docstring): the columns to fix (bool, n_params) and the names fixed with their
    ``|x| / sigma``.

    Each step conditions the fit's linear estimate ``x`` (covariance ``C``) on the fixed term,
    ``x - C e_k x_k / C_kk`` and ``C - C e_k e_k^T C / C_kk``: the least-squares fit with
    ``x_k = 0`` under the same weights, so the sequence needs no refit.
    """
    z_crit = NormalDist().inv_cdf(1.0 - p / 2.0)
    cols = np.flatnonzero(fit.keep)
    x = (fit.x - params0)[cols]
    C = np.array(noise[0], dtype=float)
    joint = np.zeros(params0.size, dtype=bool)
    joint[params0.slice("joint")] = True
    free = joint[cols]
    terms: list[tuple[str, float]] = []
    while free.any():
        z = np.abs(x) / np.sqrt(np.where(free, np.diag(C), 1.0))
        k = int(np.flatnonzero(free)[np.argmin(z[free])])
        if z[k] >= z_crit:
            break
        g = C[:, k] / C[k, k]
        x = x - g * x[k]
        C = C - np.outer(g, C[k])
        free[k] = False
        terms.append((params0.names[cols[k]], float(z[k])))
    fixed = np.zeros(params0.size, dtype=bool)
    fixed[[params0.index(n) for n, _ in terms]] = True
    return fixed, terms


@dataclass(frozen=True)
class _Fit:
    """One Gauss-Newton fit (internal)."""

    params0: Parameters
    x: Parameters
    e: np.ndarray               # unweighted errors at x
    J: np.ndarray               # unweighted Jacobian at x (all columns)
    keep: np.ndarray
    rank: int
    whitening: object | None
    ew: np.ndarray
    Jw: np.ndarray
    singular_values: np.ndarray
    iterations: int
    stop_reason: str
    history: list
    rms_before: tuple[float, float]
    obs: Observations
    components: np.ndarray | None = None   # (a, b) of a weighted fit
    svd: tuple | None = None               # of Jw[:, keep] at x, when the fit has it
    full_rank: bool = False                # Jw[:, keep] at x: kappa below Eq. 13's bound
    e_start: np.ndarray | None = None      # unweighted errors at params0


def _fit(params0: Parameters, obs: Observations, kind, options: IdentifyOptions,
         weighting: str, structural: tuple[np.ndarray, int] | None,
         fixed: np.ndarray | None = None) -> _Fit:
    """Gauss-Newton with the SVD on the errors of ``obs``; weighted: then the variance
    components at that fit (`rmc.weighting.estimate_components`) and Gauss-Newton on the
    whitened errors from there (its first step the estimate's own weighted linear fit).
    ``fixed`` (bool, n_params): columns held at their start (joint terms the significance test
    fixed), after the rank check."""
    names = params0.names
    n_params = params0.size
    e0, J0 = kind.errors_and_jacobian(params0, obs)
    keep, rank, singular_values = _identifiable_columns(J0, options.sv_floor)
    if structural is not None and rank < structural[1] and not options.allow_rank_deficient:
        affected = [n for n, s, k in zip(names, structural[0], keep) if s and not k]
        raise RankDeficiencyError(
            f"rank deficient pose set: rank {rank} of the {structural[1]} that {kind.name} "
            f"mode reaches with generic poses; not identifiable from these poses: "
            f"{', '.join(affected)}", rank, structural[1], affected)
    if rank == 0:
        raise RankDeficiencyError("rank deficient pose set: the Jacobian is zero", 0,
                                  n_params, list(names))
    if fixed is not None:      # kept columns are independent: each fixed one is one less rank
        rank -= int(np.sum(keep & fixed))
        keep = keep & ~fixed
    rms_before = _pose_rms(kind, params0, obs, e0)
    e_start = e0
    # unweighted first: the components are estimated at a fit, and the weighted fit
    # starts there (one or two steps)
    x, (e0, J0, e, J), history, iterations, stop_reason, svd, full_rank = _gauss_newton(
        params0, (e0, J0, e0, J0), _evaluator(kind, obs, None), keep, options,
        # the weighted fit goes on from here: near the minimum is enough
        _STATIONARY if weighting != "per_view" else _STAGE_STATIONARY)
    W, theta = None, None
    if weighting == "per_view":
        W, theta, *linear_fit = kind.variance_components(params0, obs, J0, e0, keep)
        x, (e0, J0, e, J), history_w, it_w, stop_reason, svd, full_rank = _gauss_newton(
            x, (e0, J0, None, None), _evaluator(kind, obs, W), keep, options,
            first=linear_fit[0] if linear_fit else None,
            whiten=lambda st: (st[0], st[1], *_whiten(W, st[0], st[1])))
        history, iterations = history + history_w, iterations + it_w
    elif svd is None:          # the unweighted noise model and kappa share J's SVD at x
        svd = np.linalg.svd(J[:, keep], full_matrices=False)
    return _Fit(params0, x, e0, J0, keep, rank, W, e, J, singular_values, iterations,
                stop_reason, history, rms_before, obs, theta, svd, full_rank, e_start)


#: The unweighted fit before a weighted one stops at this predicted decrease (of the cost).
_STAGE_STATIONARY = 1e-4
def _evaluator(kind, obs: Observations, W):
    """``x -> (e, J, W e, W J)`` (unweighted twice without ``W``)."""
    def evaluate(x: Parameters) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        e, J = kind.errors_and_jacobian(x, obs)
        if W is None:
            return e, J, e, J
        return (e, J, *_whiten(W, e, J))
    return evaluate


def _whiten(W, e: np.ndarray, J: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """``(W e, W J)`` by one application of ``W`` to ``[J | e]``."""
    WJe = W.apply(np.column_stack([J, e]))
    return WJe[:, -1], WJe[:, :-1]


def _gauss_newton(x: Parameters, state: tuple, evaluate, keep: np.ndarray,
                  options: IdentifyOptions, stationary: float = _STATIONARY,
                  first: tuple | None = None, whiten=None) -> tuple:
    """Gauss-Newton steps on the kept columns from ``x`` (``state = evaluate(x)``).

    ``first``: ``(step, predicted, cost, condition_bound)`` of the first iteration when the
    caller has it (`rmc.weighting.VarianceComponents.linear_fit`); then ``state``'s whitened
    half may be None and ``whiten(state)`` completes it when it is needed.

    Returns ``(x, state, cost_history, iterations, stop_reason, svd, full_rank)``, ``svd`` the
    thin SVD of the final (weighted) Jacobian's kept columns when the last iteration computed
    it, else None; ``full_rank`` when the final Jacobian's condition bound was below Eq. 13's
    threshold (its rank is its column count).
    """
    n_params = keep.size
    r = int(keep.sum())
    if first is not None and first[3] * singular_threshold(r, options.sv_floor) >= 1.0:
        first = None           # a singular value may be below Eq. 13's threshold: the SVD
    if first is None and state[2] is None:
        state = whiten(state)
    e, J = state[2], state[3]
    cost = float(e @ e) if first is None else first[2]
    history = [cost]
    stop_reason, iterations, svd = "max_iterations", 0, None
    for iterations in range(1, options.max_iterations + 1):
        if iterations == 1 and first is not None:
            step_k, predicted, svd = first[0], first[1], None
        else:
            step_k, predicted, svd = _pseudo_inverse_step(J[:, keep], e, options.sv_floor)
        full_rank = svd is None    # the QR's (or first's) bound held for this state's J
        step = np.zeros(n_params)
        step[keep] = step_k
        # Gauss-Newton's predicted decrease |U^T e|^2 vanishes at the least-squares minimum;
        # near it, rounding keeps the step from reaching step_tol when J is ill-conditioned.
        if np.abs(step).max() < options.step_tol or predicted <= stationary * cost:
            stop_reason = "converged"
            break
        svd = None             # of the Jacobian before the step
        # |step|^2 in units of the estimate's covariance s^2 (Jw^T Jw)^-1, s^2 = cost/(m - r)
        if (predicted * (state[0].size - step_k.size) <= _LINEAR_FINISH_SIGMA**2 * cost
                and stationary <= _STATIONARY):
            # the last step: the next one would be O(step^2) (far below stationary), so the
            # errors at x + step are their linear prediction and J is kept (module docstring)
            if state[2] is None:
                state = whiten(state)
            x = x + step
            e_u, J_u, ew, Jw = state
            e_u = e_u - J_u[:, keep] @ step_k
            ew = e_u if Jw is J_u else ew - Jw[:, keep] @ step_k    # unweighted: the same
            state = (e_u, J_u, ew, Jw)
            cost = float(ew @ ew)
            history.append(cost)
            iterations += 1        # the convergence check the prediction stands for
            stop_reason = "converged"
            break
        # Backtracking keeps Gauss-Newton monotone from far starts (7.theta ~ 60 deg).
        t = 1.0
        for _ in range(20):
            trial = x + t * step
            ev_trial = evaluate(trial)
            cost_trial = float(ev_trial[2] @ ev_trial[2])
            if cost_trial <= cost:
                break
            t *= 0.5
        if cost_trial > cost:
            stop_reason = "diverging"
            break
        x, state, cost = trial, ev_trial, cost_trial
        e, J = state[2], state[3]
        full_rank = False          # this J is not factorised yet
        history.append(cost)
        if t * np.abs(step).max() < options.step_tol:
            stop_reason = "converged"
            break
    if state[2] is None:       # stopped at the start
        state = whiten(state)
    return x, state, history, iterations, stop_reason, svd, full_rank


def _pseudo_inverse_step(Jk: np.ndarray, e: np.ndarray, sv_floor: float
                         ) -> tuple[np.ndarray, float, tuple | None]:
    """The step ``Jk^+ e`` with singular values below the Eq. 13 threshold dropped, and the
    predicted decrease ``|U^T e|^2`` over the singular values kept.

    When every singular value is above the threshold, both come from the QR factorisation of
    ``[Jk | e]``: ``Jk = Q R`` and ``z = Q^T e`` give the step ``R^-1 z`` and the decrease
    ``|z|^2`` (a third of the SVD's time). ``||R||_F ||R^-1||_F`` bounds the condition number
    from above, so below ``1 / threshold`` no singular value can be dropped; otherwise (or
    when R is singular) the SVD is used as Eqs. 11-13 state it.

    Returns
    -------
    step : array, shape (r,)
    predicted : float
    svd : tuple or None
        The thin SVD of ``Jk`` when it was computed.
    """
    m, r = Jk.shape
    rel_tol = singular_threshold(r, sv_floor)
    if m > r:
        Rz = np.linalg.qr(np.column_stack([Jk, e]), mode="r")
        R, z = Rz[:r, :r], Rz[:r, r]
        from scipy.linalg.lapack import dtrtri  # here: scipy.linalg costs 0.15 s to import

        R_inv, info = dtrtri(R, lower=0)
        if info == 0 and np.linalg.norm(R) * np.linalg.norm(R_inv) * rel_tol < 1.0:
            return R_inv @ z, float(z @ z), None
    U, s, Vt = svd = np.linalg.svd(Jk, full_matrices=False)
    tol = rel_tol * s[0]
    s_inv = np.where(s > tol, 1.0 / np.where(s > tol, s, 1.0), 0.0)  # Eqs. 11-13
    Ue = U.T @ e
    return Vt.T @ (s_inv * Ue), float(np.sum(Ue[s > tol] ** 2)), svd


def _pose_rms(kind, x: Parameters, obs: Observations, e: np.ndarray) -> tuple[float, float]:
    """RMS of the kind's own pose errors; for pixels, of absolute pose errors against the
    measured poses."""
    if isinstance(kind, Pixels):
        return error_rms(absolute_errors(board_pose(x, obs.q_rad, obs.tau_Nm), obs.T_cam_board))
    return error_rms(e)


def _noise(fit: _Fit, kind) -> tuple[np.ndarray, float, float, float, float]:
    """Covariance of the kept parameters, per-view noise levels (position m, orientation
    rad), the variance factor of a weighted fit (NaN unweighted) and ``s^2 = |e_w|^2/(m-r)``.
    """
    m = fit.ew.size
    dof = m - int(fit.keep.sum())
    sigma_hat2 = float(fit.ew @ fit.ew) / dof if dof > 0 else float("nan")
    if fit.whitening is None:
        cov_k, sigma_p, sigma_r = kind.noise_covariance(fit.J[:, fit.keep], fit.e, fit.obs,
                                                        svd=fit.svd)
        return cov_k, sigma_p, sigma_r, float("nan"), sigma_hat2
    Jw = fit.Jw[:, fit.keep]
    cov_k = sigma_hat2 * np.linalg.inv(Jw.T @ Jw)
    if isinstance(kind, Pixels):   # corner rows: no pose noise levels
        return cov_k, float("nan"), float("nan"), sigma_hat2, sigma_hat2
    # typical per-view noise the weights imply (both components), scaled by the variance factor
    C = fit.whitening.view_cov
    tr = np.einsum("nii->ni", C)
    sigma_p = float(np.sqrt(sigma_hat2 * np.mean(tr[:, :3].sum(1)) / 3.0))
    sigma_r = float(np.sqrt(sigma_hat2 * np.mean(tr[:, 3:].sum(1)) / 3.0))
    return cov_k, sigma_p, sigma_r, sigma_hat2, sigma_hat2


def _view_terms(fit: _Fit, obs: Observations, kind, noise):
    """The outlier test's terms: measured covariances (per_view), the §6 levels (none)."""
    if isinstance(kind, Pixels):
        return kind.view_terms(fit.x, obs, fit.keep, fit.e, fit.J, fit.whitening)
    W = fit.whitening
    if W is None:
        W = kind.whitening(obs, isotropic_noise_covariance(len(obs), noise[1], noise[2]))
        return kind.view_terms(fit.x, obs, fit.keep, fit.e, fit.J, W)
    return kind.view_terms(fit.x, obs, fit.keep, fit.e, fit.J, W,
                           whitened=(fit.ew, fit.Jw[:, fit.keep]))


def _identification(fit: _Fit, kind, options: IdentifyOptions, weighting: str,
                    outliers: tuple[OutlierView, ...], noise,
                    joint_terms_fixed: tuple[tuple[str, float], ...] = ()) -> Identification:
    params0, x, keep = fit.params0, fit.x, fit.keep
    n_params = params0.size
    m = fit.ew.size
    Jw = fit.Jw[:, keep]
    if fit.svd is None and fit.full_rank:      # kappa bounded below the threshold
        s, rank = None, int(keep.sum())
    else:
        s = np.linalg.svd(Jw, compute_uv=False) if fit.svd is None else fit.svd[1]
        rank = int(np.sum(s > singular_threshold(s.size, options.sv_floor) * s[0]))
    cov_k, sigma_p, sigma_r, variance_factor, sigma_hat2 = noise
    cov = np.full((n_params, n_params), np.nan)
    cov[np.ix_(keep, keep)] = cov_k
    std = np.full(n_params, np.nan)
    std[keep] = np.sqrt(np.diag(cov_k))
    Jk = fit.J[:, keep]        # kappa of the geometry, unweighted (comparable across modes)
    sk = s if fit.whitening is None else np.linalg.svd(Jk, compute_uv=False)
    units = tuple(u for u, k in zip(params0.units, keep) if k)
    return Identification(
        mode=kind.name, pairs=options.pairs, nominal=params0.dh, calibrated=x.dh,
        error=x - params0, std=std, identified=keep, rank=rank,
        condition_number=float(sk[0] / sk[-1]), condition_number_scaled=_scaled_condition(Jk),
        singular_values=fit.singular_values, iterations=fit.iterations,
        converged=fit.stop_reason == "converged", stop_reason=fit.stop_reason, n_rows=m,
        # a weighted pixel fit: the corner noise in px (its variance component, scaled)
        sigma_hat=float(np.sqrt(sigma_hat2 * (fit.components[0] if isinstance(kind, Pixels)
                                              and fit.components is not None else 1.0))),
        sigma_position_m=sigma_p,
        sigma_orientation_rad=sigma_r, cost_history=np.array(fit.history),
        rms_before=fit.rms_before, rms_after=_pose_rms(kind, x, fit.obs, fit.e),
        covariance=cov, nominal_parameters=params0, calibrated_parameters=x,
        weighting=weighting, residual=options.residual, variance_factor=variance_factor,
        outlier_views=outliers,
        outlier_corners=kind.outlier_corners(fit.obs, fit.whitening)
        if isinstance(kind, Pixels) else (),
        view_sigma_px=float(np.sqrt(fit.components[2])) if isinstance(kind, Pixels)
        and fit.components is not None else float("nan"),
        measurement_scale=float("nan") if fit.components is None else float(fit.components[0]),
        joint_sigma_rad=float("nan") if fit.components is None
        else float(np.sqrt(fit.components[1])),
        joint_terms_fixed=joint_terms_fixed,
        condition_number_mm_deg=condition_number_mm_deg(Jk, kind.row_scale(Jk.shape[0]), units),
        **(_reprojection(kind, fit) if isinstance(kind, Pixels) else {}))


def _reprojection(kind: Pixels, fit: _Fit) -> dict:
    """`Identification`'s reprojection fields of a pixel fit: nominal and calibrated RMS over
    the corners the fit used."""
    (before, n), (after, _) = (kind.reprojection_rms(e, fit.whitening)
                               for e in (fit.e_start, fit.e))
    return {"reprojection_rms_px": (before, after), "reprojection_corners": n}


def validation_rms(dh: DHTable, q_rad: np.ndarray, T_cam_board: np.ndarray, mode: Mode,
                   pairs: Pairs = "consecutive") -> tuple[float, float]:
    """RMS position [mm] and orientation [deg] error of a model against measured poses."""
    return error_rms(pose_errors(dh, q_rad, T_cam_board, mode, pairs))


__all__ = ["IdentifyOptions", "Identification", "identify", "identify_observations",
           "identifiable_columns", "effective_weighting", "condition_number_mm_deg",
           "PAPER_CONDITION_NUMBER", "WEIGHTINGS", "RESIDUALS", "INTRINSICS",
           "structural_identifiability", "loaded_joints", "validation_rms", "min_poses", "IS_ANGLE",
           "JOINT_MODELS", "MODES"]
