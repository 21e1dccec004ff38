"""``rmc-plan poses.count=N plan.candidates=M plan.index=O1|O2|O3|O4|O5``.

Draws a pool of configurations the camera sees (and, with MuJoCo, that the arm does not hide),
plans the pose sequence that maximises the chosen observability index (`rmc.plan`) and writes
into the Hydra run folder: ``poses.csv`` (the plan, dataset format), ``candidates.csv`` (the
pool), ``plan.yaml`` (settings, the indices of the plan and of random sets of the same size,
the kappa-vs-poses curve) and ``kappa_vs_poses.png``.
"""

from __future__ import annotations

import time
from collections.abc import Callable
from dataclasses import dataclass, replace
from pathlib import Path

import numpy as np
from omegaconf import DictConfig, OmegaConf

from ..camera import BoardSpec, CameraIntrinsics
from ..dataset import Poses, write_poses, write_yaml
from ..dh import PARAMETER_NAMES, DHTable
from ..exceptions import ConfigError
from ..identify import min_poses
from ..plan import (
    REPORT_KEYS,
    CandidatePool,
    Plan,
    PlanOptions,
    candidate_pool,
    jacobian_indices,
    plan_poses,
    random_sequences,
    sample_candidates,
    sequence_indices,
)
from ..residuals import MODES, PAIRINGS
from ..robot import RobotSpec, nominal_table, nominal_table_eye_in_hand
from ..settings import (
    Section,
    board_placement,
    board_spec,
    camera_intrinsics,
    camera_mount_row,
    camera_pose,
    robot_spec,
    setup_name,
)
from ._common import hydra_app, run_dir, user_errors

OCCLUSION_CHOICES = ("auto", "true", "false")


@dataclass(frozen=True)
class Setup:
    """The robot, camera and board of the configs, in plain values.

    ``rig`` is the config's ``setup`` (`rmc.setup`): for eye-in-hand ``T_cam_base`` is the
    base in the board frame, ``nominal`` is written in the board frame and ``robot`` carries
    the camera mount as its row ``n``.
    """

    robot: RobotSpec
    T_cam_base: np.ndarray
    nominal: DHTable
    camera: CameraIntrinsics
    board: BoardSpec
    plate_margin_m: float
    plate_thickness_m: float
    rig: str = "eye_to_hand"


@dataclass(frozen=True)
class PlanSettings:
    """configs/plan/*.yaml, in SI units."""

    candidates: int = 1000
    index: str = "O4"
    margin_rad: float = 0.1
    margin_px: float = 20.0
    max_angle_rad: float = float(np.deg2rad(60.0))
    occlusion: str = "auto"
    floor_clearance_m: float = 0.05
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
        if not 0 < self.max_angle_rad <= np.pi / 2 or self.margin_rad < 0 or self.margin_px < 0:
            raise ConfigError("plan.max_angle_deg must lie in (0, 90], plan.margin_rad and "
                              "plan.margin_px must be >= 0")

    def options(self) -> PlanOptions:
        return PlanOptions(index=self.index, screen=self.screen, max_passes=self.max_passes,
                           rel_tol=self.rel_tol)


@dataclass(frozen=True)
class PlanRun:
    """Everything `rmc-plan` writes."""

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


def setup_from_config(cfg: DictConfig) -> Setup:
    c = OmegaConf.to_container(cfg, resolve=True)
    b = Section(c["board"], "board")
    rig = setup_name(c)
    if rig == "eye_in_hand":  # the board stands still: the tables are in its frame
        mount = camera_mount_row(c["camera"])
        robot = replace(robot_spec(c["robot"]), mount_row=mount)
        T_board_base = board_placement(b.mapping.get("placement")).T_board_base()
        nominal = nominal_table_eye_in_hand(robot, T_board_base, mount)
        return Setup(robot, T_board_base, nominal, camera_intrinsics(c["camera"]),
                     board_spec(c["board"]), b.float("margin_m", 0.0, min=0.0),
                     b.float("thickness_m", 0.006, positive=True), rig)
    robot, T_cam_base = robot_spec(c["robot"]), camera_pose(c["camera"])
    return Setup(robot, T_cam_base, nominal_table(robot, T_cam_base),
                 camera_intrinsics(c["camera"]), board_spec(c["board"]),
                 b.float("margin_m", 0.0, min=0.0), b.float("thickness_m", 0.006, positive=True))


def settings_from_config(p: DictConfig) -> PlanSettings:
    occlusion = str(p.occlusion).lower()
    if occlusion not in OCCLUSION_CHOICES:
        raise ConfigError(f"plan.occlusion must be one of {', '.join(OCCLUSION_CHOICES)}, "
                          f"got {p.occlusion!r}")
    return PlanSettings(candidates=int(p.candidates), index=str(p.index),
                        margin_rad=float(p.margin_rad), margin_px=float(p.margin_px),
                        max_angle_rad=float(np.deg2rad(p.max_angle_deg)), occlusion=occlusion,
                        floor_clearance_m=float(p.floor_clearance_m),
                        max_draws=int(p.max_draws), screen=int(p.screen),
                        max_passes=int(p.max_passes), rel_tol=float(p.rel_tol),
                        random_draws=int(p.random_draws), curve_points=int(p.curve_points))


