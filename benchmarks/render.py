"""Render speed of the simulator: prints one JSON line.

    python benchmarks/render.py [--views 20] [--rgb] [--board default|charuco] [--k1 -0.2]
                                [--supersample 2] [--msaa | --no-msaa]

Times `sim.render.BoardRenderer.render` (kinematics, scene update, off-screen render, read-back,
grey conversion; with ``--k1`` the supersampled ideal render and the lens resampling) at the
default camera's resolution and MSAA setting (configs/camera/default.yaml: 1280x960, no MSAA,
so the fixed camera's views are drawn over its once-rendered sky), and the visible-pose
sampler, on the nominal WAM.
"""

from __future__ import annotations

import argparse
import json
import os
import time

os.environ.setdefault("MUJOCO_GL", "egl")

import numpy as np  # noqa: E402

from rmc.geometry import invert  # noqa: E402
from rmc.robot import nominal_table  # noqa: E402
from sim import config  # noqa: E402
from sim.poses import sample_visible_configurations  # noqa: E402
from sim.render import BoardRenderer  # noqa: E402
from sim.scene import build_scene  # noqa: E402


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--views", type=int, default=20)
    parser.add_argument("--rgb", action="store_true", help="RGB instead of grey images")
    parser.add_argument("--board", default="default", help="configs/board file")
    parser.add_argument("--k1", type=float, default=0.0, help="radial distortion k1")
    parser.add_argument("--supersample", type=int, default=2)
    msaa = parser.add_mutually_exclusive_group()
    msaa.add_argument("--msaa", dest="msaa", action="store_true", default=None)
    msaa.add_argument("--no-msaa", dest="msaa", action="store_false")
    args = parser.parse_args()

    robot = config.robot_spec(config.load_group("robot", "wam"))
    cam_cfg = config.load_group("camera", "default")
    cam_cfg = dict(cam_cfg, dist=[args.k1, 0, 0, 0, 0], supersample=args.supersample,
                   msaa=cam_cfg["msaa"] if args.msaa is None else args.msaa)
    board_cfg = config.load_group("board", args.board)
    camera = config.camera_intrinsics(cam_cfg)
    dh = nominal_table(robot, invert(config.camera_placement(cam_cfg).T_base_cam()))
    t0 = time.perf_counter()
    scene = build_scene(dh, robot, camera, config.board_spec(board_cfg),
                        config.plate_spec(board_cfg), config.render_spec(cam_cfg))
    t_scene = time.perf_counter() - t0

    t0 = time.perf_counter()
    q = sample_visible_configurations(scene, robot.joint_limits_rad, robot.link_radius_m,
                                      args.views, np.random.default_rng(0))
    t_sample = time.perf_counter() - t0
    t0 = time.perf_counter()
    with BoardRenderer(scene, grayscale=not args.rgb) as renderer:
        renderer.render(q[0])  # warm-up: texture upload, shader compilation
        t_setup = t_scene + time.perf_counter() - t0
        t0 = time.perf_counter()
        for qi in q:
            renderer.render(qi)
        t_render = time.perf_counter() - t0
    print(json.dumps({
        "benchmark": "render", "width": camera.width, "height": camera.height,
        "grayscale": not args.rgb, "views": args.views, "board": args.board, "k1": args.k1,
        "supersample": args.supersample, "msaa": bool(cam_cfg["msaa"]),
        "render_width": scene.render_camera.width, "render_height": scene.render_camera.height,
        "setup_s": round(t_setup, 2),
        "images_per_s": round(args.views / t_render, 2),
        "ms_per_image": round(1000 * t_render / args.views, 1),
        "visible_poses_per_s": round(args.views / t_sample, 1),
        "mujoco_gl": os.environ["MUJOCO_GL"],
    }))


if __name__ == "__main__":
    main()
