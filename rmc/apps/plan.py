"""Draws a pool of configurations the camera sees (and, with MuJoCo, that the arm does not hide),
plans the pose sequence that maximises the chosen observability index (`rmc.plan.run_plan`) and
writes into the Hydra run folder: ``poses.csv`` (the plan, dataset format), ``candidates.csv``
(the pool), ``plan.yaml`` (settings, the indices of the plan and of random sets of the same
size, the kappa-vs-poses curve) and ``kappa_vs_poses.png``.

    rmc-plan poses.count=N plan.candidates=M plan.index=O1|O2|O3|O4|O5
             [mode=relative|absolute] [pairs=consecutive|star]
"""

from __future__ import annotations

from dataclasses import dataclass, replace

import numpy as np
from omegaconf import DictConfig, OmegaConf

from ..dataset import Poses, write_poses, write_yaml
from ..exceptions import ConfigError
from ..kappa_plot import PlotProcess
from ..plan import (
    Occlusion,
    PlanSettings,
    PlanSetup,
    plan_report,
    run_plan,
)
from ..processes import in_worker
from ..robot import nominal_table, nominal_table_eye_in_hand
from ..settings import (
    Section,
    board_placement,
    board_spec,
    camera_intrinsics,
    camera_mount_row,
    camera_pose,
    plan_settings,
    robot_spec,
    setup_name,
)
from ._common import hydra_app, run_dir, user_errors

OCCLUSION_CHOICES = ("auto", "true", "false")


@dataclass(frozen=True)
class PlanInputs:
    """What the configs give a planner: the setup, the settings and the occlusion test.

    Attributes
    ----------
    setup : PlanSetup
    settings : PlanSettings
    occluded : callable or None
        ``occluded(q_rad (k, 7)) -> bool (k,)`` of the nominal MuJoCo scene, or None.
    occlusion : str
        What ``occluded`` tests, for the report.
    """

    setup: PlanSetup
    settings: PlanSettings
    occluded: Occlusion | None
    occlusion: str


def occlusion_check(setup: PlanSetup, board: dict, floor_clearance_m: float, choice: str
                    ) -> tuple[Occlusion | None, str]:
    """``sim.poses.scene_occlusion`` of the nominal scene (of ``setup.rig``), when wanted and
    importable.

    Parameters
    ----------
    setup : PlanSetup
    board : dict
        configs/board (the plate's ``margin_m`` and ``thickness_m``).
    floor_clearance_m : float
    choice : {'auto', 'true', 'false'}
        ``plan.occlusion``.

    Returns
    -------
    occluded : callable or None
    description : str
    """
    if choice == "false":
        return None, "none"
    try:
        from sim.poses import scene_occlusion
        from sim.scene import PlateSpec, build_scene_for
    except ImportError as exc:
        if choice == "true":
            raise ConfigError(f"plan.occlusion=true needs sim/ and MuJoCo: {exc}") from None
        return None, f"none (sim/ not importable: {exc})"
    b = Section(board, "board")
    plate = PlateSpec(b.float("margin_m", 0.0, min=0.0),
                      b.float("thickness_m", 0.006, positive=True))
    scene = build_scene_for(setup.rig, setup.nominal, setup.robot, setup.camera, setup.board,
                            plate)
    return (scene_occlusion(scene, setup.robot.link_radius_m, floor_clearance_m),
            "MuJoCo rays from the camera to every square corner (sim.poses.occluded), "
            f"floor clearance {floor_clearance_m} m")


def plan_setup(c: dict) -> PlanSetup:
    """The robot, nominal model, camera and board of a resolved config, for its ``setup``.

    For eye-in-hand (`rmc.setup`) the board stands still: the nominal table is written in the
    board frame from ``board.placement`` and the robot carries ``camera.mount`` as its row
    ``n``.
    """
    rig = setup_name(c)
    camera, board = camera_intrinsics(c["camera"]), board_spec(c["board"])
    if rig == "eye_in_hand":
        mount = camera_mount_row(c["camera"])
        robot = replace(robot_spec(c["robot"]), mount_row=mount)
        T_board_base = board_placement(Section(c["board"], "board").mapping.get("placement")
                                       ).T_board_base()
        return PlanSetup(robot, nominal_table_eye_in_hand(robot, T_board_base, mount), camera,
                         board, rig)
    robot = robot_spec(c["robot"])
    return PlanSetup(robot, nominal_table(robot, camera_pose(c["camera"])), camera, board, rig)


def plan_inputs(cfg: DictConfig) -> PlanInputs:
    """The robot, camera, board and plan groups of a composed config, in typed values."""
    c = OmegaConf.to_container(cfg, resolve=True)
    setup = plan_setup(c)
    settings = plan_settings(c["plan"])
    choice = str(c["plan"].get("occlusion")).lower()  # YAML turns true/false into booleans
    if choice not in OCCLUSION_CHOICES:
        raise ConfigError(f"plan.occlusion must be one of {', '.join(OCCLUSION_CHOICES)}, "
                          f"got {c['plan'].get('occlusion')!r}")
    occluded, occlusion = occlusion_check(setup, c["board"], settings.limits.floor_clearance_m,
                                          choice)
    return PlanInputs(setup, settings, occluded, occlusion)


@hydra_app("rmc-plan", "rmc_plan")
def main(cfg: DictConfig) -> None:
    # the figure's process imports matplotlib while the plan is made (rmc.kappa_plot)
    with user_errors("rmc-plan"), PlotProcess(enabled=not in_worker()) as figure:
        p = plan_inputs(cfg)
        top = Section(OmegaConf.to_container(cfg, resolve=True))
        n_poses, seed = top.section("poses").int("count"), top.int("seed")
        run = run_plan(p.setup, n_poses, top.str("mode"), top.str("pairs"), p.settings, seed,
                       p.occluded, p.occlusion)
        out = run_dir()
        out.mkdir(parents=True, exist_ok=True)
        figure.submit(out / "kappa_vs_poses.png", run.curve, index=run.plan.index,
                      mode=run.pool.mode, pairs=run.pool.pairs, n_candidates=len(run.pool),
                      random_draws=run.random_draws)
        write_poses(out / "poses.csv", Poses(np.arange(n_poses), run.plan.q_rad))
        write_poses(out / "candidates.csv", Poses(np.arange(len(run.pool)), run.pool.q_rad))
        write_yaml(out / "plan.yaml", plan_report(p.setup, run, seed))
        figure.wait()
        r, m, index = run.planned, run.random_median, p.settings.index
        print(f"planned {n_poses} poses from {len(run.pool)} visible candidates "
              f"({run.pool.mode}, {run.pool.pairs}, max {index}) in "
              f"{run.seconds['planning']:.2f} s: kappa {r['kappa']:.2f} vs {m['kappa']:.2f} "
              f"(median of {p.settings.random_draws} random sets); "
              f"{index} {r[index]:.4g} vs {m[index]:.4g}")
        print(f"occlusion: {p.occlusion}")
        print(f"wrote {out}")


if __name__ == "__main__":
    main()
