"""Time per stage of the main job, per pose, and the share of identification and reporting.

    .venv/bin/python benchmarks/pipeline.py [experiment=smoke] [poses.count=N] ...

Overrides are those of rmc-calibrate. Prints first the whole command as `make run` runs it
(``rmc-calibrate`` in a subprocess, empty cache): its wall time, and the CPU time (user + sys)
of it and of every process it started (fork server and workers included: this process
adopts and reaps them, Linux), with the load average (the wall time is an upper bound on a
busy machine). Then one line for an end-to-end `run_experiment`
without cache, with its own stage timings (the views rendered, written and detected in worker
processes, then the phase, order and PnP over all of them) and ``share_identify_report``
(identification, calibration.yaml and the report over the total); then the overhead of a
job beyond its stages, from a sweep of two jobs run by ``rmc-calibrate -m`` one after the
other (Hydra's basic launcher, no cache): ``first_job_s`` for the first (interpreter, imports, Hydra
composition, lock, fingerprint, configs, gates and outcome) and ``sweep_job_s`` for the second
(the time a further sweep job costs beyond its stages: the end of one job to the end of the
next, less its stage total); then one JSON line per stage (``stage``, ``total_s``,
``ms_per_pose``), timed stage by stage in this process with the run's render settings (what a
render worker does per view: render, image noise, PNG, detection; then PnP; on one core, one
view at a time).
"""

from __future__ import annotations

import ctypes
import json
import os
import resource
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np
from hydra import compose, initialize_config_dir

from rmc.apps.calibrate import settings_from_config
from rmc.dh import forward_kinematics
from rmc.identify import identify
from rmc.measure import detect_corners, estimate_pose
from rmc.metrics import validate
from rmc.report import ReportInputs, write_report
from sim.experiment import run_experiment
from sim.noise import actual_joints, corrupt_image, light_scales
from sim.poses import sample_visible_configurations
from sim.render import BoardRenderer
from sim.scene import build_scene
from sim.truth import true_robot
from sim.writer import encode_png

CONFIGS = Path(__file__).resolve().parents[1] / "configs"


def line(stage: str, seconds: float, n: int) -> None:
    print(json.dumps({"stage": stage, "total_s": round(seconds, 3),
                      "ms_per_pose": round(1e3 * seconds / n, 2), "poses": n}), flush=True)


def main(overrides: list[str]) -> None:
    with initialize_config_dir(str(CONFIGS), version_base="1.3"):
        cfg = compose("rmc_calibrate", overrides=["progress=false", *overrides])
    s = settings_from_config(cfg)
    n = s.n_calibration + s.n_validation
    whole_command(overrides)  # first: no pool of this process is alive yet
    # End to end first, as rmc-calibrate runs it (matplotlib not yet imported).
    with tempfile.TemporaryDirectory() as tmp:
        res = run_experiment(s, tmp, cache=None)
    tm = res.metrics["timings_s"]
    share = (tm["identify + validate"] + tm["write calibration.yaml"]
             + tm["report (markdown, html, figures)"]) / tm["total"]
    print(json.dumps({"stage": "end to end (run_experiment, views on all cores)",
                      "total_s": round(tm["total"], 2), "poses": n,
                      "stages_s": {k: round(x, 3) for k, x in tm.items()},
                      "share_identify_report": round(share, 4)}), flush=True)
    overhead(overrides, s.seed)

    rng = np.random.default_rng(s.seed)

    t = time.perf_counter()
    truth = true_robot(s.robot, s.placement, s.errors, rng)
    scene = build_scene(truth.true, s.robot, s.camera, s.board, s.plate, s.render)
    line("build scene", time.perf_counter() - t, n)
    t = time.perf_counter()
    q = sample_visible_configurations(scene, s.robot.joint_limits_rad, s.robot.link_radius_m, n,
                                      rng, s.view_limits)
    line("sample visible poses", time.perf_counter() - t, n)
    q_act = actual_joints(q, s.noise, rng)
    t = time.perf_counter()
    with BoardRenderer(scene) as r:
        images = [r.render(qi, li) for qi, li in zip(q_act, light_scales(n, s.noise, rng))]
    line(f"render {s.camera.width}x{s.camera.height} (msaa {s.render.msaa_samples})",
         time.perf_counter() - t, n)
    t = time.perf_counter()
    images = [corrupt_image(img, s.noise, rng) for img in images]
    line("image noise", time.perf_counter() - t, n)
    t = time.perf_counter()
    for img in images:
        encode_png(img)
    line("encode PNG", time.perf_counter() - t, n)

    T_pred = forward_kinematics(truth.nominal, q)
    t = time.perf_counter()
    dets = [detect_corners(img, s.board, camera=s.camera, T_cam_board_pred=T_pred[k])
            for k, img in enumerate(images)]
    line("detect corners (1 core)", time.perf_counter() - t, n)
    t = time.perf_counter()
    T_meas = np.array([estimate_pose(d.corners_px, s.board, s.camera)[0] for d in dets])
    line("PnP (IPPE + LM)", time.perf_counter() - t, n)

    cal = slice(0, s.n_calibration)
    val = slice(s.n_calibration, n)
    t = time.perf_counter()
    ident = identify(truth.nominal, q[cal], T_meas[cal], s.identify, s.robot.joint_limits_rad)
    v = validate(truth.nominal, ident.calibrated, q[cal], T_meas[cal], q[val], T_meas[val])
    line("identify + validate", time.perf_counter() - t, n)
    with tempfile.TemporaryDirectory() as tmp:
        t = time.perf_counter()
        write_report(tmp, ReportInputs(ident, v, q[cal], T_meas[cal],
                                       injected=truth.injected_errors))
        line("report", time.perf_counter() - t, n)