def occlusion_check(setup: Setup, settings: PlanSettings
                    ) -> tuple[Callable[[np.ndarray], np.ndarray] | None, str]:
    """The MuJoCo ray cast of ``sim.poses`` (and its floor test), when wanted and importable.

    Returns
    -------
    occluded : callable or None
        ``occluded(q_rad (k, 7)) -> bool (k,)``.
    description : str
    """
    if settings.occlusion == "false":
        return None, "none"
    try:
        from sim import _mujoco as mj
        from sim.poses import above_floor
        from sim.poses import occluded as ray_occluded
        from sim.scene import PlateSpec, build_scene_for
    except ImportError as exc:
        if settings.occlusion == "true":
            raise ConfigError(f"plan.occlusion=true needs sim/ and MuJoCo: {exc}") from None
        return None, f"none (sim/ not importable: {exc})"
    scene = build_scene_for(setup.rig, setup.nominal, setup.robot, setup.camera, setup.board,
                            PlateSpec(setup.plate_margin_m, setup.plate_thickness_m))
    data = mj.mujoco.MjData(scene.model)

    def occluded(q_rad: np.ndarray) -> np.ndarray:
        bad = ~above_floor(scene, q_rad, setup.robot.link_radius_m, settings.floor_clearance_m)
        for k in np.flatnonzero(~bad):
            bad[k] = ray_occluded(scene, data, q_rad[k])
        return bad

    return occluded, ("MuJoCo rays from the camera to every square corner (sim.poses.occluded), "
                      f"floor clearance {settings.floor_clearance_m} m")


def _summary(values: np.ndarray) -> tuple[float, float, float]:
    finite = np.where(np.isfinite(values), values, np.inf)
    return tuple(float(x) for x in np.percentile(finite, [25, 50, 75]))


def run_plan(setup: Setup, n_poses: int, mode: str, pairs: str, settings: PlanSettings,
             seed: int, occluded: Callable[[np.ndarray], np.ndarray] | None = None,
             occlusion: str = "none") -> PlanRun:
    """The core of `rmc-plan` without Hydra."""
    options = settings.options()  # reject a bad index or mode before drawing candidates
    if mode not in MODES or pairs not in PAIRINGS:
        raise ConfigError(f"mode must be one of {', '.join(MODES)} and pairs one of "
                          f"{', '.join(PAIRINGS)}, got {mode!r} and {pairs!r}")
    rng = np.random.default_rng(seed)
    limits = setup.robot.joint_limits_rad
    counter = {"tested": 0, "hidden": 0}

    def counted(q):  # the share of geometrically visible views that the arm hides
        hidden = np.asarray(occluded(q), dtype=bool)
        counter["tested"] += len(q)
        counter["hidden"] += int(hidden.sum())
        return hidden

    t0 = time.perf_counter()
    q_pool = sample_candidates(setup.nominal, limits, setup.camera, setup.board,
                               settings.candidates, rng, margin_rad=settings.margin_rad,
                               margin_px=settings.margin_px, max_angle_rad=settings.max_angle_rad,
                               occluded=None if occluded is None else counted,
                               max_draws=settings.max_draws, setup=setup.rig)
    t1 = time.perf_counter()
    pool = candidate_pool(setup.nominal, q_pool, mode, pairs, joint_limits_rad=limits)
    plan = plan_poses(pool, n_poses, options)
    t2 = time.perf_counter()
    planned = jacobian_indices(setup.nominal, plan.q_rad, mode, pairs, pool.keep, pool.scale)

    # random visible sets of the same size, in random order, from the same pool
    seqs = random_sequences(len(pool), n_poses, settings.random_draws, rng)
    rand = [sequence_indices(pool, s) for s in seqs]
    stats = {k: _summary(np.array([r[k] for r in rand])) for k in REPORT_KEYS}

    # the paper's Fig. 5: kappa of the first N of random sequences vs a plan for N
    n_min = min_poses(pool.n_params, mode, pairs)
    sizes = np.arange(n_min, n_poses + 1)
    prefix = np.array([[sequence_indices(pool, s[:n])["kappa"] for n in sizes] for s in seqs])
    q25, q50, q75 = np.percentile(np.where(np.isfinite(prefix), prefix, np.inf), [25, 50, 75],
                                  axis=0)
    grid = (np.unique(np.linspace(n_min, n_poses, settings.curve_points).round().astype(int))
            if settings.curve_points > 1 else np.array([n_poses]))
    planned_kappa = [sequence_indices(pool, plan_poses(pool, int(n), options).sequence)["kappa"]
                     if n != n_poses else planned["kappa"] for n in grid]
    t3 = time.perf_counter()
    curve = {"n_poses": sizes.tolist(), "random_median": q50.tolist(),
             "random_p25": q25.tolist(), "random_p75": q75.tolist(),
             "planned_n_poses": grid.tolist(), "planned": [float(k) for k in planned_kappa]}
    return PlanRun(pool, plan, planned, {k: v[1] for k, v in stats.items()},
                   {k: [v[0], v[2]] for k, v in stats.items()}, curve, settings.random_draws,
                   occlusion, counter["tested"], counter["hidden"],
                   {"candidates": t1 - t0, "planning": t2 - t1, "curve": t3 - t2})


