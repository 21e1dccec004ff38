"""The main job: simulate -> measure -> identify -> validate -> report, in one run folder.

`run_experiment` takes typed settings (the Hydra app unpacks its config into them) and
writes::

    dataset/            as rmc-simulate writes it, plus measurements.csv
    calibration.yaml    DESIGN.md §4
    metrics.json        the figures a sweep aggregates
    report.md/.html     with fig_*.png
    calibrated/         dh.yaml, robot.urdf, wam.xml (+ board.png): the calibrated robot
"""

from __future__ import annotations

import json
import shutil
import threading
import time
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import yaml

from rmc.calibration import error_figures, validate, write_calibration
from rmc.camera import BoardSpec, CameraIntrinsics
from rmc.dataset import (
    Measurements,
    atomic_write_text,
    camera_to_yaml,
    read_dataset,
    read_truth,
    write_measurements,
    write_yaml,
)
from rmc.dh import PARAMETER_NAMES, DHTable, forward_kinematics
from rmc.exceptions import TooFewPosesError
from rmc.export import write_dh_yaml, write_urdf
from rmc.geometry import invert, so3_log
from rmc.identify import IdentifyOptions, identify, min_poses, structural_identifiability
from rmc.measure import measure_dataset
from rmc.report import MeasurementAccuracy, ReportInputs, TruthComparison, write_report
from rmc.robot import RobotSpec, nominal_table

from .cache import ViewCache, fingerprint
from .noise import NoiseSpec
from .poses import ViewLimits
from .scene import PlateSpec, asset_files
from .simulate import simulate_dataset
from .truth import CameraPlacement, ErrorModel
from .writer import write_simulated_dataset


@dataclass(frozen=True)
class ExperimentSettings:
    """Everything that determines one simulated calibration.

    Attributes
    ----------
    robot, placement, camera, board, plate, noise, errors
        The simulated rig (see `sim.config`).
    seed : int
    n_calibration, n_validation : int
        Poses identified from, and held-out poses (rendered and measured too).
    view_limits : ViewLimits
    identify : IdentifyOptions
    max_reproj_px : float
        Views whose PnP reprojection RMS exceeds this are rejected.
    intrinsics : {'dataset', 'estimate'}
        Measure with the camera's known intrinsics, or with ones estimated from the views.
    min_corners : int
        ChArUco: fewest corners a view must show (``measure.min_corners``).
    workers : int or None
        Processes for the measurement (None: all cores).
    q_commanded_rad : array, shape (n, 7), optional
        Given poses (planned) instead of random ones: the first ``n_calibration`` identify,
        the rest validate.
    progress : bool
    title : str
    """

    robot: RobotSpec
    placement: CameraPlacement
    camera: CameraIntrinsics
    board: BoardSpec
    plate: PlateSpec
    noise: NoiseSpec
    errors: ErrorModel
    seed: int = 0
    n_calibration: int = 40
    n_validation: int = 20
    view_limits: ViewLimits = field(default_factory=ViewLimits)
    identify: IdentifyOptions = field(default_factory=IdentifyOptions)
    max_reproj_px: float = 1.0
    intrinsics: str = "dataset"
    min_corners: int = 12
    workers: int | None = None
    q_commanded_rad: np.ndarray | None = None
    progress: bool = True
    title: str = "rmc calibration report"


@dataclass(frozen=True)
class ExperimentResult:
    """What a run produced; ``metrics`` is what metrics.json holds."""

    out_dir: Path
    metrics: dict
    cache_hit: bool


@dataclass(frozen=True)
class Acquired:
    """The views of a run, rendered and measured (or restored from the cache).

    Attributes
    ----------
    nominal_dh, true_dh : DHTable
    injected_errors : array, shape (36,)
    pose_id : array of int, shape (n,)
    is_validation : array of bool, shape (n,)
    q_commanded_rad, q_actual_rad : array, shape (n, 7)
    T_cam_board_true : array, shape (n, 4, 4)
    measurements : Measurements
        Of the views that were measured.
    rejections : list of (pose_id, reason)
    """

    nominal_dh: DHTable
    true_dh: DHTable
    injected_errors: np.ndarray
    pose_id: np.ndarray
    is_validation: np.ndarray
    q_commanded_rad: np.ndarray
    q_actual_rad: np.ndarray
    T_cam_board_true: np.ndarray
    measurements: Measurements
    rejections: list[tuple[int, str]]


