"""One pipeline from measured poses to a calibrated robot: hold-out, identification,
validation, the calibration record, the report, the exports and the metrics.

`rmc-identify` (any dataset folder) and `rmc-calibrate` (a simulated run) both end here, so a
dataset gives the same calibration whichever command read it. Acquisition (rendering,
measuring, caching) happens before and elsewhere (`rmc.measure`, `sim.experiment`).

Hold-out rule (the same for every command): a pose is held out for validation when its
``pose_id`` is listed in dataset.yaml's ``validation_pose_ids`` (`rmc-calibrate` writes the
list) or when it is every ``holdout_every``-th pose of poses.csv (1-based: with k = 3 the
3rd, 6th, ...; 0 holds none out by this rule). Poses without a measurement (rejected views)
take part in neither set and are listed.

Outputs in ``out_dir``::

    calibration.yaml    the identification, validation, rejected views, ... (README, "Outputs")
    report.md/.html     with fig_*.png
    calibrated/         dh.yaml, robot.urdf (+ whatever the caller's exporter adds)
    metrics.json        the figures a sweep aggregates, written last
"""

from __future__ import annotations

import json
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from .calibration import length_scale, write_calibration
from .dataset import Dataset, atomic_write_bytes, atomic_write_text, camera_to_yaml, read_truth
from .dh import PARAMETER_NAMES, DHTable, forward_kinematics
from .exceptions import DatasetError, TooFewPosesError
from .export import write_dh_yaml, write_urdf
from .geometry import so3_log
from .identify import Identification, IdentifyOptions, identify
from .metrics import (
    TruthComparison,
    Validation,
    held_out_reprojection,
    sigma_check,
    truth_comparison,
    validate,
)
from .pixels import CornerObservations
from .pose_errors import Pairing
from .report import MeasurementAccuracy, ReportInputs, write_report
from .setup import DEFAULT_SETUP, camera_view, chain_covariance, chain_pose

#: The reference frame and the end of the chain of each setup (rmc.setup).
_FRAMES = {"eye_to_hand": ("camera", "board"), "eye_in_hand": ("board", "camera")}


@dataclass(frozen=True)
class TruthInputs:
    """What only a simulation knows (truth.yaml).

    Attributes
    ----------
    true_dh : DHTable
    injected_errors : array, shape (36,)
        ``true - nominal``, m and rad.
    pose_id : array of int, shape (n,)
    T_cam_board_true : array, shape (n, 4, 4)
        The true board pose in the camera frame of each view (where the robot really stood),
        in both setups the camera's view, like the measurements (`rmc.setup`).
    T_cam_board_commanded : array, shape (n, 4, 4)
        The true robot at the *commanded* joints, without joint noise: what a calibrated
        model should predict, as the camera would see it (`run_pipeline` turns it into the
        chain's convention with the measurements).
    injected_extra : dict of str -> float
        Injected values of parameters beyond the DH table (a joint model), by name.
    """

    true_dh: DHTable
    injected_errors: np.ndarray
    pose_id: np.ndarray
    T_cam_board_true: np.ndarray
    T_cam_board_commanded: np.ndarray
    injected_extra: dict[str, float] = field(default_factory=dict)

    def rows(self, pose_id: np.ndarray) -> np.ndarray:
        """Rows of the given pose ids."""
        row = {int(p): k for k, p in enumerate(self.pose_id)}
        return np.array([row[int(p)] for p in pose_id], dtype=np.int64)


