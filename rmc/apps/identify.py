"""``rmc-identify dataset=DIR [mode=relative|absolute] [pairs=consecutive|star] [holdout_every=K]``.

Reads poses.csv and measurements.csv (measuring the images first when measurements.csv is
absent), identifies the DH errors and writes calibration.yaml into the Hydra run folder.
"""

from __future__ import annotations

from omegaconf import DictConfig, OmegaConf

from ..calibration import summary, truth_lines
from ..dataset import (
    camera_to_yaml,
    corners_line,
    intrinsics_line,
    read_dataset,
    write_measurements,
)
from ..exceptions import ConfigError
from ..identify import IdentifyOptions
from ..measure import INTRINSICS, measure_dataset
from ..measure.detect import MIN_CORNERS
from ..measure.pose import MAX_POSITION_SIGMA_M
from ..pipeline import PipelineInputs, PipelineResult, run_pipeline, truth_from_dataset
from ..settings import Section, identify_options, pose_sigma_limit_m
from ._common import hydra_app, original_path, run_dir, user_errors
from .outcome import finish, gate_settings, sweep_job


def identify_folder(folder, options: IdentifyOptions, out_dir, holdout_every: int = 0,
                    measure_workers: int | None = None, progress: bool = True,
                    intrinsics: str = "dataset", settings: dict | None = None,
                    min_corners: int = MIN_CORNERS,
                    max_position_sigma_m: float = MAX_POSITION_SIGMA_M
                    ) -> tuple[PipelineResult, list, object]:
    """`rmc-identify` without Hydra: measure the images when measurements.csv is absent
    (writing measurements.csv into ``out_dir``, leaving the dataset untouched), then run the
    pipeline (`rmc.pipeline`) into ``out_dir``.

    Returns
    -------
    result : PipelineResult
    rejections : list of (pose_id, reason)
    estimated_camera : CameraIntrinsics or None
    """
    ds = read_dataset(folder)
    if holdout_every > len(ds.poses):
        raise ConfigError(f"holdout_every={holdout_every}: {ds.root} has {len(ds.poses)} poses, "
                          f"so none would be held out; expected 0 (none) or 2..{len(ds.poses)}")
    rejections: list[tuple[int, str]] = []
    estimated = None
    record: dict = {}
    if ds.measurements is not None and intrinsics == "estimate":
        # the intrinsics are estimated from the corners while measuring, which a folder with
        # its measurements does not do: say so rather than run on the dataset's camera
        raise ConfigError(f"intrinsics=estimate: {ds.root / 'measurements.csv'} holds the "
                          "board poses already, so no view is measured and nothing would be "
                          "estimated; identify a copy of the folder without measurements.csv")
    if ds.measurements is None:
        measured = measure_dataset(ds, workers=measure_workers, progress=progress,
                                   intrinsics=intrinsics, min_corners=min_corners,
                                   max_position_sigma_m=max_position_sigma_m)
        measured.require_some()
        ds, rejections, estimated = measured.dataset, measured.rejections, \
            measured.estimated_camera
        if hint := measured.hint():  # most views rejected for a reason a setting explains
            record["measurement_hint"] = hint
        write_measurements(out_dir / "measurements.csv", ds.measurements)
        if estimated is not None:
            record["estimated_camera"] = camera_to_yaml(estimated)
        if measured.phase is not None:
            record["board_phase"] = measured.phase.to_mapping()
    res = run_pipeline(PipelineInputs(
        ds, options, holdout_every, rejections, truth_from_dataset(ds),
        title=f"rmc-identify: {ds.root.name}", source="rmc-identify",
        dataset_label=str(ds.root), record=record, settings=settings or {},
        robot_name=str((ds.meta or {}).get("robot", "robot"))), out_dir)
    return res, rejections, estimated


@hydra_app("rmc-identify", "rmc_identify")
def main(cfg: DictConfig) -> None:
    with user_errors("rmc-identify"), sweep_job("rmc-identify"):
        gates = gate_settings(cfg)
        folder = original_path(str(cfg.dataset))
        out = run_dir()
        c = OmegaConf.to_container(cfg, resolve=True)
        top = Section(c)
        options = identify_options(c)
        allow_warnings = top.bool("allow_warnings")   # read before the run, like every key
        intrinsics = top.str("intrinsics", choices=INTRINSICS)
        holdout = top.int("holdout_every", min=0)
        if holdout == 1:
            raise ConfigError("holdout_every: 1 holds out every pose; expected 0 (none) or "
                              "K >= 2 (every K-th pose)")
        settings = {"dataset": str(folder), "mode": options.mode, "pairs": options.pairs,
                    "joint model": options.joint_model, "hold-out": (
                        f"validation_pose_ids of dataset.yaml and every {holdout}. pose"
                        if holdout else "validation_pose_ids of dataset.yaml"),
                    "intrinsics": intrinsics}
        res, rejections, estimated = identify_folder(
            folder, options, out, holdout, progress=top.bool("progress"),
            intrinsics=intrinsics, settings=settings, min_corners=top.int("min_corners", min=4),
            max_position_sigma_m=pose_sigma_limit_m(top))
        print(summary(res.identification, res.validation))
        for line in truth_lines(res.metrics):
            print(line)
        if estimated is not None:
            print(intrinsics_line(camera_to_yaml(estimated)))
        for pid, reason in rejections:
            print(f"rejected view {pid}: {reason}")
        if res.metrics.get("measurement_hint"):
            print(f"hint: {res.metrics['measurement_hint']}")
        if res.metrics.get("corners_left_out") is not None:
            print(corners_line(res.metrics))
        if res.unmeasured and not rejections:
            print(f"poses without a measurement (not used): {res.unmeasured}")
        print(f"wrote {out / 'calibration.yaml'} and {out / 'report.md'}")
        finish("rmc-identify", gates, out, res.metrics, allow_warnings)


if __name__ == "__main__":
    main()