def views_key(s: ExperimentSettings) -> str:
    """Cache key of everything that determines the images and their measurements."""
    return fingerprint(robot=s.robot, placement=s.placement, camera=s.camera, board=s.board,
                       plate=s.plate, noise=s.noise, errors=s.errors, seed=s.seed,
                       n_calibration=s.n_calibration, n_validation=s.n_validation,
                       view_limits=s.view_limits, q=s.q_commanded_rad,
                       max_reproj_px=s.max_reproj_px, intrinsics=s.intrinsics,
                       min_corners=s.min_corners)


def acquire(s: ExperimentSettings, dataset_dir: Path, timings: dict[str, float],
            cache: ViewCache | None = None) -> tuple[Acquired, bool]:
    """Render and measure the views into ``dataset_dir``, or restore them from ``cache``.

    Returns
    -------
    acquired : Acquired
    cache_hit : bool
    """
    key = views_key(s)
    if cache is not None and cache.has("views", key):
        t = time.perf_counter()
        if dataset_dir.exists():
            shutil.rmtree(dataset_dir)
        entry = cache.restore("views", key, dataset_dir)
        rejections = [(int(r["pose_id"]), str(r["reason"])) for r in
                      yaml.safe_load((entry / "rejections.yaml").read_text()) or []]
        timings["restore views from cache"] = time.perf_counter() - t
        return _read_back(dataset_dir, rejections), True

    t = time.perf_counter()
    # Importing matplotlib and its first drawing (0.5 s) overlap the rendering and the
    # measurement (which runs in worker processes).
    threading.Thread(target=_import_matplotlib, daemon=True).start()
    n_total = s.n_calibration + s.n_validation
    sim = simulate_dataset(s.robot, s.placement, s.camera, s.board, s.plate, s.noise, s.errors,
                           s.seed, n_total, view_limits=s.view_limits, progress=s.progress,
                           q_commanded_rad=s.q_commanded_rad)
    timings["simulate (poses + render)"] = time.perf_counter() - t
    ids = np.arange(sim.n_poses)
    is_val = ids >= s.n_calibration
    t = time.perf_counter()
    if dataset_dir.exists():  # an unfinished earlier run's files must not be read back
        shutil.rmtree(dataset_dir)
    write_simulated_dataset(dataset_dir, sim, robot=s.robot, placement=s.placement,
                            pose_ids=ids, validation_pose_ids=ids[is_val].tolist())
    timings["write dataset"] = time.perf_counter() - t

    # Measure as a real rig would, and as rmc-identify does: from the dataset folder (images,
    # dataset.yaml's intrinsics or ones estimated from the views, the nominal prediction).
    t = time.perf_counter()
    measured = measure_dataset(read_dataset(dataset_dir), workers=s.workers,
                               max_reproj_px=s.max_reproj_px, progress=s.progress,
                               intrinsics=s.intrinsics, min_corners=s.min_corners)
    measurements = measured.dataset.measurements
    write_measurements(dataset_dir / "measurements.csv", measurements)
    if measured.estimated_camera is not None:
        write_yaml(dataset_dir / "estimated_camera.yaml",
                   camera_to_yaml(measured.estimated_camera))
    timings["measure (corners + PnP)"] = time.perf_counter() - t
    rejections = measured.rejections
    if cache is not None:
        cache.store("views", key, dataset_dir, {"rejections.yaml": yaml.safe_dump(
            [{"pose_id": p, "reason": r} for p, r in rejections])})
    return Acquired(sim.nominal_dh, sim.true_dh, np.asarray(sim.injected_errors), ids, is_val,
                    np.asarray(sim.q_commanded_rad), np.asarray(sim.q_actual_rad),
                    np.asarray(sim.T_cam_board), measurements, rejections), False


