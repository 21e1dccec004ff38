"""Pose-planning speed and quality: one JSON line per case, the core alone (no Hydra start-up).

    .venv/bin/python benchmarks/plan.py [--poses 40] [--candidates 2000] [--repeats 3]
                                        [--no-command]

Each case draws the visible candidate pool of the WAM seen from configs/camera/default.yaml
(no occlusion test: that is MuJoCo's, in sim/), precomputes its blocks and plans the poses that
maximise the index, as `rmc-plan` does. It reports the time of each stage (median of the
repeats), kappa of the plan and the median kappa of 50 random pose sets of the same size.
A last line times the whole command, ``rmc-plan poses.count=P plan.candidates=C`` (MuJoCo
occlusion, the random comparison and the kappa-vs-poses figure included): its wall time, the
stages that plan.yaml records (candidates, planning: the plan and the figure's plans, curve:
the random comparison and the curve) and the rest (start-up, Hydra, the MuJoCo scene, the files
and the figure, which a process of its own draws), its CPU time (user + system, that process
included) and the load average of the machine. The budget: the whole command for 40 poses of
2000 candidates within 3 s.
"""

from __future__ import annotations

import argparse
import json
import os
import resource
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np
import yaml

from rmc.camera import BoardSpec, CameraIntrinsics
from rmc.geometry import invert, look_at
from rmc.plan import PlanOptions, candidate_pool, plan_poses, random_indices, sample_candidates
from rmc.plan import sequence_indices as indices_of
from rmc.robot import nominal_table, robot_from_config

CONFIGS = Path(__file__).resolve().parents[1] / "configs"


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--poses", type=int, default=40)
    ap.add_argument("--candidates", type=int, default=2000)
    ap.add_argument("--repeats", type=int, default=3)
    ap.add_argument("--index", nargs="*", default=["O4", "O1"])
    ap.add_argument("--no-command", action="store_true", help="skip the whole-command timing")
    args = ap.parse_args()
    load = lambda f: yaml.safe_load((CONFIGS / f).read_text())  # noqa: E731
    r, c, b = load("robot/wam.yaml"), load("camera/default.yaml"), load("board/default.yaml")
    robot = robot_from_config(r["name"], r["joint_rows_deg_m"], r["mount_row_deg_m"],
                              r["joint_limits_rad"], r["link_radius_m"])
    nominal = nominal_table(robot, invert(look_at(c["position_base_m"], c["target_base_m"],
                                                  c["up_base"])))
    camera = CameraIntrinsics.from_fovy(c["width"], c["height"], c["fovy_deg"])
    board = BoardSpec(b["cols"], b["rows"], b["square_m"])
    limits = robot.joint_limits_rad
    for mode, pairs in (("relative", "consecutive"), ("relative", "star"),
                        ("absolute", "consecutive")):
        for index in args.index:
            t_sample, t_pool, t_plan = [], [], []
            for rep in range(args.repeats):
                rng = np.random.default_rng(rep)
                t0 = time.perf_counter()
                q = sample_candidates(nominal, limits, camera, board, args.candidates, rng)
                t1 = time.perf_counter()
                pool = candidate_pool(nominal, q, mode, pairs, joint_limits_rad=limits)
                t2 = time.perf_counter()
                plan = plan_poses(pool, args.poses, PlanOptions(index=index))
                t3 = time.perf_counter()
                t_sample.append(t1 - t0)
                t_pool.append(t2 - t1)
                t_plan.append(t3 - t2)
            planned = indices_of(pool, plan.sequence)
            rand = random_indices(pool, args.poses, 50, np.random.default_rng(99))
            total = np.array(t_sample) + np.array(t_pool) + np.array(t_plan)
            print(json.dumps({
                "mode": mode, "pairs": pairs, "index": index, "poses": args.poses,
                "candidates": args.candidates,
                "sample_s": round(float(np.median(t_sample)), 3),
                "pool_s": round(float(np.median(t_pool)), 3),
                "plan_s": round(float(np.median(t_plan)), 3),
                "total_s": round(float(np.median(total)), 3),
                "total_max_s": round(float(np.max(total)), 3),
                "moves": plan.moves,
                "kappa_planned": round(planned["kappa"], 3),
                "kappa_random_median": round(float(np.median(rand["kappa"])), 3),
                f"{index}_planned": round(planned[index], 4),
                f"{index}_random_median": round(float(np.median(rand[index])), 4),
            }), flush=True)
    if not args.no_command:
        print(json.dumps(whole_command(args.poses, args.candidates)), flush=True)


def whole_command(poses: int, candidates: int) -> dict:
    """Wall time of ``rmc-plan`` as a user runs it, and its stages from plan.yaml."""
    with tempfile.TemporaryDirectory() as tmp:
        load = os.getloadavg()[0]
        t0, r0 = time.perf_counter(), resource.getrusage(resource.RUSAGE_CHILDREN)
        subprocess.run([str(Path(sys.executable).parent / "rmc-plan"), f"poses.count={poses}",
                        f"plan.candidates={candidates}", f"hydra.run.dir={tmp}"], check=True,
                       capture_output=True, env={**os.environ, "MUJOCO_GL": "egl"})
        wall = time.perf_counter() - t0
        r1 = resource.getrusage(resource.RUSAGE_CHILDREN)   # the figure's process too
        cpu = (r1.ru_utime - r0.ru_utime) + (r1.ru_stime - r0.ru_stime)
        rep = yaml.safe_load((Path(tmp) / "plan.yaml").read_text())
    stages = rep["seconds"]
    return {"case": "rmc-plan command", "poses": poses, "candidates": candidates,
            "wall_s": round(wall, 3), "cpu_s": round(cpu, 3),
            **{f"{k}_s": v for k, v in stages.items()},
            "rest_s": round(wall - sum(stages.values()), 3),
            "within_budget_3s": bool(wall <= 3.0), "load_average_1min": round(load, 2),
            "kappa_planned": round(rep["planned"]["kappa"], 3),
            "kappa_vs_poses_planned": [round(k, 3) for k in rep["kappa_vs_poses"]["planned"]]}


if __name__ == "__main__":
    main()