def plot_kappa_vs_poses(path: Path, run: PlanRun) -> None:
    """κ against the number of poses, random prefixes vs plans (Lu & Hayes Fig. 5)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    from matplotlib.ticker import MaxNLocator

    c = run.curve
    fig, ax = plt.subplots(figsize=(6.4, 4.2), dpi=120)
    ax.fill_between(c["n_poses"], c["random_p25"], c["random_p75"], color="tab:gray", alpha=0.3,
                    lw=0, label="random, 25-75 %")
    ax.plot(c["n_poses"], c["random_median"], color="tab:gray", lw=1.5,
            label=f"random: first N of a sequence (median of {run.random_draws})")
    ax.plot(c["planned_n_poses"], c["planned"], "o-", color="tab:blue", lw=1.5,
            label=f"planned for N ({run.plan.index})")
    ax.set_yscale("log")
    ax.xaxis.set_major_locator(MaxNLocator(integer=True))
    ax.set_xlabel("number of poses N")
    ax.set_ylabel("κ(J), identifiable columns, pool-scaled")
    ax.set_title(f"{run.pool.mode} mode"
                 + (f", {run.pool.pairs} pairs" if run.pool.mode == "relative" else "")
                 + f", {len(run.pool)} visible candidates")
    ax.grid(True, which="both", alpha=0.3)
    ax.legend()
    fig.tight_layout()
    fig.savefig(path)
    plt.close(fig)


def _floats(d: dict) -> dict:
    return {k: float(v) if not isinstance(v, list) else [float(x) for x in v]
            for k, v in d.items()}


def plan_report(setup: Setup, run: PlanRun, seed: int) -> dict:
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


@hydra_app("rmc-plan", "rmc_plan")
def main(cfg: DictConfig) -> None:
    with user_errors("rmc-plan"):
        setup = setup_from_config(cfg)
        settings = settings_from_config(cfg.plan)
        n_poses = int(cfg.poses.count)
        occluded, occlusion = occlusion_check(setup, settings)
        run = run_plan(setup, n_poses, str(cfg.mode), str(cfg.pairs), settings, int(cfg.seed),
                       occluded, occlusion)
        out = run_dir()
        out.mkdir(parents=True, exist_ok=True)
        ids = np.arange(n_poses)
        write_poses(out / "poses.csv", Poses(ids, run.plan.q_rad))
        write_poses(out / "candidates.csv", Poses(np.arange(len(run.pool)), run.pool.q_rad))
        write_yaml(out / "plan.yaml", plan_report(setup, run, int(cfg.seed)))
        plot_kappa_vs_poses(out / "kappa_vs_poses.png", run)
        p, r = run.planned, run.random_median
        print(f"planned {n_poses} poses from {len(run.pool)} visible candidates "
              f"({run.pool.mode}, {run.pool.pairs}, max {settings.index}) in "
              f"{run.seconds['planning']:.2f} s: kappa {p['kappa']:.2f} vs {r['kappa']:.2f} "
              f"(median of {settings.random_draws} random sets); "
              f"{settings.index} {p[settings.index]:.4g} vs {r[settings.index]:.4g}")
        print(f"occlusion: {occlusion}")
        print(f"wrote {out}")


if __name__ == "__main__":
    main()


def planned_poses(cfg: DictConfig, n_poses: int, mode: str, pairs: str, seed: int
                  ) -> np.ndarray:
    """Plan ``n_poses`` poses with the config's plan group (for ``rmc-calibrate
    poses=planned``): candidates, selection and ordering, without the comparisons and the
    plot of `run_plan`.

    Returns
    -------
    q_rad : array, shape (n_poses, 7)
        In the planned order.
    """
    setup = setup_from_config(cfg)
    settings = settings_from_config(cfg.plan)
    occluded, _ = occlusion_check(setup, settings)
    rng = np.random.default_rng(seed)
    q_pool = sample_candidates(setup.nominal, setup.robot.joint_limits_rad, setup.camera,
                               setup.board, settings.candidates, rng,
                               margin_rad=settings.margin_rad, margin_px=settings.margin_px,
                               max_angle_rad=settings.max_angle_rad, occluded=occluded,
                               max_draws=settings.max_draws, setup=setup.rig)
    pool = candidate_pool(setup.nominal, q_pool, mode, pairs,
                          joint_limits_rad=setup.robot.joint_limits_rad)
    return plan_poses(pool, n_poses, settings.options()).q_rad