def _import_matplotlib() -> None:
    """Import matplotlib and draw once (fonts, tickers), off the critical path."""
    import io

    import matplotlib

    matplotlib.use("Agg")
    from matplotlib.figure import Figure

    fig = Figure(figsize=(2, 1))
    ax = fig.add_subplot()
    ax.semilogy([1, 2], [1, 10], "o-")
    ax.set_title("warm-up")
    fig.savefig(io.BytesIO(), format="png")


def _read_back(folder: Path, rejections: list[tuple[int, str]]) -> Acquired:
    ds, truth = read_dataset(folder), read_truth(folder)
    listed = np.asarray((ds.meta or {}).get("validation_pose_ids") or [], dtype=np.int64)
    return Acquired(ds.nominal_dh, truth.true_dh, truth.errors, ds.poses.pose_id,
                    np.isin(ds.poses.pose_id, listed), ds.poses.q_rad, truth.q_actual_rad,
                    truth.T_cam_board, ds.measurements, rejections)


def poses_needed(s: ExperimentSettings) -> tuple[int, int]:
    """(structural rank, fewest calibration poses) of the run's mode on the nominal model."""
    nominal = nominal_table(s.robot, invert(s.placement.T_base_cam()))
    _, rank = structural_identifiability(nominal, s.robot.joint_limits_rad, s.identify.mode,
                                         s.identify.pairs, s.identify.structural_poses,
                                         s.identify.seed, s.identify.sv_floor)
    return rank, min_poses(rank, s.identify.mode, s.identify.pairs)