def truth_from_dataset(ds: Dataset) -> TruthInputs | None:
    """The truth of a simulated dataset folder (None without truth.yaml)."""
    if not (ds.root / "truth.yaml").is_file():
        return None
    t = read_truth(ds.root)
    row = {int(p): k for k, p in enumerate(ds.poses.pose_id)}
    extra = [int(p) for p in t.pose_id if int(p) not in row]
    if extra:
        raise DatasetError(f"{ds.root / 'truth.yaml'}: field 'poses': pose_id {extra[0]} is not "
                           f"in poses.csv ({len(extra)} are not; poses removed from a simulated "
                           "dataset must leave truth.yaml too)")
    q_cmd = ds.poses.q_rad[[row[int(p)] for p in t.pose_id]]
    T_cmd = t.T_cam_board_commanded if t.T_cam_board_commanded is not None else \
        camera_view(ds.setup, forward_kinematics(t.true_dh, q_cmd))
    return TruthInputs(t.true_dh, t.errors, t.pose_id, t.T_cam_board, T_cmd,
                       dict(t.injected_extra or {}))


@dataclass(frozen=True)
class PipelineInputs:
    """A measured dataset and what to do with it.

    Attributes
    ----------
    dataset : Dataset
        With measurements (`rmc.measure` makes them from the images).
    options : IdentifyOptions
    holdout_every : int
        See the module docstring.
    rejections : list of (pose_id, reason)
        Views the measurement rejected.
    truth : TruthInputs, optional
    title : str
    source : str
        The command (``rmc-identify``, ``rmc-calibrate``), for the exports.
    dataset_label : str
        How calibration.yaml names the dataset (a path, or ``dataset`` inside the run folder).
    record : dict
        Further entries of calibration.yaml and metrics.json from the acquisition (estimated
        intrinsics, the board phase vote, ...), plain values.
    timings_s : dict of str -> float
        Stages before the pipeline; the pipeline adds its own.
    exporter : callable, optional
        ``exporter(calibrated: DHTable) -> {file name: bytes}`` for further files in
        ``calibrated/`` (the simulator's MJCF).
    robot_name : str
    metrics_extra : dict
        Entries of metrics.json alone (about the run, not the calibration).
    settings : dict of str -> value
        The run's settings as people read them (seed, errors, noise, camera, board, pose
        source, ...), shown at the top of the report and kept in calibration.yaml.
    """

    dataset: Dataset
    options: IdentifyOptions
    holdout_every: int = 0
    rejections: list[tuple[int, str]] = field(default_factory=list)
    truth: TruthInputs | None = None
    title: str = "rmc calibration report"
    source: str = "rmc"
    dataset_label: str = ""
    record: dict = field(default_factory=dict)
    timings_s: dict[str, float] = field(default_factory=dict)
    exporter: Callable[[DHTable], dict[str, bytes]] | None = None
    robot_name: str = "robot"
    metrics_extra: dict = field(default_factory=dict)
    settings: dict = field(default_factory=dict)


@dataclass(frozen=True)
class PipelineResult:
    """What the pipeline computed (and wrote).

    Attributes
    ----------
    identification : Identification
    validation : Validation
        Against the measurements.
    truth : TruthComparison or None
    measurement_accuracy : MeasurementAccuracy or None
    calibration_ids, validation_ids : array of int
    unmeasured : list of int
    metrics : dict
        What metrics.json holds.
    warnings : list of str
        Verdicts that make the result doubtful (`verdicts`).
    """

    identification: Identification
    validation: Validation
    truth: TruthComparison | None
    measurement_accuracy: MeasurementAccuracy | None
    calibration_ids: np.ndarray
    validation_ids: np.ndarray
    unmeasured: list[int]
    metrics: dict
    warnings: list[str] = field(default_factory=list)


#: A common scale of the calibrated arm lengths beyond this (relative) is warned of: the
#: paper's Table II errors give -3.6 %, random errors of 2 mm a few tenths of a percent, a
#: board of 35 mm squares stated as 30 mm -14 %.
ARM_LENGTH_SCALE_WARN = 0.05
#: Beyond this no printed board explains the arm's length scale (a fit gone wrong).
ARM_LENGTH_SCALE_NO_PRINT = 0.5
#: Residual RMS after calibration (position mm, orientation deg) beyond any camera's noise.
RESIDUAL_WARN_MM, RESIDUAL_WARN_DEG = 10.0, 1.0


