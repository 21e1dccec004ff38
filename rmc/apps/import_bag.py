"""A dataset folder from a ROS bag: one pose per still period (mean joint angles, the image
nearest the middle), the camera from camera_info, the nominal model from the placement.

    rmc-import bag=PATH out=DIR camera.position=[x,y,z] camera.look_at=[x,y,z]
               [topics.joints=/joint_states] [topics.image=...] [topics.camera_info=...]
"""

from __future__ import annotations

from omegaconf import DictConfig, OmegaConf

from .. import settings
from ..bag import import_bag
from ..exceptions import ConfigError
from ._common import hydra_app, original_path, output_folder_problem, user_errors


@hydra_app("rmc-import", "rmc_import")
def main(cfg: DictConfig) -> None:
    with user_errors("rmc-import"):
        c = OmegaConf.to_container(cfg, resolve=True)
        top = settings.Section(c)
        robot = settings.robot_spec(c["robot"])
        rig = settings.rig_nominal(c, robot)  # the same model as rmc-nominal's
        out = original_path(top.str("out"))
        problem = output_folder_problem(out)
        if problem:
            raise ConfigError(f"out={out}: {problem}")
        offset, max_offset = settings.time_offset(c)
        res = import_bag(original_path(top.str("bag")), out,
                         joint_names=settings.joint_names(c),
                         nominal_dh=rig.nominal,
                         joint_limits_rad=robot.joint_limits_rad,
                         board=settings.board_spec(c["board"]),
                         topics=settings.bag_topics(c["topics"]),
                         still=settings.still_options(c),
                         image_rectified=settings.image_rectified(c),
                         image_bits=settings.image_bits(c),
                         time_offset_s=offset, max_time_offset_s=max_offset,
                         extra={"robot": robot.name, **rig.info,
                                **({} if rig.setup == "eye_to_hand" else
                                   {"setup": rig.setup})})
        for warning in res.warnings:
            print(f"warning: {warning}")
        for period, reason in res.skipped:
            print(f"skipped still period {period.start_s:.3f}..{period.end_s:.3f} s: {reason}")
        print(f"{len(res.poses)} still periods ({res.method}) -> {len(res.poses)} poses, "
              f"camera {res.camera.width}x{res.camera.height}, {res.camera_how}")
        est = res.time_offset
        print(f"image clock: t_joints = t_image {res.time_offset_s:+.3f} s"
              + (f"; the images show {est.offset_s:+.3f} s (correlation {est.correlation:.2f} "
                 f"of when they change with when the joints move)" if est.trusted else
                 "; the images do not tell when the arm moved, so it is not checked"))
        print(f"wrote {res.root}")


if __name__ == "__main__":
    main()