def run_experiment(s: ExperimentSettings, out_dir: Path | str,
                   cache: ViewCache | None = None) -> ExperimentResult:
    """Run the whole pipeline into ``out_dir`` (see the module docstring)."""
    out = Path(out_dir)
    timings: dict[str, float] = {}
    t0 = time.perf_counter()
    rank, need = poses_needed(s)  # refuse a run that cannot identify before rendering
    if s.n_calibration < need:
        raise TooFewPosesError(f"poses.count={s.n_calibration}: {s.identify.mode} "
                               f"identification of {rank} parameters needs at least {need} "
                               "poses")
    job_key = fingerprint(views=views_key(s), identify=s.identify, title=s.title)
    if cache is not None and cache.has("results", job_key) and cache.has("views", views_key(s)):
        # the very same job ran before: its results are what this run would write
        cache.restore("views", views_key(s), out / "dataset")
        cache.restore("results", job_key, out)
        metrics = json.loads((out / "metrics.json").read_text())
        metrics["results_from_cache"] = True
        metrics["restore_s"] = time.perf_counter() - t0
        atomic_write_text(out / "metrics.json", json.dumps(metrics, indent=2) + "\n")
        return ExperimentResult(out, metrics, True)
    acq, hit = acquire(s, out / "dataset", timings, cache)
    meas, rejections, ids, is_val = acq.measurements, acq.rejections, acq.pose_id, \
        acq.is_validation
    measured = {int(p): k for k, p in enumerate(meas.pose_id)}
    sel_cal = [int(i) for i in ids[~is_val] if int(i) in measured]
    sel_val = [int(i) for i in ids[is_val] if int(i) in measured]
    row = {int(p): k for k, p in enumerate(ids)}
    q_cal = acq.q_commanded_rad[[row[i] for i in sel_cal]]
    q_val = acq.q_commanded_rad[[row[i] for i in sel_val]]
    T_cal = meas.T_cam_board[[measured[i] for i in sel_cal]]
    T_val = meas.T_cam_board[[measured[i] for i in sel_val]]
    if len(sel_cal) < need:
        raise TooFewPosesError(
            f"{len(sel_cal)} of {s.n_calibration} calibration views remain after measurement "
            f"({len(rejections)} rejected); {s.identify.mode} identification needs at "
            f"least {need}")

    t = time.perf_counter()
    ident = identify(acq.nominal_dh, q_cal, T_cal, s.identify, s.robot.joint_limits_rad)
    val = validate(acq.nominal_dh, ident.calibrated, q_cal, T_cal, q_val, T_val,
                   s.identify.pairs)
    timings["identify + validate"] = time.perf_counter() - t

    # Only a simulation can tell: each model against the true robot at the commanded joints,
    # and the true model's own error against the measurements (the noise floor).
    truth_cmp = None
    if len(sel_val) >= 2:
        T_true_cmd = forward_kinematics(acq.true_dh, q_val)
        truth_cmp = TruthComparison(
            error_figures(acq.nominal_dh, q_val, T_true_cmd, s.identify.pairs),
            error_figures(ident.calibrated, q_val, T_true_cmd, s.identify.pairs),
            error_figures(acq.true_dh, q_val, T_val, s.identify.pairs))
    T_true = acq.T_cam_board_true[[row[int(p)] for p in meas.pose_id]]
    acc = MeasurementAccuracy(
        np.linalg.norm(meas.T_cam_board[:, :3, 3] - T_true[:, :3, 3], axis=1) * 1e3,
        np.rad2deg(np.linalg.norm(so3_log(np.swapaxes(T_true[:, :3, :3], 1, 2)
                                          @ meas.T_cam_board[:, :3, :3]), axis=1)))

    t = time.perf_counter()
    extra = {"dataset": "dataset", "rejected_views": [{"pose_id": p, "reason": r}
                                                      for p, r in rejections],
             "calibration_pose_ids": sel_cal, "validation_pose_ids": sel_val,
             "injected_errors": {n: float(v) for n, v in zip(PARAMETER_NAMES,
                                                              acq.injected_errors)}}
    if truth_cmp is not None:
        extra["validation_against_truth"] = truth_cmp.as_dict()
    extra["measurement_accuracy"] = acc.as_dict()
    write_calibration(out / "calibration.yaml", ident, val, extra)
    timings["write calibration.yaml"] = time.perf_counter() - t
    t = time.perf_counter()
    write_report(out, ReportInputs(ident, val, q_cal, T_cal, injected=acq.injected_errors,
                                   truth=truth_cmp, measurement_accuracy=acc,
                                   rejections=rejections, timings_s=timings, title=s.title),
                 s.identify.sv_floor)
    timings["report (markdown, html, figures)"] = time.perf_counter() - t
    t = time.perf_counter()
    cal_dir = out / "calibrated"
    write_dh_yaml(cal_dir / "dh.yaml", ident.calibrated, s.robot.joint_limits_rad,
                  {"mode": ident.mode, "source": "rmc-calibrate"})
    write_urdf(cal_dir / "robot.urdf", ident.calibrated, s.robot.joint_limits_rad,
               f"{s.robot.name}_calibrated")
    for name, content in asset_files(ident.calibrated, s.robot, s.camera, s.board,
                                     s.plate).items():
        (cal_dir / name).write_bytes(content)
    timings["export calibrated robot"] = time.perf_counter() - t
    timings["total"] = time.perf_counter() - t0

    metrics = {
        "mode": ident.mode, "pairs": ident.pairs, "seed": s.seed, "rank": ident.rank,
        "condition_number": ident.condition_number,
        "condition_number_scaled": ident.condition_number_scaled,
        "converged": ident.converged, "iterations": ident.iterations,
        "n_calibration": len(sel_cal), "n_validation": len(sel_val),
        "n_rejected": len(rejections),
        "validation": val.as_dict(),
        "validation_against_truth": None if truth_cmp is None else truth_cmp.as_dict(),
        "measurement_accuracy": acc.as_dict(),
        "timings_s": timings,
        "views_from_cache": hit,
        "results_from_cache": False,
    }
    atomic_write_text(out / "metrics.json", json.dumps(metrics, indent=2) + "\n")
    if cache is not None:
        cache.store("results", job_key, out, ignore=("dataset", "*.log", ".hydra"))
    return ExperimentResult(out, metrics, hit)