def whole_command(overrides: list[str]) -> None:
    """Print the wall and CPU time of ``rmc-calibrate`` with an empty cache (module
    docstring)."""
    exe = Path(sys.executable).with_name("rmc-calibrate")
    PR_SET_CHILD_SUBREAPER = 36  # orphaned grandchildren (the fork server) become ours
    adopted = ctypes.CDLL(None).prctl(PR_SET_CHILD_SUBREAPER, 1, 0, 0, 0) == 0
    before = resource.getrusage(resource.RUSAGE_CHILDREN)
    with tempfile.TemporaryDirectory() as tmp:
        t0 = time.time()
        subprocess.run([str(exe), f"hydra.run.dir={tmp}/run", "progress=false", *overrides],
                       check=True, capture_output=True,
                       env={**os.environ, "RMC_CACHE_DIR": f"{tmp}/cache"})
        wall = time.time() - t0
        deadline = time.time() + 10
        while adopted and time.time() < deadline:
            try:
                if os.waitpid(-1, os.WNOHANG) == (0, 0):
                    time.sleep(0.01)
            except ChildProcessError:
                break
    after = resource.getrusage(resource.RUSAGE_CHILDREN)
    user, sys_ = after.ru_utime - before.ru_utime, after.ru_stime - before.ru_stime
    print(json.dumps({"stage": "rmc-calibrate, whole command (empty cache)",
                      "wall_s": round(wall, 2), "cpu_user_s": round(user, 2),
                      "cpu_sys_s": round(sys_, 2), "cpu_of_all_processes": adopted,
                      "load_1min": round(os.getloadavg()[0], 2),
                      "cores": os.cpu_count()}), flush=True)


def overhead(overrides: list[str], seed: int) -> None:
    """Print a job's overhead beyond its stages (see the module docstring)."""
    exe = Path(sys.executable).with_name("rmc-calibrate")
    with tempfile.TemporaryDirectory() as tmp:
        t0 = time.time()
        subprocess.run([str(exe), "-m", "hydra/launcher=basic", f"hydra.sweep.dir={tmp}",
                        "progress=false", "cache.enabled=false", *overrides,
                        f"seed={seed},{seed + 1}"], check=True, capture_output=True)
        wall = time.time() - t0
        end = [(Path(tmp) / str(j) / "metrics.json").stat().st_mtime for j in (0, 1)]
        total = [json.loads((Path(tmp) / str(j) / "metrics.json").read_text())["timings_s"]
                 ["total"] for j in (0, 1)]
    print(json.dumps({"stage": "overhead beyond the stages (sweep of 2 jobs, basic launcher)",
                      "first_job_s": round(end[0] - t0 - total[0], 3),
                      "sweep_job_s": round(end[1] - end[0] - total[1], 3),
                      "stages_s": [round(x, 3) for x in total],
                      "wall_s": round(wall, 3)}), flush=True)


if __name__ == "__main__":
    main(sys.argv[1:])
