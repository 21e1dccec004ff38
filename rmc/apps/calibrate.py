"""``rmc-calibrate``: the main job (simulate -> measure -> identify -> validate -> report).

    rmc-calibrate [experiment=paper|smoke] [poses.count=N] [seed=S] [mode=relative|absolute]
                  [pairs=consecutive|star] [noise.pixel_sigma=...] [noise.joint_sigma_rad=...]
                  [poses.file=poses.csv] [setup=eye_to_hand|eye_in_hand]
"""

from __future__ import annotations

import numpy as np
from omegaconf import DictConfig, OmegaConf

from ..dataset import intrinsics_line
from ..exceptions import ConfigError
from ..measure import INTRINSICS
from ..settings import Section, identify_options, pose_sigma_limit_m
from ._common import (
    hydra_app,
    original_path,
    output_folder_problem,
    pose_count,
    poses_file,
    resume_check,
    run_dir,
    user_errors,
    view_limits,
)
from .outcome import finish, gate_settings, sweep_job


def settings_from_config(cfg: DictConfig):
    """Unpack the composed config into typed `ExperimentSettings`."""
    from sim import config as sc
    from sim.experiment import ExperimentSettings

    c = OmegaConf.to_container(cfg, resolve=True)
    setup, robot, placement = sc.rig(c)  # what stands still: the camera, or the board
    top, poses, measure = Section(c), Section(c["poses"], "poses"), \
        Section(c["measure"], "measure")
    options = identify_options(c)
    q_given = poses_file(c["poses"], c["robot"])
    count = poses.int("count", min=1)
    if q_given is None and poses.str("kind", "random", choices=("random", "planned")) == \
            "planned":
        from ..plan import planned_poses
        from .plan import plan_inputs

        p = plan_inputs(cfg)
        q_given = planned_poses(p.setup, count, options.mode, options.pairs, p.settings,
                                options.seed, p.occluded)
    n_cal = pose_count(c["poses"], q_given)
    workers = measure.mapping.get("workers")
    errors, noise, cam = Section(c["errors"], "errors"), Section(c["noise"], "noise"), \
        Section(c["camera"], "camera")
    source = (f"poses.file={poses.str('file')}" if poses.mapping.get("file") else
              f"{poses.str('kind', 'random')} ({n_cal} identification + "
              f"{poses.int('validation_count', min=0)} held-out random visible poses)")
    report_settings = {
        "seed": options.seed, "mode": options.mode, "pairs": options.pairs,
        "errors": ", ".join(f"{k}={v}" for k, v in errors.mapping.items()
                            if not isinstance(v, dict)) or "-",
        "noise": ", ".join(f"{k}={v}" for k, v in noise.mapping.items()),
        "camera": f"{cam.int('width')}x{cam.int('height')} px, fovy {cam.float('fovy_deg')} deg,"
                  + (f" on the flange, mount {cam.mapping.get('mount')} (deg, m)"
                     if setup == "eye_in_hand" else
                     f" at {cam.mapping.get('position_base_m')} m (base frame)"),
        "board": ", ".join(f"{k}={v}" for k, v in c["board"].items()),
        "poses": source, "intrinsics": measure.str("intrinsics", choices=INTRINSICS),
        "joint model": options.joint_model,
    }
    if setup == "eye_in_hand":  # the default run's report stays as it was
        report_settings = {"setup": "eye_in_hand (camera on the flange, board fixed; tables "
                                    "in the board frame)", **report_settings}
    return ExperimentSettings(
        robot=robot, placement=placement,
        camera=sc.camera_intrinsics(c["camera"]), board=sc.board_spec(c["board"]),
        plate=sc.plate_spec(c["board"]), noise=sc.noise_spec(c["noise"]),
        errors=sc.error_model(c["errors"]), seed=options.seed, n_calibration=n_cal,
        n_validation=poses.int("validation_count", min=0), view_limits=view_limits(c["poses"]),
        identify=options, max_reproj_px=measure.float("max_reproj_px", positive=True),
        intrinsics=measure.str("intrinsics", choices=INTRINSICS),
        min_corners=measure.int("min_corners", min=4),
        max_position_sigma_m=pose_sigma_limit_m(measure),
        workers=None if workers is None else measure.int("workers", min=1),
        q_commanded_rad=None if q_given is None else np.asarray(q_given),
        progress=top.bool("progress"), title=top.str("title"), report_settings=report_settings,
        render=sc.render_spec(c["camera"]), occlusion=sc.occlusion_spec(c["poses"]))


