"""``rmc-identify dataset=DIR [mode=relative|absolute] [pairs=consecutive|star]``.

Reads poses.csv and measurements.csv (measuring the images first when measurements.csv is
absent), identifies the DH errors and writes calibration.yaml into the Hydra run folder.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import hydra
import numpy as np
from omegaconf import DictConfig, OmegaConf

from ..calibration import Validation, summary, validate, write_calibration
from ..camera import CameraIntrinsics
from ..dataset import Dataset, camera_to_yaml, read_dataset, read_truth, write_measurements
from ..exceptions import DatasetError, TooFewPosesError
from ..identify import Identification, IdentifyOptions, identify
from ..measure import INTRINSICS, measure_dataset
from ..report import ReportInputs, write_report
from ..settings import Section, identify_options
from ._common import CONFIG_PATH, original_path, run_dir, user_errors


@dataclass(frozen=True)
class IdentifyResult:
    identification: Identification
    validation: Validation
    calibration_ids: np.ndarray
    validation_ids: np.ndarray
    unmeasured: list[int]
    rejections: list[tuple[int, str]]
    dataset: Dataset
    estimated_camera: CameraIntrinsics | None = None


def split_holdout(pose_id: np.ndarray, every: int, listed: list | None = None) -> np.ndarray:
    """Boolean mask of held-out poses: those listed in dataset.yaml's ``validation_pose_ids``
    and every k-th pose (k = ``every``; none when k <= 0)."""
    mask = np.zeros(len(pose_id), dtype=bool)
    if every > 0:
        mask[every - 1::every] = True
    if listed:
        mask |= np.isin(pose_id, np.asarray(listed, dtype=np.int64))
    return mask


def identify_dataset(folder: Path, options: IdentifyOptions, holdout_every: int = 0,
                     measure_workers: int | None = None, out_dir: Path | None = None,
                     progress: bool = True, intrinsics: str = "dataset") -> IdentifyResult:
    """Identify from a dataset folder; `rmc-identify` without Hydra.

    Without measurements.csv the images are measured first (and measurements.csv is written
    into ``out_dir``, leaving the dataset untouched).
    """
    ds = read_dataset(folder)
    rejections: list[tuple[int, str]] = []
    estimated = None
    if ds.measurements is None:
        measured = measure_dataset(ds, workers=measure_workers, progress=progress,
                                   intrinsics=intrinsics)
        ds, rejections, estimated = measured.dataset, measured.rejections, \
            measured.estimated_camera
        if out_dir is not None:
            write_measurements(out_dir / "measurements.csv", ds.measurements)
    pose_id, q, T = ds.paired()
    listed = (ds.meta or {}).get("validation_pose_ids")
    if listed is not None and not isinstance(listed, list):
        raise DatasetError(f"{folder / 'dataset.yaml'}: field 'validation_pose_ids': expected a "
                           "list of pose ids")
    held = split_holdout(pose_id, holdout_every, listed)
    n_rej = len(ds.poses) - len(pose_id)
    try:
        ident = identify(ds.nominal_dh, q[~held], T[~held], options, ds.joint_limits_rad)
    except TooFewPosesError as exc:
        raise TooFewPosesError(f"{folder}: {int((~held).sum())} valid calibration poses remain "
                               f"({n_rej} of {len(ds.poses)} views without a measurement, "
                               f"{int(held.sum())} held out): {exc}") from None
    val = validate(ds.nominal_dh, ident.calibrated, q[~held], T[~held], q[held], T[held],
                   options.pairs)
    return IdentifyResult(ident, val, pose_id[~held], pose_id[held], ds.unmeasured(),
                          rejections, ds, estimated)


def write_outputs(out: Path, res: IdentifyResult) -> None:
    """calibration.yaml and report.md (with the truth when the dataset is simulated)."""
    ds = res.dataset
    extra = {"dataset": str(ds.root), "unmeasured_poses": res.unmeasured,
             "rejected_views": [{"pose_id": p, "reason": r} for p, r in res.rejections]}
    if res.estimated_camera is not None:
        extra["estimated_camera"] = camera_to_yaml(res.estimated_camera)
    write_calibration(out / "calibration.yaml", res.identification, res.validation, extra)
    injected = None
    if (ds.root / "truth.yaml").is_file():
        injected = read_truth(ds.root).errors
    held = np.isin(ds.paired()[0], res.validation_ids)
    _, q, T = ds.paired()
    write_report(out, ReportInputs(res.identification, res.validation, q[~held], T[~held],
                                   injected=injected, rejections=res.rejections,
                                   title=f"rmc-identify: {ds.root.name}"))


def options_from_config(cfg: DictConfig) -> IdentifyOptions:
    return identify_options(OmegaConf.to_container(cfg, resolve=True))


@hydra.main(version_base="1.3", config_path=CONFIG_PATH, config_name="rmc_identify")
def main(cfg: DictConfig) -> None:
    with user_errors("rmc-identify"):
        folder = original_path(str(cfg.dataset))
        out = run_dir()
        top = Section(OmegaConf.to_container(cfg, resolve=True))
        res = identify_dataset(folder, options_from_config(cfg),
                               top.int("holdout_every", min=0), out_dir=out,
                               progress=top.bool("progress"),
                               intrinsics=top.str("intrinsics", choices=INTRINSICS))
        write_outputs(out, res)
        print(summary(res.identification, res.validation))
        if res.estimated_camera is not None:
            K = res.estimated_camera.K
            print(f"estimated intrinsics: fx {K[0, 0]:.2f} fy {K[1, 1]:.2f} cx {K[0, 2]:.2f} "
                  f"cy {K[1, 2]:.2f} px, dist {np.round(res.estimated_camera.dist, 4).tolist()}")
        for pid, reason in res.rejections:
            print(f"rejected view {pid}: {reason}")
        if res.unmeasured and not res.rejections:
            print(f"poses without a measurement (not used): {res.unmeasured}")
        print(f"wrote {out / 'calibration.yaml'} and {out / 'report.md'}")


if __name__ == "__main__":
    main()