def verdicts(ident: Identification, validation: Validation) -> list[str]:
    """What makes a finished fit doubtful, one sentence each (empty when nothing does).

    * the fit stopped without converging (``max_iterations``, ``diverging``);
    * the held-out relative error is larger after calibration than before;
    * fewer than twice as many equations as identified parameters: the residual then says
      little about the noise, so σ and the validation are weak;
    * the calibrated arm lengths differ from the nominal ones by more than
      `ARM_LENGTH_SCALE_WARN` as a whole (`rmc.length_scale`): the board's stated size is the
      likelier culprit than the robot (no residual can show it); beyond
      `ARM_LENGTH_SCALE_NO_PRINT`, no board's;
    * the residual after calibration beyond `RESIDUAL_WARN_MM` or `RESIDUAL_WARN_DEG` RMS: the
      measurements do not fit the model at all.
    """
    out = []
    if ident.rms_after[0] > RESIDUAL_WARN_MM or ident.rms_after[1] > RESIDUAL_WARN_DEG:
        out.append(f"after calibration the measurements still disagree with the model by "
                   f"{ident.rms_after[0]:.4g} mm, {ident.rms_after[1]:.4g} deg RMS, far beyond "
                   "a camera's noise: measurements that do not belong to their poses (a "
                   "shifted or swapped measurements.csv), the other setup, or another unit")
    ls = length_scale(ident)
    if ls is not None and abs(ls.ppm) > ARM_LENGTH_SCALE_WARN * 1e6 and \
            abs(ls.ppm) > 5 * ls.std_ppm:
        size = (f"the calibrated arm is {abs(ls.ppm) / 1e4:.1f} % "
                f"{'longer' if ls.ppm > 0 else 'shorter'} than nominal as a whole "
                f"({', '.join(ls.names)})")
        out.append(size + (": is board.square_m the printed squares' size? Every identified "
                           "length scales with it and no residual shows it; measure the print "
                           "with a rule (docs/method.md §5.2)"
                           if abs(ls.ppm) <= ARM_LENGTH_SCALE_NO_PRINT * 1e6 else
                           ": no print of the board explains that, the fit itself is wrong"))
    if ident.stop_reason != "converged":
        out.append(f"the fit stopped on {ident.stop_reason} after {ident.iterations} "
                   "iterations: the result is not a least-squares minimum (on real data this "
                   "usually means measurements that do not belong to their poses: a shifted or "
                   "swapped measurements.csv, the other setup, or a nominal model far off)")
    vb, va = validation.validation_before, validation.validation_after
    if vb is not None and va.relative_position_mm > vb.relative_position_mm:
        out.append(f"the held-out relative error rose from {vb.relative_position_mm:.3f} mm to "
                   f"{va.relative_position_mm:.3f} mm: the calibrated model predicts poses it "
                   "did not see worse than the nominal one")
    if ident.n_rows < 2 * ident.rank:
        out.append(f"{ident.n_rows} equations for {ident.rank} identified parameters (fewer "
                   "than twice as many): little redundancy, so the noise estimate, σ and the "
                   "fit itself are weak; use more poses")
    return out


def holdout_mask(pose_id: np.ndarray, every: int, listed: list | None = None) -> np.ndarray:
    """Boolean mask of held-out poses: those listed in dataset.yaml's ``validation_pose_ids``
    and every k-th pose (k = ``every``; none when k <= 0)."""
    mask = np.zeros(len(pose_id), dtype=bool)
    if every > 0:
        mask[every - 1::every] = True
    if listed:
        mask |= np.isin(pose_id, np.asarray(listed, dtype=np.int64))
    return mask