def _start_render_server(argv: list[str]) -> None:
    """A single run renders its views in worker processes (`sim.stream`) unless the cache
    has them: start their fork server (it imports sim.stream, 0.5 s of CPU) on the other core
    while this one composes the config. A sweep's jobs decide for themselves."""
    if not {"-m", "--multirun"} & set(argv):
        from ..processes import start_server

        start_server("sim.stream")


@hydra_app("rmc-calibrate", "rmc_calibrate", early=_start_render_server)
def main(cfg: DictConfig) -> None:
    with user_errors("rmc-calibrate"), sweep_job("rmc-calibrate"):
        from sim.cache import ViewCache
        from sim.experiment import run_experiment

        gates = gate_settings(cfg)
        out = run_dir()
        if resume_check(cfg, out, bool(cfg.resume)):
            return
        cache = None
        if bool(cfg.cache.enabled):
            root = original_path(str(cfg.cache.dir))
            problem = output_folder_problem(root)
            if problem:  # found now, not after every view is rendered
                raise ConfigError(f"cache.dir={root} (or $RMC_CACHE_DIR): {problem}; "
                                  "cache.enabled=false runs without the cache")
            cache = ViewCache(root)
        top = Section(OmegaConf.to_container(cfg, resolve=True))
        allow_warnings = top.bool("allow_warnings")   # read before the run, like every key
        res = run_experiment(settings_from_config(cfg), out, cache)
        m = res.metrics
        v, t = m["validation"], m["validation_against_truth"]
        print(f"rank {m['rank']}, kappa {m['condition_number']:.4g} (scaled "
              f"{m['condition_number_scaled']:.4g}), {m['n_calibration']} calibration + "
              f"{m['n_validation']} validation views, {m['n_rejected']} rejected")
        if v["validation_before"] is not None:
            b, a = v["validation_before"], v["validation_after"]
            print(f"held-out relative RMS vs measurements: {b['relative_position_mm']:.3f} mm, "
                  f"{b['relative_orientation_deg']:.4f} deg -> {a['relative_position_mm']:.3f} "
                  f"mm, {a['relative_orientation_deg']:.4f} deg")
        if t is not None:
            c, f = t["calibrated_vs_truth"], t["true_model_vs_measurements"]
            print(f"held-out relative RMS vs truth: {c['relative_position_mm']:.3f} mm, "
                  f"{c['relative_orientation_deg']:.4f} deg (noise floor "
                  f"{f['relative_position_mm']:.3f} mm)")
        from ..calibration import truth_lines

        for line in truth_lines(m):
            print(line)
        if m.get("estimated_camera"):
            print(intrinsics_line(m["estimated_camera"]))
        acc = m["measurement_accuracy"]
        print(f"measured board poses vs truth: median {acc['median_position_mm']:.3f} mm, "
              f"{acc['median_orientation_deg']:.4f} deg")
        if m.get("measurement_hint"):   # most views lost for a reason a setting explains
            print(f"hint: {m['measurement_hint']}")
        if m.get("corners_left_out") is not None:
            from ..dataset import corners_line

            print(corners_line(m))
        if m.get("results_from_cache"):
            print(f"wrote {res.out_dir / 'report.md'}: the same job ran before, its results "
                  f"restored from the cache in {m['restore_s']:.2f} s (views from the cache)")
        else:
            print(f"wrote {res.out_dir / 'report.md'} in {m['timings_s']['total']:.1f} s"
                  + (" (views from the cache)" if res.cache_hit else ""))
        finish("rmc-calibrate", gates, out, m, allow_warnings)


if __name__ == "__main__":
    main()
