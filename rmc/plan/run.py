"""A planning run, as ``rmc-plan`` makes it, and the plan alone, as a calibration uses it.

`run_plan`: draw the visible candidate pool (`rmc.plan.candidates`), precompute its blocks
(`rmc.plan.pool`), plan the poses (`rmc.plan.search`), compare the plan with random sets of the
same size drawn from the same pool, and compute the kappa-vs-poses curve of the paper's Fig. 5
(`rmc.plan.figure`). `planned_poses`: the candidates and the plan only. Occlusion by the scene
is the caller's callable (``sim.poses.scene_occlusion`` with MuJoCo); the core never renders.
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field

import numpy as np

from ..camera import BoardSpec, CameraIntrinsics
from ..dh import PARAMETER_NAMES, DHTable
from ..exceptions import ConfigError
from ..identify import min_poses
from ..residuals import MODES, PAIRINGS
from ..robot import RobotSpec
from ..setup import DEFAULT_SETUP
from ..visibility import ViewLimits
from .candidates import Occlusion, sample_candidates
from .figure import kappa_curve, plans_for_curve, random_sequences
from .indices import REPORT_KEYS
from .pool import CandidatePool, candidate_pool, jacobian_indices, sequence_indices
from .search import Plan, PlanOptions, one_blas_thread, plan_poses


@dataclass(frozen=True)
class PlanSetup:
    """The robot, its nominal model in the reference frame, the camera and the board.

    Attributes
    ----------
    robot : RobotSpec
        Joint limits (rad) and link radii (m); for eye-in-hand its row ``n`` is the camera
        mount.
    nominal : DHTable
        The nominal chain from the reference frame: the camera's (`rmc.robot.nominal_table`),
        or the board's for eye-in-hand (`rmc.robot.nominal_table_eye_in_hand`).
    camera : CameraIntrinsics
    board : BoardSpec
    rig : {'eye_to_hand', 'eye_in_hand'}
        The config's ``setup`` (`rmc.setup`): what ``nominal`` describes.
    """

    robot: RobotSpec
    nominal: DHTable
    camera: CameraIntrinsics
    board: BoardSpec
    rig: str = DEFAULT_SETUP


@dataclass(frozen=True)
class PlanSettings:
    """configs/plan/*.yaml, in SI units.

    Attributes
    ----------
    candidates : int
        Visible candidate configurations in the pool.
    index : str
        The observability index maximised (`PlanOptions`).
    limits : ViewLimits
        Of the candidates (the floor clearance goes to the occlusion test).
    max_draws : int
        Random configurations drawn before giving up.
    screen, max_passes, rel_tol
        Of the search (`PlanOptions`).
    random_draws : int
        Random pose sets of the same size, for comparison.
    curve_points : int
        Planned sizes on the kappa-vs-poses curve.
    """

    candidates: int = 1000
    index: str = "O4"
    limits: ViewLimits = field(default_factory=ViewLimits)
    max_draws: int = 2_000_000
    screen: int = 64
    max_passes: int = 30
    rel_tol: float = 1e-6
    random_draws: int = 50
    curve_points: int = 8

    def __post_init__(self) -> None:
        for name in ("candidates", "random_draws", "curve_points", "max_draws"):
            if getattr(self, name) < 1:
                raise ConfigError(f"plan.{name} must be >= 1, got {getattr(self, name)}")
        lim = self.limits
        if not 0 < lim.max_angle_rad <= np.pi / 2 or lim.joint_margin_rad < 0 \
                or lim.margin_px < 0:
            raise ConfigError("plan.max_angle_deg must lie in (0, 90], plan.margin_rad and "
                              "plan.margin_px must be >= 0")

    def options(self) -> PlanOptions:
        return PlanOptions(index=self.index, screen=self.screen, max_passes=self.max_passes,
                           rel_tol=self.rel_tol)


@dataclass(frozen=True)
class PlanRun:
    """Everything `rmc-plan` writes.

    Attributes
    ----------
    pool : CandidatePool
    plan : Plan
    planned : dict
        `jacobian_indices` of the plan.
    random_median, random_quartiles : dict
        Per key of `REPORT_KEYS`: the median and the [25, 75] % of the random sets.
    curve : dict
        The kappa-vs-poses data (`rmc.plan.figure.plot_kappa_vs_poses`).
    random_draws : int
    occlusion : str
        How occlusion was tested.
    occlusion_tested, occlusion_hidden : int
        Geometrically visible views given to the occlusion test, and those it rejected.
    seconds : dict
        Wall time of the stages, s.
    """

    pool: CandidatePool
    plan: Plan
    planned: dict
    random_median: dict
    random_quartiles: dict
    curve: dict
    random_draws: int
    occlusion: str
    occlusion_tested: int
    occlusion_hidden: int
    seconds: dict


def _check_mode(mode: str, pairs: str) -> None:
    if mode not in MODES or pairs not in PAIRINGS:
        raise ConfigError(f"mode must be one of {', '.join(MODES)} and pairs one of "
                          f"{', '.join(PAIRINGS)}, got {mode!r} and {pairs!r}")


def _candidates(setup: PlanSetup, settings: PlanSettings, rng: np.random.Generator,
                occluded: Occlusion | None) -> np.ndarray:
    return sample_candidates(setup.nominal, setup.robot.joint_limits_rad, setup.camera,
                             setup.board, settings.candidates, rng, settings.limits,
                             occluded=occluded, max_draws=settings.max_draws, setup=setup.rig)


def _pool(setup: PlanSetup, q_pool: np.ndarray, mode: str, pairs: str) -> CandidatePool:
    return candidate_pool(setup.nominal, q_pool, mode, pairs,
                          joint_limits_rad=setup.robot.joint_limits_rad)


def planned_poses(setup: PlanSetup, n_poses: int, mode: str, pairs: str,
                  settings: PlanSettings, seed: int, occluded: Occlusion | None = None
                  ) -> np.ndarray:
    """Plan ``n_poses`` poses (for ``rmc-calibrate poses=planned``): candidates, selection and
    ordering, without the comparisons and the curve of `run_plan` (the same plan for the same
    seed).

    Returns
    -------
    q_rad : array, shape (n_poses, 7)
        In the planned order.
    """
    options = settings.options()
    _check_mode(mode, pairs)
    q_pool = _candidates(setup, settings, np.random.default_rng(seed), occluded)
    return plan_poses(_pool(setup, q_pool, mode, pairs), n_poses, options).q_rad


def _summary(values: np.ndarray) -> tuple[float, float, float]:
    finite = np.where(np.isfinite(values), values, np.inf)
    return tuple(float(x) for x in np.percentile(finite, [25, 50, 75]))


def run_plan(setup: PlanSetup, n_poses: int, mode: str, pairs: str, settings: PlanSettings,
             seed: int, occluded: Occlusion | None = None, occlusion: str = "none") -> PlanRun:
    """Candidates, plan, random comparison and the kappa-vs-poses curve.

    Parameters
    ----------
    setup : PlanSetup
    n_poses : int
    mode, pairs : str
    settings : PlanSettings
    seed : int
        Of the one generator that draws the candidates, then the random sets.
    occluded : callable, optional
        ``occluded(q_rad (k, 7)) -> bool (k,)`` (`rmc.plan.candidates.sample_candidates`).
    occlusion : str
        How ``occluded`` tests, for the report.
    """
    options = settings.options()  # reject a bad index or mode before drawing candidates
    _check_mode(mode, pairs)
    rng = np.random.default_rng(seed)
    counter = {"tested": 0, "hidden": 0}

    def counted(q):  # the share of geometrically visible views that the arm hides
        hidden = np.asarray(occluded(q), dtype=bool)
        counter["tested"] += len(q)
        counter["hidden"] += int(hidden.sum())
        return hidden

    t0 = time.perf_counter()
    q_pool = _candidates(setup, settings, rng, None if occluded is None else counted)
    t1 = time.perf_counter()
    pool = _pool(setup, q_pool, mode, pairs)
    n_min = min_poses(pool.n_params, mode, pairs)
    grid = (np.unique(np.linspace(n_min, n_poses, settings.curve_points).round().astype(int))
            if settings.curve_points > 1 and n_poses >= n_min else np.array([n_poses]))
    # the plan, and quicker ones for the curve's sizes, from one search (plans_for_curve)
    with one_blas_thread():
        plans = plans_for_curve(pool, n_poses, grid, options)
        plan = plans[n_poses]
        t2 = time.perf_counter()
        planned = jacobian_indices(setup.nominal, plan.q_rad, mode, pairs, pool.keep,
                                   pool.scale)
        # random visible sets of the same size, in random order, from the same pool
        seqs = random_sequences(len(pool), n_poses, settings.random_draws, rng)
        rand = [sequence_indices(pool, s) for s in seqs]
        stats = {k: _summary(np.array([r[k] for r in rand])) for k in REPORT_KEYS}
        # the paper's Fig. 5: kappa of the first N of the random sequences vs a plan for N
        curve = kappa_curve(pool, seqs, {int(n): plans[int(n)] for n in grid}, n_min, n_poses)
    t3 = time.perf_counter()
    return PlanRun(pool, plan, planned, {k: v[1] for k, v in stats.items()},
                   {k: [v[0], v[2]] for k, v in stats.items()}, curve, settings.random_draws,
                   occlusion, counter["tested"], counter["hidden"],
                   {"candidates": t1 - t0, "planning": t2 - t1, "curve": t3 - t2})


def _floats(d: dict) -> dict:
    return {k: float(v) if not isinstance(v, list) else [float(x) for x in v]
            for k, v in d.items()}


def plan_report(setup: PlanSetup, run: PlanRun, seed: int) -> dict:
    """The contents of ``plan.yaml``: settings, the indices of the plan and of the random sets,
    the kappa-vs-poses curve, the candidate pool's occlusion counts and the stage times."""
    pool, plan = run.pool, run.plan
    names = np.array(PARAMETER_NAMES)
    return {
        "nominal_dh": setup.nominal.to_list(),
        "joint_limits": setup.robot.joint_limits_rad.tolist(),
        "mode": pool.mode,
        "pairs": pool.pairs,
        "reference_pose": 0 if pool.mode == "relative" and pool.pairs == "star" else None,
        "index": plan.index,
        "n_poses": int(len(plan.sequence)),
        "n_candidates": len(pool),
        "seed": int(seed),
        "selection": plan.selection,
        "ordering": plan.ordering,
        "scaling": ("identifiable columns divided by their RMS norm over the candidate pool, "
                    "per pose (absolute) or per random pair of poses (relative); fixed before "
                    "the selection"),
        "identifiable": [str(n) for n in names[pool.keep]],
        "not_identifiable": [str(n) for n in names[~pool.keep]],
        "column_scale": {str(n): float(s) for n, s in zip(names[pool.keep], pool.scale)},
        "planned": _floats(run.planned),
        "random": {"draws": run.random_draws,
                   "median": _floats(run.random_median),
                   "quartiles": {k: [float(x) for x in v]
                                 for k, v in run.random_quartiles.items()}},
        "kappa_ratio_planned_to_random_median": float(run.planned["kappa"]
                                                      / run.random_median["kappa"]),
        "moves": int(plan.moves),
        "candidate_pool": {"file": "candidates.csv", "occlusion": run.occlusion,
                           "views_ray_tested": run.occlusion_tested,
                           "views_rejected": run.occlusion_hidden},
        "kappa_vs_poses": run.curve,
        "seconds": {k: round(float(v), 3) for k, v in run.seconds.items()},
    }


__all__ = ["PlanRun", "PlanSettings", "PlanSetup", "plan_report", "planned_poses", "run_plan"]
