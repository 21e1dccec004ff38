"""``rmc-simulate``: a simulated dataset in the run folder.

    rmc-simulate [experiment=NAME] [poses.count=N] [seed=S]
                 [errors=random|table|nongeometric] [noise=default|none] [setup=eye_in_hand]
"""

from __future__ import annotations

from omegaconf import DictConfig, OmegaConf

from ..settings import Section
from ._common import hydra_app, pose_count, poses_file, run_dir, user_errors, view_limits


@hydra_app("rmc-simulate", "rmc_simulate")
def main(cfg: DictConfig) -> None:
    with user_errors("rmc-simulate"):
        from sim import config as sc
        from sim.simulate import simulate_dataset
        from sim.stream import render_dataset

        c = OmegaConf.to_container(cfg, resolve=True)
        _, robot, placement = sc.rig(c)  # the fixed camera, or an eye-in-hand board
        q_given = poses_file(c["poses"], c["robot"])
        sim = simulate_dataset(robot, placement, sc.camera_intrinsics(c["camera"]),
                               sc.board_spec(c["board"]), sc.plate_spec(c["board"]),
                               sc.noise_spec(c["noise"]), sc.error_model(c["errors"]),
                               Section(c).int("seed"),
                               pose_count(c["poses"], q_given, "simulated"),
                               view_limits=view_limits(c["poses"]),
                               render=False, q_commanded_rad=q_given,
                               occlusion=sc.occlusion_spec(c["poses"]),
                               render_spec=sc.render_spec(c["camera"]))
        out = run_dir() / "dataset"  # the views rendered and written in worker processes
        render_dataset(out, sim, robot=robot, placement=placement,
                       progress=bool(c["progress"]))
        print(f"wrote {sim.n_poses} views to {out}")


if __name__ == "__main__":
    main()
