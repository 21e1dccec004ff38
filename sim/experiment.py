"""The main job's acquisition: simulate -> render -> measure (or restore from the cache), then
the one pipeline of `rmc.pipeline` (identify -> validate -> report -> export), in one run folder.

`run_experiment` takes typed settings (the Hydra app unpacks its config into them) and
writes::

    dataset/            as rmc-simulate writes it, plus measurements.csv
    calibration.yaml    the README's "Outputs"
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

from rmc.camera import CameraIntrinsics
from rmc.dataset import (
    Measurements,
    atomic_write_text,
    camera_to_yaml,
    read_dataset,
    read_truth,
    write_measurements,
    write_yaml,
)
from rmc.dh import DHTable, forward_kinematics
from rmc.exceptions import TooFewPosesError
from rmc.identify import IdentifyOptions, min_poses, structural_identifiability
from rmc.measure import measure_dataset
from rmc.measure.dataset import measurement_hint
from rmc.measure.pose import MAX_POSITION_SIGMA_M
from rmc.pipeline import PipelineInputs, TruthInputs, run_pipeline
from rmc.robot import RobotSpec
from rmc.setup import camera_view
from rmc.targets import Target

from .cache import ViewCache, fingerprint
from .noise import NoiseSpec
from .occlusion import OcclusionSpec
from .poses import ViewLimits
from .scene import PlateSpec, RenderSpec, asset_files
from .simulate import simulate_dataset
from .stream import prestart, render_dataset
from .truth import BoardPlacement, CameraPlacement, ErrorModel, nominal_of, setup_of


@dataclass(frozen=True)
class ExperimentSettings:
    """Everything that determines one simulated calibration.

    Attributes
    ----------
    robot, placement, camera, board, plate, noise, errors
        The simulated rig (see `sim.config`). A `BoardPlacement` makes it eye-in-hand
        (`rmc.setup`): the board stands there, the camera rides on the flange at
        ``robot.mount_row``.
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
    max_position_sigma_m : float
        Views whose position sigma along the least certain direction exceeds this are
        rejected as "pose too uncertain" (``measure.max_pose_sigma_mm``), m.
    workers : int or None
        Processes that render, write and measure the views (None: all cores; `sim.stream`).
    q_commanded_rad : array, shape (n, 7), optional
        Given poses (planned) instead of random ones: the first ``n_calibration`` identify,
        the rest validate.
    progress : bool
    title : str
    report_settings : dict of str -> str
        The run's settings as the report shows them (seed, errors, noise, ...).
    render : RenderSpec
        How the views are rendered (configs/camera: msaa, supersample, lights).
    occlusion : OcclusionSpec
        ``poses.occlusion`` (and how kept views are chosen): random views where the arm
        hides part of the board are redrawn or kept.
    """

    robot: RobotSpec
    placement: CameraPlacement | BoardPlacement
    camera: CameraIntrinsics
    board: Target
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
    max_position_sigma_m: float = MAX_POSITION_SIGMA_M
    workers: int | None = None
    q_commanded_rad: np.ndarray | None = None
    progress: bool = True
    title: str = "rmc calibration report"
    report_settings: dict = field(default_factory=dict)
    render: RenderSpec = field(default_factory=RenderSpec)
    occlusion: OcclusionSpec = field(default_factory=OcclusionSpec)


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
    estimated_camera : dict or None
        Intrinsics estimated from the views (``measure.intrinsics=estimate``).
    T_cam_board_commanded : array, shape (n, 4, 4)
        The true robot at the commanded joints without joint noise.
    injected_extra : dict of str -> float
        Injected joint errors by parameter name (empty without).
    board_phase : dict or None
        The chessboard phase the measurement used and the views' vote.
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
    estimated_camera: dict | None = None
    T_cam_board_commanded: np.ndarray | None = None
    injected_extra: dict = field(default_factory=dict)
    board_phase: dict | None = None


def views_key(s: ExperimentSettings) -> str:
    """Cache key of everything that determines the images and their measurements."""
    return fingerprint(robot=s.robot, placement=s.placement, camera=s.camera, board=s.board,
                       plate=s.plate, noise=s.noise, errors=s.errors, seed=s.seed,
                       n_calibration=s.n_calibration, n_validation=s.n_validation,
                       view_limits=s.view_limits, q=s.q_commanded_rad,
                       max_reproj_px=s.max_reproj_px, intrinsics=s.intrinsics,
                       render=s.render, occlusion=s.occlusion, min_corners=s.min_corners,
                       max_position_sigma_m=s.max_position_sigma_m)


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
    n_total = s.n_calibration + s.n_validation
    prestart(n_total, s.workers)  # the render processes' imports overlap drawing the poses
    sim = simulate_dataset(s.robot, s.placement, s.camera, s.board, s.plate, s.noise, s.errors,
                           s.seed, n_total, view_limits=s.view_limits, render=False,
                           q_commanded_rad=s.q_commanded_rad, occlusion=s.occlusion,
                           render_spec=s.render, n_validation=s.n_validation)
    timings["simulate poses"] = time.perf_counter() - t
    ids = np.arange(sim.n_poses)
    is_val = ids >= s.n_calibration
    t = time.perf_counter()
    if dataset_dir.exists():  # an unfinished earlier run's files must not be read back
        shutil.rmtree(dataset_dir)
    # The views are rendered, written and detected one by one in worker processes (memory
    # flat in their number); the folder is then measured as rmc-identify measures it, from
    # those detections, because the board's phase is decided once per dataset (and
    # estimated intrinsics need every view).
    streamed = render_dataset(dataset_dir, sim, robot=s.robot, placement=s.placement,
                              validation_pose_ids=ids[is_val].tolist(), workers=s.workers,
                              progress=s.progress, detect_min_corners=s.min_corners,
                              # importing matplotlib and its first drawing (0.5 s) overlap
                              # the last views (its 30 MB are not held while streaming)
                              on_tail=lambda: threading.Thread(target=_import_matplotlib,
                                                               daemon=True).start())
    timings["render + write + detect (streamed)"] = time.perf_counter() - t

    t = time.perf_counter()
    measured = measure_dataset(read_dataset(dataset_dir), workers=s.workers,
                               max_reproj_px=s.max_reproj_px, progress=s.progress,
                               intrinsics=s.intrinsics, min_corners=s.min_corners,
                               max_position_sigma_m=s.max_position_sigma_m,
                               detections=list(streamed.detections))
    measured.require_some()   # else the next step would read an empty measurements.csv
    measurements = measured.dataset.measurements
    write_measurements(dataset_dir / "measurements.csv", measurements)
    estimated = None
    phase = None if measured.phase is None else measured.phase.to_mapping()
    if phase is not None:
        write_yaml(dataset_dir / "board_phase.yaml", phase)
    if measured.estimated_camera is not None:
        estimated = camera_to_yaml(measured.estimated_camera)
        write_yaml(dataset_dir / "estimated_camera.yaml", estimated)
    timings["measure (phase, order + PnP)"] = time.perf_counter() - t
    rejections = measured.rejections
    if cache is not None:
        cache.store("views", key, dataset_dir, {"rejections.yaml": yaml.safe_dump(
            [{"pose_id": p, "reason": r} for p, r in rejections])})
    return Acquired(sim.nominal_dh, sim.true_dh, np.asarray(sim.injected_errors), ids, is_val,
                    np.asarray(sim.q_commanded_rad), np.asarray(sim.q_actual_rad),
                    np.asarray(sim.T_cam_board), measurements, rejections, estimated,
                    np.asarray(sim.T_cam_board_commanded), sim.truth.joint_parameters(),
                    phase), False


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
    est, phase = folder / "estimated_camera.yaml", folder / "board_phase.yaml"
    return Acquired(ds.nominal_dh, truth.true_dh, truth.errors, ds.poses.pose_id,
                    np.isin(ds.poses.pose_id, listed), ds.poses.q_rad, truth.q_actual_rad,
                    truth.T_cam_board, ds.measurements, rejections,
                    yaml.safe_load(est.read_text()) if est.is_file() else None,
                    truth.T_cam_board_commanded, dict(truth.injected_extra or {}),
                    yaml.safe_load(phase.read_text()) if phase.is_file() else None)


def poses_needed(s: ExperimentSettings) -> tuple[int, int]:
    """(structural rank, fewest calibration poses) of the run's mode on the nominal model."""
    nominal = nominal_of(s.robot, s.placement)
    _, rank = structural_identifiability(nominal, s.robot.joint_limits_rad, s.identify.mode,
                                         s.identify.pairs, s.identify.structural_poses,
                                         s.identify.seed, s.identify.sv_floor)
    return rank, min_poses(rank, s.identify.mode, s.identify.pairs)