def _paired_torques(ds: Dataset, pose_id: np.ndarray) -> np.ndarray | None:
    """poses.csv's tau1..tau7 of the measured poses (None when the dataset has none)."""
    tau = getattr(ds.poses, "tau_Nm", None)
    if tau is None:
        return None
    row = {int(p): k for k, p in enumerate(ds.poses.pose_id)}
    return np.asarray(tau)[[row[int(p)] for p in pose_id]]


def _paired_covariance(ds: Dataset, pose_id: np.ndarray) -> np.ndarray | None:
    """The measured poses' 6x6 covariances in the order of ``pose_id`` (None without), in the
    chain's convention like `Dataset.observations` (`rmc.setup.chain_covariance`)."""
    m = ds.measurements
    if m.covariance is None:
        return None
    row = [{int(p): k for k, p in enumerate(m.pose_id)}[int(p)] for p in pose_id]
    return chain_covariance(ds.setup, m.T_cam_board[row], np.asarray(m.covariance)[row])


def _corner_observations(ds: Dataset, pose_id: np.ndarray) -> CornerObservations:
    """The detected corners of the identification views (``identify.residual=pixels``)."""
    m = ds.measurements
    if m.corners is None or ds.camera is None or ds.board is None:
        raise DatasetError(f"{ds.root}: identify.residual=pixels needs the detected corners "
                           "(corners.csv beside measurements.csv, or the images), the camera and "
                           "the board of dataset.yaml")
    c = m.corners
    return CornerObservations.from_pose_ids(pose_id, c.pose_id, c.corner_id, c.uv_px,
                                            ds.board.object_points(), ds.camera, ds.setup)


def _listed_validation(ds: Dataset) -> list | None:
    listed = (ds.meta or {}).get("validation_pose_ids")
    if listed is not None and not isinstance(listed, list):
        raise DatasetError(f"{ds.root / 'dataset.yaml'}: field 'validation_pose_ids': expected "
                           "a list of pose ids")
    return listed


def measurement_accuracy(T_meas: np.ndarray, T_true: np.ndarray) -> MeasurementAccuracy:
    """Measured against true board poses, per view (mm, deg)."""
    return MeasurementAccuracy(
        np.linalg.norm(T_meas[:, :3, 3] - T_true[:, :3, 3], axis=1) * 1e3,
        np.rad2deg(np.linalg.norm(so3_log(np.swapaxes(T_true[:, :3, :3], 1, 2)
                                          @ T_meas[:, :3, :3]), axis=1)))