def truth_inputs(acq: Acquired, placement: CameraPlacement | BoardPlacement | None = None
                 ) -> TruthInputs:
    """The simulation's truth for the pipeline: the true robot at the commanded joints, as the
    camera sees it (``placement`` says the setup for datasets without the commanded poses)."""
    T_cmd = acq.T_cam_board_commanded
    if T_cmd is None:  # a dataset written before truth.yaml recorded it: geometric truth
        T_cmd = camera_view(setup_of(placement), forward_kinematics(acq.true_dh,
                                                                   acq.q_commanded_rad))
    return TruthInputs(acq.true_dh, acq.injected_errors, acq.pose_id, acq.T_cam_board_true,
                       T_cmd, dict(acq.injected_extra))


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
    job_key = fingerprint(views=views_key(s), identify=s.identify, title=s.title,
                          report=s.report_settings)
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
    ds = read_dataset(out / "dataset", require_measurements=True)
    timings["before identification"] = time.perf_counter() - t0 - sum(timings.values())
    res = run_pipeline(PipelineInputs(
        ds, s.identify, 0, acq.rejections, truth_inputs(acq, s.placement), title=s.title,
        source="rmc-calibrate", dataset_label="dataset", timings_s=timings,
        record={k: v for k, v in (("estimated_camera", acq.estimated_camera),
                                  ("board_phase", acq.board_phase),
                                  ("measurement_hint", measurement_hint(ds, acq.rejections)))
                if v is not None},
        settings=s.report_settings,
        exporter=lambda dh: asset_files(dh, s.robot, s.camera, s.board, s.plate, s.render,
                                        setup_of(s.placement)),
        robot_name=s.robot.name,
        metrics_extra={"views_from_cache": hit, "results_from_cache": False}), out)
    if cache is not None:
        cache.store("results", job_key, out, ignore=("dataset", "*.log", ".hydra"))
    return ExperimentResult(out, res.metrics, hit)