def run_pipeline(inp: PipelineInputs, out_dir: Path | str) -> PipelineResult:
    """Hold out, identify, validate, record, report and export into ``out_dir``."""
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    ds, options = inp.dataset, inp.options
    timings = dict(inp.timings_s)
    t0 = time.perf_counter()
    pose_id, q, T = ds.observations()  # the chain's convention (rmc.setup), either setup
    tau = _paired_torques(ds, pose_id)
    held = holdout_mask(pose_id, inp.holdout_every, _listed_validation(ds))
    n_unmeasured = len(ds.poses) - len(pose_id)
    cal, val = ~held, held
    # either setup: the weights add the joint noise to the (inverted) PnP covariances
    cov, corners = _paired_covariance(ds, pose_id), None
    # the measurement's hint when most views failed for a reason a setting explains
    hint = f"; {inp.record['measurement_hint']}" if inp.record.get("measurement_hint") else ""
    if not cal.any():  # nothing to identify from: say why before the solver sees 0 rows
        raise TooFewPosesError(
            f"{ds.root}: no calibration pose remains ({n_unmeasured} of {len(ds.poses)} views "
            f"without a measurement, {int(held.sum())} held out){hint}")
    if options.residual == "pixels":
        corners = _corner_observations(ds, pose_id[cal])
    try:
        ident = identify(ds.nominal_dh, q[cal], T[cal], options, ds.joint_limits_rad,
                         None if tau is None else tau[cal], pose_id=pose_id[cal],
                         covariance=None if cov is None else cov[cal], corners=corners)
    except TooFewPosesError as exc:
        raise TooFewPosesError(
            f"{ds.root}: {int(cal.sum())} valid calibration poses remain ({n_unmeasured} of "
            f"{len(ds.poses)} views without a measurement, {int(held.sum())} held out): "
            f"{exc}{hint}") from None
    pairing = Pairing(options.pairs)  # relative figures use the run's pairing in any mode
    tau_cal, tau_val = (None, None) if tau is None else (tau[cal], tau[val])
    calibrated = ident.calibrated_parameters  # with its joint model, if any
    validation = validate(ds.nominal_dh, calibrated, q[cal], T[cal], q[val], T[val], pairing,
                          tau_cal, tau_val)
    timings["identify + validate"] = time.perf_counter() - t0

    truth_cmp = accuracy = None
    if inp.truth is not None:
        tr = inp.truth
        # Only a simulation can tell: each model against the true robot at the commanded
        # joints, and the true robot's own error against the measurements (noise floor).
        T_cmd = chain_pose(ds.setup, tr.T_cam_board_commanded[tr.rows(pose_id[val])])
        truth_cmp = truth_comparison(ds.nominal_dh, calibrated, q[val], T_cmd, T[val],
                                     pairing, tau_val)
        m = ds.measurements
        accuracy = measurement_accuracy(m.T_cam_board, tr.T_cam_board_true[tr.rows(m.pose_id)])
    sigma = None if inp.truth is None else sigma_check(
        ident.calibrated_parameters.names, ident.error, ident.std, ident.identified,
        inp.truth.injected_errors, inp.truth.injected_extra)
    reprojection = None
    if options.residual == "pixels" and val.any():
        # where each model puts the held-out views' corners (px): the pixel fit's own units
        reprojection = held_out_reprojection(
            ds.nominal_dh, calibrated, q[val], _corner_observations(ds, pose_id[val]), tau_val,
            None if inp.truth is None else T_cmd)

    warnings = verdicts(ident, validation)
    t = time.perf_counter()
    unmeasured = ds.unmeasured()
    rejected = [{"pose_id": int(p), "reason": r} for p, r in inp.rejections]
    extra = {"dataset": inp.dataset_label or str(ds.root), "unmeasured_poses": unmeasured,
             "rejected_views": rejected,
             "calibration_pose_ids": [int(p) for p in pose_id[cal]],
             "validation_pose_ids": [int(p) for p in pose_id[val]],
             "warnings": warnings}
    if ds.setup != DEFAULT_SETUP:  # eye-in-hand: the tables are in the board frame
        extra["setup"] = ds.setup
    if inp.settings:
        extra["settings"] = dict(inp.settings)
    corner_summary = None if ds.measurements.corner_counts is None else \
        ds.measurements.corner_counts.summary(ds.measurements.pose_id)
    extra.update(corner_summary or {})  # corners_detected, _used, _left_out, _left_out_views
    extra.update(inp.record)
    if inp.truth is not None:
        extra["injected_errors"] = {n: float(v) for n, v in zip(PARAMETER_NAMES,
                                                                 inp.truth.injected_errors)}
        if inp.truth.injected_extra:
            extra["injected_extra"] = dict(inp.truth.injected_extra)
    if truth_cmp is not None:
        extra["validation_against_truth"] = truth_cmp.as_dict()
    if reprojection is not None:
        extra["held_out_reprojection_rms_px"] = reprojection.as_dict()
    if sigma is not None:
        extra["sigma_check"] = sigma.as_dict()
    if accuracy is not None:
        extra["measurement_accuracy"] = accuracy.as_dict()
    write_calibration(out / "calibration.yaml", ident, validation, extra)
    timings["write calibration.yaml"] = time.perf_counter() - t

    t = time.perf_counter()
    write_report(out, ReportInputs(
        ident, validation, q[cal], T[cal],
        injected=None if inp.truth is None else inp.truth.injected_errors,
        truth=truth_cmp, measurement_accuracy=accuracy, rejections=list(inp.rejections),
        timings_s=timings, title=inp.title,
        injected_extra=None if inp.truth is None else (inp.truth.injected_extra or None),
        settings=dict(inp.settings), warnings=warnings,
        estimated_camera=inp.record.get("estimated_camera"),
        board_phase=inp.record.get("board_phase"),
        dataset_camera=None if ds.camera is None else camera_to_yaml(ds.camera),
        tau_cal_Nm=tau_cal, reference_frame=_FRAMES[ds.setup][0],
        corners_left_out=corner_summary, reprojection=reprojection, sigma=sigma),
        options.sv_floor)
    timings["report (markdown, html, figures)"] = time.perf_counter() - t

    t = time.perf_counter()
    cal_dir = out / "calibrated"
    dh_extra = {"mode": ident.mode, "source": inp.source}
    if ds.setup != DEFAULT_SETUP:
        dh_extra["setup"] = ds.setup
    if ident.calibrated_parameters.has("joint"):
        p = ident.calibrated_parameters
        dh_extra["joint_model"] = {n: float(v) for n, v in
                                   zip(p.blocks[1].names, p.block("joint"))}
        # a removed joint term stays at its nominal 0; say so rather than let 0 look measured
        dh_extra["joint_model_unidentified"] = [n for n in ident.unidentified
                                                if n in p.blocks[1].names]
    write_dh_yaml(cal_dir / "dh.yaml", ident.calibrated, ds.joint_limits_rad, dh_extra)
    write_urdf(cal_dir / "robot.urdf", ident.calibrated, ds.joint_limits_rad,
               f"{inp.robot_name}_calibrated", _FRAMES[ds.setup])
    if inp.exporter is not None:
        for name, content in inp.exporter(ident.calibrated).items():
            atomic_write_bytes(cal_dir / name, content)
    timings["export calibrated robot"] = time.perf_counter() - t
    timings["total"] = sum(v for k, v in timings.items() if k != "total")

    metrics = {
        "mode": ident.mode, "pairs": ident.pairs, "seed": options.seed, "rank": ident.rank,
        "condition_number": ident.condition_number,
        "condition_number_scaled": ident.condition_number_scaled,
        "condition_number_mm_deg": ident.condition_number_mm_deg,
        "residual": ident.residual, "weighting": ident.weighting,
        "outlier_views": [o.as_dict() for o in ident.outlier_views],
        "converged": ident.converged, "iterations": ident.iterations,
        "n_calibration": int(cal.sum()), "n_validation": int(val.sum()),
        "n_rejected": len(inp.rejections),
        "validation": validation.as_dict(),
        "validation_against_truth": None if truth_cmp is None else truth_cmp.as_dict(),
        "measurement_accuracy": None if accuracy is None else accuracy.as_dict(),
        "held_out_reprojection_rms_px": None if reprojection is None else reprojection.as_dict(),
        "sigma_check": None if sigma is None else sigma.as_dict(),
        "arm_length_scale": None if (ls := length_scale(
            ident, None if inp.truth is None else inp.truth.injected_errors)) is None
        else ls.as_dict(),
        "timings_s": timings,
        "warnings": warnings,
    }
    if ds.setup != DEFAULT_SETUP:
        metrics["setup"] = ds.setup
    metrics.update(corner_summary or {})
    metrics.update({k: v for k, v in inp.record.items() if k not in metrics})
    metrics.update(inp.metrics_extra)
    atomic_write_text(out / "metrics.json", json.dumps(metrics, indent=2) + "\n")
    return PipelineResult(ident, validation, truth_cmp, accuracy, pose_id[cal], pose_id[val],
                          unmeasured, metrics, warnings)


__all__ = ["TruthInputs", "PipelineInputs", "PipelineResult", "holdout_mask", "run_pipeline",
           "truth_from_dataset", "measurement_accuracy", "verdicts"]
