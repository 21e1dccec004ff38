"""The data contract (the README's "The dataset format"): a dataset folder, read with
validation, written atomically.

::

    dataset.yaml       nominal_dh (9x4), joint_limits (7x2), camera, board,
                       setup: eye_to_hand (default) | eye_in_hand (`rmc.setup`)
    poses.csv          pose_id,q1..q7[,image][,tau1..tau7]    (rad; N m)
    images/            one PNG per pose                        (optional)
    measurements.csv   pose_id,tx,ty,tz,rx,ry,rz[,reproj_rms_px][,cov_tx_tx,...,cov_rz_rz]
                       [,corners_detected,corners_used,left_out_foreign_pixels,
                       left_out_off_plane,left_out_off_pose]
                       (m, rotation vector; the 21 upper-triangle entries of each pose's 6x6
                       covariance in the order tx,ty,tz,rx,ry,rz: m^2, m rad, rad^2; the
                       corners each view's detector found, its pose used, and left out by
                       reason: `CornerCounts`)
    corners.csv        pose_id,corner_id,u_px,v_px   the corners each measured view gave
                       (optional; corner ids of the target, `rmc.targets`)
    truth.yaml         simulated datasets only

Every problem is a `DatasetError` whose message names the file and the line or field. Values
that only other units explain (a board square of a metre, a board kilometres away, angles
beyond a turn) are refused with the unit they look like (millimetres? degrees?).
"""

from __future__ import annotations

import csv
import difflib
import io
import math
import os
import tempfile
from collections.abc import Mapping
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import yaml

from .camera import DISTORTION_MODELS, CameraIntrinsics
from .dh import N_JOINTS, N_ROWS, PARAMETER_NAMES, DHTable, dh_link
from .exceptions import DatasetError
from .geometry import pose_from_vector, pose_vector
from .setup import DEFAULT_SETUP, SETUPS, chain_pose
from .targets import Target, target_from_mapping

POSE_COLUMNS = ("pose_id",) + tuple(f"q{k}" for k in range(1, N_JOINTS + 1))
#: Optional joint torques at rest (N m): all seven or none.
TAU_COLUMNS = tuple(f"tau{k}" for k in range(1, N_JOINTS + 1))
MEASUREMENT_COLUMNS = ("pose_id", "tx", "ty", "tz", "rx", "ry", "rz")
_POSE_PARAMS = MEASUREMENT_COLUMNS[1:]
# upper triangle, row by row: cov_tx_tx, cov_tx_ty, ..., cov_rz_rz
COVARIANCE_COLUMNS = tuple(f"cov_{a}_{b}" for i, a in enumerate(_POSE_PARAMS)
                           for b in _POSE_PARAMS[i:])
CORNER_COLUMNS = ("pose_id", "corner_id", "u_px", "v_px")
#: Why a corner the detector found in a measured view is not among those its pose used:
#: ``foreign_pixels`` (ChArUco: the edge fit and the clean window both touched pixels that are
#: not the board: the arm, glare, the plate's edge), ``off_plane`` (ChArUco: a fit free of
#: foreign pixels, but off the view's plane), ``off_pose`` (off the robust PnP refit:
#: `rmc.measure.pose`), ``glare`` (under a highlight, saturated around the junction or put
#: less certainly than 0.03 px: `rmc.measure.detect.fit_junctions`). The keys of
#: calibration.yaml's ``corners_left_out``.
LEFT_OUT_REASONS = ("foreign_pixels", "off_plane", "off_pose", "glare")
#: Optional per-view corner counts of measurements.csv: all of them or none.
CORNER_COUNT_COLUMNS = ("corners_detected", "corners_used") + tuple(
    f"left_out_{r}" for r in LEFT_OUT_REASONS)
#: Count columns added after the first ones: a file written before them reads them as zeros.
LATER_COUNT_COLUMNS = ("left_out_glare",)
FILES = ("dataset.yaml", "poses.csv", "measurements.csv", "corners.csv", "truth.yaml")
#: Plausibility limits that catch a file written in other units: a board square of a metre or
#: more (mm?), a board farther than this from the camera (mm?), a rotation vector of more than
#: a full turn (degrees?).
MAX_SQUARE_M = 1.0
MAX_BOARD_DISTANCE_M = 50.0
MAX_ROTATION_VECTOR_RAD = 2 * np.pi
#: Joint limits beyond two turns, DH angles beyond a turn: degrees, not rad; a DH length
#: beyond the farthest board (the base row holds the camera's distance): millimetres.
MAX_JOINT_LIMIT_RAD = 4 * np.pi
MAX_DH_ANGLE_RAD = 2 * np.pi + 1e-9
MAX_DH_LENGTH_M = MAX_BOARD_DISTANCE_M
#: dataset.yaml's keys that rmc reads (others are informative, kept in ``Dataset.meta``), and
#: those of its ``camera``.
DATASET_KEYS = ("nominal_dh", "joint_limits", "camera", "board", "setup", "validation_pose_ids")
CAMERA_KEYS = ("width", "height", "K", "dist", "distortion_model")


# ----------------------------------------------------------------------------- dataclasses
@dataclass(frozen=True)
class Poses:
    """Commanded joint angles, in the order the robot visited them.

    Attributes
    ----------
    pose_id : array of int, shape (n,)
    q_rad : array, shape (n, 7)
    image : tuple of str or None
        Path of each view under the dataset folder (``images/...``), or None.
    tau_Nm : array, shape (n, 7), or None
        Joint torques at rest (``tau1..tau7``): what the controller reports or its gravity
        model computes, the torque each joint applies to hold the arm (N m); None when
        poses.csv has no torque columns.
    """

    pose_id: np.ndarray
    q_rad: np.ndarray
    image: tuple[str, ...] | None = None
    tau_Nm: np.ndarray | None = None

    def __len__(self) -> int:
        return int(self.pose_id.size)


@dataclass(frozen=True)
class Corners:
    """The raw observations behind measurements: the corners each view gave (corners.csv).

    Attributes
    ----------
    pose_id : array of int, shape (k,)
    corner_id : array of int, shape (k,)
        The target's corner ids (`rmc.targets`: object points by id).
    uv_px : array, shape (k, 2)
        Pixel coordinates (OpenCV: centre of the top-left pixel at (0, 0)).
    """

    pose_id: np.ndarray
    corner_id: np.ndarray
    uv_px: np.ndarray

    def __len__(self) -> int:
        return int(self.pose_id.size)

    def of_pose(self, pose_id: int) -> tuple[np.ndarray, np.ndarray]:
        """``(corner_id (j,), uv_px (j, 2))`` of one view."""
        sel = self.pose_id == int(pose_id)
        return self.corner_id[sel], self.uv_px[sel]

    @classmethod
    def from_views(cls, pose_id, corner_ids, uv_px) -> Corners:
        """From per-view lists: ``corner_ids[i]`` (j_i,), ``uv_px[i]`` (j_i, 2)."""
        counts = [len(c) for c in corner_ids]
        return cls(np.repeat(np.asarray(pose_id, dtype=np.int64), counts),
                   np.concatenate([np.asarray(c, dtype=np.int64) for c in corner_ids]
                                  or [np.zeros(0, np.int64)]),
                   np.concatenate([np.asarray(u, dtype=float).reshape(-1, 2) for u in uv_px]
                                  or [np.zeros((0, 2))]))


@dataclass(frozen=True)
class CornerCounts:
    """Per measured view: the corners its detector found, those its pose used, and those left
    out by reason (the ``corners_detected,corners_used,left_out_*`` columns of
    measurements.csv). Corners the detector never found (hidden, outside the frame) are not
    counted: ``board.n_corners - detected`` of them.

    Attributes
    ----------
    detected : array of int, shape (m,)
    used : array of int, shape (m,)
        The corners in corners.csv and in the view's pose.
    left_out : array of int, shape (m, 3)
        By reason, in the order of `LEFT_OUT_REASONS`; ``detected == used +
        left_out.sum(axis=1)``.
    """

    detected: np.ndarray
    used: np.ndarray
    left_out: np.ndarray

    def __len__(self) -> int:
        return int(self.detected.size)

    @classmethod
    def stack(cls, detected, used, left_out) -> CornerCounts:
        """From per-view values: ``detected`` (m,), ``used`` (m,), ``left_out`` (m, 3)."""
        return cls(np.asarray(detected, dtype=np.int64).reshape(-1),
                   np.asarray(used, dtype=np.int64).reshape(-1),
                   np.asarray(left_out, dtype=np.int64).reshape(-1, len(LEFT_OUT_REASONS)))

    def select(self, rows) -> CornerCounts:
        """The views ``rows`` (an index or boolean mask over the m views)."""
        return CornerCounts(self.detected[rows], self.used[rows], self.left_out[rows])

    def summary(self, pose_id: np.ndarray, most: int = 5) -> dict:
        """For calibration.yaml, metrics.json and the report (plain values).

        Returns
        -------
        dict
            ``corners_detected``, ``corners_used`` (totals over the views),
            ``corners_left_out`` (``{reason: total}`` over `LEFT_OUT_REASONS`) and
            ``corners_left_out_views``: the ``most`` views with the largest share of their
            detected corners left out (any left out at all), each ``{pose_id, detected,
            used, left_out: {reason: count}}``.
        """
        n_out = self.left_out.sum(axis=1)
        share = n_out / np.maximum(self.detected, 1)
        order = [k for k in np.lexsort((-n_out, -share)) if n_out[k] > 0][:most]
        return {
            "corners_detected": int(self.detected.sum()),
            "corners_used": int(self.used.sum()),
            "corners_left_out": {r: int(v) for r, v in
                                 zip(LEFT_OUT_REASONS, self.left_out.sum(axis=0))},
            "corners_left_out_views": [
                {"pose_id": int(pose_id[k]), "detected": int(self.detected[k]),
                 "used": int(self.used[k]),
                 "left_out": {r: int(v) for r, v in zip(LEFT_OUT_REASONS, self.left_out[k])
                              if v}} for k in order]}


def corners_line(summary: dict) -> str:
    """One line of `CornerCounts.summary` for a command's printout."""
    out = summary["corners_left_out"]
    total = sum(out.values())
    line = (f"corners: {summary['corners_detected']} detected, {summary['corners_used']} used, "
            f"{total} left out")
    if total:
        line += " (" + ", ".join(f"{r} {v}" for r, v in out.items() if v) + ")"
        worst = summary["corners_left_out_views"][0]
        line += (f"; most in view {worst['pose_id']}: {worst['detected'] - worst['used']} of "
                 f"{worst['detected']}")
    return line


@dataclass(frozen=True)
class Measurements:
    """Measured board poses in the camera frame.

    Attributes
    ----------
    pose_id : array of int, shape (m,)
    T_cam_board : array, shape (m, 4, 4)
    reproj_rms_px : array, shape (m,) or None
    corners : Corners or None
        The corners the views gave (corners.csv).
    covariance : array, shape (m, 6, 6) or None
        Per pose, the covariance of ``[tx, ty, tz, rx, ry, rz]`` (the columns of
        measurements.csv: m and rotation vector, rad), m^2, m rad, rad^2.
    corner_counts : CornerCounts or None
        Per pose, the corners detected, used and left out by reason (None: not recorded,
        e.g. a measurements.csv without those columns).
    """

    pose_id: np.ndarray
    T_cam_board: np.ndarray
    reproj_rms_px: np.ndarray | None = None
    corners: Corners | None = None
    covariance: np.ndarray | None = None
    corner_counts: CornerCounts | None = None

    def __len__(self) -> int:
        return int(self.pose_id.size)


@dataclass(frozen=True)
class Dataset:
    """A dataset folder, read and validated.

    ``setup`` (dataset.yaml, default ``eye_to_hand``) says which frame ``nominal_dh`` is
    written in and what its chain ends at (`rmc.setup`); `observations` gives the measurements
    in the chain's convention.
    """

    root: Path
    nominal_dh: DHTable
    joint_limits_rad: np.ndarray
    poses: Poses
    camera: CameraIntrinsics | None = None
    board: Target | None = None
    measurements: Measurements | None = None
    meta: dict | None = None
    setup: str = DEFAULT_SETUP

    def paired(self) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Poses that have a measurement, in the order of poses.csv.

        Returns
        -------
        pose_id : array of int, shape (k,)
        q_rad : array, shape (k, 7)
        T_cam_board : array, shape (k, 4, 4)
        """
        if self.measurements is None:
            raise DatasetError(f"{self.root / 'measurements.csv'}: no measurements")
        row_of = {int(p): k for k, p in enumerate(self.measurements.pose_id)}
        sel = [k for k, p in enumerate(self.poses.pose_id) if int(p) in row_of]
        rows = [row_of[int(self.poses.pose_id[k])] for k in sel]
        return (self.poses.pose_id[sel], self.poses.q_rad[sel],
                self.measurements.T_cam_board[rows])

    def observations(self) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """`paired` with the measurements as the chain sees them: the one place where a
        measurement enters the identification (`rmc.setup.chain_pose`).

        Returns
        -------
        pose_id : array of int, shape (k,)
        q_rad : array, shape (k, 7)
        T_ref_end : array, shape (k, 4, 4)
            The board in the camera frame (eye-to-hand) or the camera in the board frame
            (eye-in-hand, the inverse of the PnP pose).
        """
        pose_id, q, T_cam_board = self.paired()
        return pose_id, q, chain_pose(self.setup, T_cam_board)

    def unmeasured(self) -> list[int]:
        """pose_ids of poses without a measurement (rejected or missing views)."""
        have = set() if self.measurements is None else {int(p) for p in self.measurements.pose_id}
        return [int(p) for p in self.poses.pose_id if int(p) not in have]


@dataclass(frozen=True)
class Truth:
    """Ground truth of a simulated dataset (truth.yaml).

    Attributes
    ----------
    true_dh : DHTable
    errors : array, shape (36,)
        Injected ``true - nominal`` per parameter, m and rad.
    noise : dict
        The noise settings used (plain values).
    pose_id : array of int, shape (n,)
    q_actual_rad : array, shape (n, 7)
        Joint angles the simulated robot really reached.
    T_cam_board : array, shape (n, 4, 4)
        True board poses.
    T_cam_board_commanded : array, shape (n, 4, 4), optional
        The true robot's board pose at the commanded joints without joint noise (per pose
        ``T_cam_board_commanded``); absent: the true DH table's forward kinematics gives it.
    injected_extra : dict of str -> float, optional
        Injected parameters beyond the DH table (``injected_extra``), by name.
    tau_g_Nm : array, shape (n, 7), or None
        Joint torques holding the true robot at ``q_actual_rad`` (per pose ``tau_g``; the
        link angles are also written as ``q_link``), N m.
    """

    true_dh: DHTable
    errors: np.ndarray
    noise: dict
    pose_id: np.ndarray
    q_actual_rad: np.ndarray
    T_cam_board: np.ndarray
    T_cam_board_commanded: np.ndarray | None = None
    injected_extra: dict | None = None
    tau_g_Nm: np.ndarray | None = None


# ----------------------------------------------------------------------------- atomic writes
def _umask() -> int:
    """The process's umask, read without changing it where Linux allows (/proc)."""
    try:
        for line in Path("/proc/self/status").read_text().splitlines():
            if line.startswith("Umask:"):
                return int(line.split()[1], 8)
    except OSError:
        pass
    mask = os.umask(0o022)
    os.umask(mask)
    return mask


def atomic_write_bytes(path: Path | str, data: bytes) -> None:
    """Write a file so that readers never see it half-written (temp file + rename)."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=f".{path.name}.", suffix=".tmp")
    try:
        os.fchmod(fd, 0o666 & ~_umask())  # mkstemp makes 0600; a plain open() would not
        with os.fdopen(fd, "wb") as f:
            f.write(data)
            f.flush()
            os.fsync(f.fileno())
        os.replace(tmp, path)
    except BaseException:
        Path(tmp).unlink(missing_ok=True)
        raise


def atomic_write_text(path: Path | str, text: str) -> None:
    atomic_write_bytes(path, text.encode("utf-8"))


def yaml_text(data: Any) -> str:
    """``data`` as the YAML text `write_yaml` writes."""
    return yaml.safe_dump(data, sort_keys=False, default_flow_style=None, width=100)


def write_yaml(path: Path | str, data: Any) -> None:
    atomic_write_text(path, yaml_text(data))


# ----------------------------------------------------------------------------- parsing helpers
def read_user_text(path: Path, encoding: str = "utf-8") -> str:
    """A file a user wrote, as text; not UTF-8: `DatasetError` naming the line and byte."""
    data = Path(path).read_bytes()
    try:
        return data.decode(encoding)
    except UnicodeDecodeError as exc:
        line = data.count(b"\n", 0, exc.start) + 1
        raise DatasetError(f"{path}: line {line}: not UTF-8 text (byte 0x{data[exc.start]:02x}); "
                           "save the file as UTF-8") from None


class _UniqueKeyLoader(yaml.SafeLoader):
    """YAML's safe loader that refuses a key given twice in one mapping (the last would win
    without a word)."""

    def construct_mapping(self, node, deep=False):
        seen = set()
        for key_node, _ in node.value:
            if key_node.tag == "tag:yaml.org,2002:merge":  # ``<<: *base``: merged, not a key
                continue
            key = self.construct_object(key_node, deep=deep)
            try:
                repeated = key in seen
            except TypeError:  # a list or mapping as a key: the base loader says so
                break
            if repeated:
                raise yaml.constructor.ConstructorError(
                    None, None, f"key '{key}' appears twice", key_node.start_mark)
            seen.add(key)
        return super().construct_mapping(node, deep)


def _load_yaml(path: Path) -> dict:
    if not path.is_file():
        raise DatasetError(f"{path}: file not found")
    try:
        data = yaml.load(read_user_text(path), Loader=_UniqueKeyLoader)
    except yaml.constructor.ConstructorError as exc:
        mark = getattr(exc, "problem_mark", None)
        where = f"line {mark.line + 1}: " if mark is not None else ""
        raise DatasetError(f"{path}: {where}{exc.problem}") from None
    except yaml.YAMLError as exc:
        mark = getattr(exc, "problem_mark", None)
        where = f"line {mark.line + 1}: " if mark is not None else ""
        raise DatasetError(f"{path}: {where}not valid YAML") from None
    if not isinstance(data, dict):
        raise DatasetError(f"{path}: expected a mapping of keys at the top level")
    return data


def _matrix(path: Path, field: str, value: Any, shape: tuple[int, int], what: str) -> np.ndarray:
    if value is None:
        raise DatasetError(f"{path}: field '{field}' is missing (expected {what})")
    try:
        arr = np.array(value, dtype=float)
    except (TypeError, ValueError):
        raise DatasetError(f"{path}: field '{field}': expected {what} of numbers") from None
    if arr.shape != shape:
        raise DatasetError(f"{path}: field '{field}': expected {what}, got shape "
                           f"{'x'.join(map(str, arr.shape)) or 'scalar'}")
    if not np.all(np.isfinite(arr)):
        r, c = np.argwhere(~np.isfinite(arr))[0]
        raise DatasetError(f"{path}: field '{field}' [{r}][{c}] is not a finite number")
    return arr


def _number(path: Path, field: str, value: Any, kind=float, positive: bool = True):
    if isinstance(value, bool) or value is None:
        raise DatasetError(f"{path}: field '{field}': expected a number, got {value!r}")
    try:
        x = kind(value)
    except (TypeError, ValueError):
        raise DatasetError(f"{path}: field '{field}': expected a number, got {value!r}") from None
    if kind is int and x != value:
        raise DatasetError(f"{path}: field '{field}': expected an integer, got {value!r}")
    if not math.isfinite(x) or (positive and x <= 0):
        raise DatasetError(f"{path}: field '{field}': expected a positive number, got {value!r}")
    return x


def _read_csv(path: Path, required: tuple[str, ...], optional: tuple[str, ...] = (),
              known: tuple[str, ...] = ()) -> tuple[list[str], list[tuple[int, list[str]]]]:
    """Header and (line number, fields) of a CSV file, checked for shape. A column that is
    none of ``required`` and ``known`` (every optional column the reader reads) but nearly
    spells one that is absent (``reproj_rms`` for ``reproj_rms_px``) is refused: its values
    would be ignored without a word. Other extra columns are the user's and stay unread."""
    if not path.is_file():
        raise DatasetError(f"{path}: file not found")
    text = read_user_text(path, "utf-8-sig")
    reader = csv.reader(io.StringIO(text))
    try:
        header = [h.strip() for h in next(reader)]
    except StopIteration:
        raise DatasetError(f"{path}: empty file (expected a header {','.join(required)})") from None
    missing = [c for c in required if c not in header]
    if missing:
        sep = next((s for s in (";", "\t", " ") if len(header) == 1 and s in header[0].strip()),
                   None)  # a spreadsheet's export in another locale
        hint = f"; the header is separated by {sep!r}, rmc reads commas" if sep else ""
        if header and header[0].startswith("#"):
            hint = "; the first line is a comment, which rmc does not read: start with the header"
        raise DatasetError(f"{path}: line 1: missing column '{missing[0]}' "
                           f"(expected {','.join(required)}{',' if optional else ''}"
                           f"{'['+','.join(optional)+']' if optional else ''}{hint})")
    dup = {h for h in header if header.count(h) > 1}
    if dup:
        raise DatasetError(f"{path}: line 1: column '{sorted(dup)[0]}' appears twice")
    readable = [c for c in required + known if c not in header]
    for h in header:
        if h in required or h in known:
            continue
        near = difflib.get_close_matches(h, readable, n=1, cutoff=0.85)
        if near:
            raise DatasetError(f"{path}: line 1: column '{h}' is not one rmc reads; did you "
                               f"mean '{near[0]}'?")
    rows = []
    for fields in reader:
        line = reader.line_num
        if not fields or all(not f.strip() for f in fields):
            continue
        if len(fields) != len(header):
            raise DatasetError(f"{path}: line {line}: {len(fields)} fields, expected "
                               f"{len(header)} ({','.join(header)})")
        rows.append((line, [f.strip() for f in fields]))
    if not rows:
        raise DatasetError(f"{path}: no data rows")
    return header, rows


def _float_field(path: Path, line: int, column: str, text: str) -> float:
    try:
        x = float(text)
    except ValueError:
        raise DatasetError(f"{path}: line {line}: field '{column}': expected a number, "
                           f"got {text!r}") from None
    if not math.isfinite(x):
        raise DatasetError(f"{path}: line {line}: field '{column}': expected a finite number, "
                           f"got {text!r}")
    return x


def _pose_ids(path: Path, rows: list[tuple[int, list[str]]], col: int) -> np.ndarray:
    ids, seen = [], {}
    for line, fields in rows:
        try:
            pid = int(fields[col])
        except ValueError:
            raise DatasetError(f"{path}: line {line}: field 'pose_id': expected an integer, "
                               f"got {fields[col]!r}") from None
        if pid in seen:
            raise DatasetError(f"{path}: line {line}: pose_id {pid} repeats line {seen[pid]}")
        seen[pid] = line
        ids.append(pid)
    return np.array(ids, dtype=np.int64)


def _numeric_block(path: Path, header: list[str], rows: list[tuple[int, list[str]]],
                   columns: tuple[str, ...]) -> np.ndarray:
    idx = [header.index(c) for c in columns]
    return np.array([[_float_field(path, line, c, fields[i]) for c, i in zip(columns, idx)]
                     for line, fields in rows])


# ----------------------------------------------------------------------------- readers
def read_poses(path: Path, joint_limits_rad: np.ndarray | None = None) -> Poses:
    """poses.csv; with ``joint_limits_rad`` (7x2, rad) every angle must lie within them."""
    header, rows = _read_csv(path, POSE_COLUMNS, ("image",) + TAU_COLUMNS,
                             ("image",) + TAU_COLUMNS)
    pose_id = _pose_ids(path, rows, header.index("pose_id"))
    q = _numeric_block(path, header, rows, POSE_COLUMNS[1:])
    if joint_limits_rad is not None:
        check_joint_limits(path, [line for line, _ in rows], q, joint_limits_rad)
    image = None
    if "image" in header:
        k = header.index("image")
        image = tuple(fields[k] for _, fields in rows)
        for line, fields in rows:
            img = fields[k]
            if not img or Path(img).is_absolute() or ".." in Path(img).parts:
                raise DatasetError(f"{path}: line {line}: field 'image': expected a path under "
                                   f"the dataset folder (images/...), got {img!r}")
    tau = None
    if any(c in header for c in TAU_COLUMNS):
        missing = [c for c in TAU_COLUMNS if c not in header]
        if missing:
            raise DatasetError(f"{path}: line 1: missing column '{missing[0]}' (torques are "
                               f"all of {','.join(TAU_COLUMNS)} or none)")
        tau = _numeric_block(path, header, rows, TAU_COLUMNS)
    return Poses(pose_id, q, image, tau)


def check_joint_limits(path: Path, lines: list[int], q_rad: np.ndarray,
                       joint_limits_rad: np.ndarray, tol_rad: float = 1e-6) -> None:
    """Refuse joint angles outside the limits, naming the file, line and joint.

    Parameters
    ----------
    path : Path
        The file the angles came from (for the message).
    lines : list of int, length n
        Line number of each row.
    q_rad : array, shape (n, 7)
    joint_limits_rad : array, shape (7, 2)
        [lower, upper] per joint.
    tol_rad : float
        Slack for angles written at the limit and rounded.

    Raises
    ------
    DatasetError
        At the first angle outside; "degrees?" when some exceed a full turn and all would
        fit as degrees.
    """
    lim = np.asarray(joint_limits_rad, float)
    q = np.asarray(q_rad, float)
    bad = (q < lim[:, 0] - tol_rad) | (q > lim[:, 1] + tol_rad)
    if not bad.any():
        return
    i, j = (int(k) for k in np.argwhere(bad)[0])
    as_deg = np.deg2rad(q)
    hint = ""
    # angles beyond a full turn are no joint angles in rad; if all fit as degrees, say so
    if np.abs(q).max() > 2 * np.pi and \
            np.all((as_deg >= lim[:, 0] - tol_rad) & (as_deg <= lim[:, 1] + tol_rad)):
        hint = " (degrees? the angles are in rad, and in degrees they would all fit)"
    raise DatasetError(f"{path}: line {lines[i]}: q{j + 1} = {q[i, j]:.6g} rad is outside the "
                       f"joint limits [{lim[j, 0]:.4g}, {lim[j, 1]:.4g}] rad "
                       f"({int(bad.sum())} angles outside){hint}")


def camera_matrix_problem(K: np.ndarray) -> str | None:
    """What is wrong with a camera matrix, or None: OpenCV's ``[[fx, s, cx], [0, fy, cy],
    [0, 0, 1]]`` with ``fx, fy > 0`` (px)."""
    K = np.asarray(K, dtype=float)
    if K.shape != (3, 3) or not np.all(np.isfinite(K)):
        return "expected a 3x3 list of finite numbers"
    if not (K[0, 0] > 0 and K[1, 1] > 0):
        return f"expected fx = K[0][0] and fy = K[1][1] > 0 px, got {K[0, 0]:g} and {K[1, 1]:g}"
    if K[1, 0] != 0 or np.any(K[2] != (0.0, 0.0, 1.0)):
        return (f"expected [[fx, s, cx], [0, fy, cy], [0, 0, 1]], got rows 2-3 "
                f"{K[1].tolist()}, {K[2].tolist()}")
    return None


def _check_units(path: Path, nominal: np.ndarray, limits: np.ndarray) -> None:
    """Refuse DH angles (columns theta, alpha) beyond a turn and joint limits beyond two turns
    (numbers only degrees explain), and lengths only millimetres explain: a ``d`` or ``a`` of
    rows 2..n beyond `MAX_DH_LENGTH_M`, or rows b and 1 putting the base farther than that.

    Rows b and 1 are not bounded one by one: their ``d`` come from the common normal of the
    camera's axis and joint 1 and grow without bound as the two turn parallel (a ceiling
    camera looking straight down: b.d of 100 m and more, 1.d nearly the opposite), while the
    base they put stays where it is."""
    lengths = nominal[2:, [1, 2]]
    if np.any(np.abs(lengths) > MAX_DH_LENGTH_M):
        r, c = (int(k) for k in np.argwhere(np.abs(lengths) > MAX_DH_LENGTH_M)[0])
        raise DatasetError(f"{path}: field 'nominal_dh' [{r + 2}][{1 + c}]: {('d', 'a')[c]} = "
                           f"{lengths[r, c]:g} m (millimetres? the lengths are in m)")
    # the origin of frame 1 at q1 = 0: where rows b and 1 put the arm's base
    v = nominal
    base = (dh_link(v[0, 0], v[0, 1], v[0, 2], v[0, 3])
            @ dh_link(v[1, 0], v[1, 1], v[1, 2], v[1, 3]))[:3, 3]
    if np.linalg.norm(base) > MAX_DH_LENGTH_M:
        raise DatasetError(f"{path}: field 'nominal_dh' rows 0-1 put the arm "
                           f"{np.linalg.norm(base):.6g} m from the reference frame "
                           "(millimetres? the lengths are in m)")
    angles = nominal[:, [0, 3]]
    if np.any(np.abs(angles) > MAX_DH_ANGLE_RAD):
        r, c = (int(k) for k in np.argwhere(np.abs(angles) > MAX_DH_ANGLE_RAD)[0])
        raise DatasetError(f"{path}: field 'nominal_dh' [{r}][{3 * c}]: "
                           f"{('theta', 'alpha')[c]} = {angles[r, c]:g} rad is more than a turn "
                           "(degrees? the angles are in rad)")
    if np.any(np.abs(limits) > MAX_JOINT_LIMIT_RAD):
        j, c = (int(k) for k in np.argwhere(np.abs(limits) > MAX_JOINT_LIMIT_RAD)[0])
        raise DatasetError(f"{path}: field 'joint_limits' [{j}][{c}]: {limits[j, c]:g} rad is "
                           "more than two turns (degrees? the limits are in rad)")


def _check_key_names(path: Path, meta: dict) -> None:
    """A top-level key that is not one rmc reads but nearly spells one (``validation_pose_id``,
    ``setups``) is a typo that would silently drop the value."""
    for key in meta:
        if key in DATASET_KEYS or not isinstance(key, str):
            continue
        near = difflib.get_close_matches(key, DATASET_KEYS, n=1, cutoff=0.8)
        if near:
            raise DatasetError(f"{path}: field '{key}': not a dataset key; did you mean "
                               f"'{near[0]}'?")


def _check_validation_ids(path: Path, listed: Any, pose_id: np.ndarray) -> None:
    """dataset.yaml's optional ``validation_pose_ids``: a list of pose ids of poses.csv."""
    if listed is None:
        return
    if not isinstance(listed, list) or any(isinstance(p, bool) or not isinstance(p, int)
                                           for p in listed):
        raise DatasetError(f"{path}: field 'validation_pose_ids': expected a list of pose ids "
                           f"(integers), got {listed!r}")
    have = {int(p) for p in pose_id}
    missing = [p for p in listed if p not in have]
    if missing:
        raise DatasetError(f"{path}: field 'validation_pose_ids': pose_id {missing[0]} is not in "
                           f"poses.csv ({len(missing)} of {len(listed)} listed are not)")


def _check_pose_units(path: Path, lines: list[int], x: np.ndarray) -> None:
    """Refuse board poses (rows ``tx,ty,tz,rx,ry,rz``, m and rad) that only other units
    explain: a board farther than `MAX_BOARD_DISTANCE_M`, a rotation beyond a full turn; and
    a board at or behind the camera's plane (``tz <= 0``: no camera sees it there; the camera
    in the board frame, the inverse, puts it there)."""
    behind = x[:, 2] <= 0
    if np.any(behind):
        k = int(np.argmax(behind))
        raise DatasetError(f"{path}: line {lines[k]}: field 'tz': {x[k, 2]:.6g} m puts the board "
                           f"at or behind the camera ({int(behind.sum())} of {len(x)} rows); "
                           "measurements.csv holds the board in the camera frame (the camera "
                           "in the board frame instead?)")
    dist = np.linalg.norm(x[:, :3], axis=1)
    if np.any(dist > MAX_BOARD_DISTANCE_M):
        k = int(np.argmax(dist > MAX_BOARD_DISTANCE_M))
        raise DatasetError(f"{path}: line {lines[k]}: fields 'tx,ty,tz': the board is "
                           f"{dist[k]:.6g} m from the camera (millimetres? the unit is m)")
    angle = np.linalg.norm(x[:, 3:], axis=1)
    if np.any(angle > MAX_ROTATION_VECTOR_RAD):
        k = int(np.argmax(angle > MAX_ROTATION_VECTOR_RAD))
        raise DatasetError(f"{path}: line {lines[k]}: fields 'rx,ry,rz': a rotation vector of "
                           f"{angle[k]:.6g} rad, more than a full turn (degrees? the unit is "
                           "rad)")


def _check_positive_definite(path: Path, lines: list[int], cov: np.ndarray) -> None:
    """Every 6x6 covariance must be positive definite (the whitening factors it)."""
    try:
        np.linalg.cholesky(cov)
        return
    except np.linalg.LinAlgError:
        pass
    for line, c in zip(lines, cov):
        try:
            np.linalg.cholesky(c)
        except np.linalg.LinAlgError:
            raise DatasetError(f"{path}: line {line}: fields 'cov_*': the covariance is not "
                               "positive definite (smallest eigenvalue "
                               f"{np.linalg.eigvalsh(c)[0]:.3g})") from None


def read_measurements(path: Path, known_ids: np.ndarray | None = None,
                      board: Target | None = None, camera: CameraIntrinsics | None = None
                      ) -> Measurements:
    """measurements.csv (and corners.csv beside it, when present); every pose_id must be one of
    ``known_ids`` when given. Positions beyond `MAX_BOARD_DISTANCE_M`, rotation vectors beyond
    `MAX_ROTATION_VECTOR_RAD` (other units), a negative ``reproj_rms_px`` and a covariance that
    is not positive definite are refused; ``board`` and ``camera`` check corners.csv
    (`read_corners`)."""
    header, rows = _read_csv(path, MEASUREMENT_COLUMNS, ("reproj_rms_px", "cov_tx_tx", "...",
                                                         "corners_detected", "..."),
                             ("reproj_rms_px",) + COVARIANCE_COLUMNS + CORNER_COUNT_COLUMNS
                             + LATER_COUNT_COLUMNS)
    pose_id = _pose_ids(path, rows, header.index("pose_id"))
    if known_ids is not None:
        known = {int(p) for p in known_ids}
        for (line, _), pid in zip(rows, pose_id):
            if int(pid) not in known:
                raise DatasetError(f"{path}: line {line}: pose_id {pid} has no pose in poses.csv")
    x = _numeric_block(path, header, rows, MEASUREMENT_COLUMNS[1:])
    _check_pose_units(path, [line for line, _ in rows], x)
    rms = None
    if "reproj_rms_px" in header:
        rms = _numeric_block(path, header, rows, ("reproj_rms_px",))[:, 0]
        if np.any(rms < 0):
            k = int(np.argmax(rms < 0))
            raise DatasetError(f"{path}: line {rows[k][0]}: field 'reproj_rms_px': expected a "
                               f"number >= 0, got {rows[k][1][header.index('reproj_rms_px')]!r}")
    cov = None
    if any(c in header for c in COVARIANCE_COLUMNS):
        missing = [c for c in COVARIANCE_COLUMNS if c not in header]
        if missing:
            raise DatasetError(f"{path}: line 1: missing column '{missing[0]}' (the covariance "
                               f"takes all 21 columns {COVARIANCE_COLUMNS[0]}.."
                               f"{COVARIANCE_COLUMNS[-1]})")
        cov = covariance_from_columns(_numeric_block(path, header, rows, COVARIANCE_COLUMNS))
        for (line, _), c in zip(rows, cov):
            bad = [a for k, a in enumerate(_POSE_PARAMS) if not c[k, k] > 0]
            if bad:
                raise DatasetError(f"{path}: line {line}: field 'cov_{bad[0]}_{bad[0]}': "
                                   "expected a positive variance")
        _check_positive_definite(path, [line for line, _ in rows], cov)
    cpath = path.with_name("corners.csv")
    corners = read_corners(cpath, pose_id, board, camera) if cpath.is_file() else None
    return Measurements(pose_id, pose_from_vector(x), rms, corners, cov,
                        _read_corner_counts(path, header, rows))


def _read_corner_counts(path: Path, header: list[str], rows: list[tuple[int, list[str]]]
                        ) -> CornerCounts | None:
    """The ``CORNER_COUNT_COLUMNS`` of measurements.csv (None when it has none of them)."""
    if not any(c in header for c in CORNER_COUNT_COLUMNS):
        return None
    missing = [c for c in CORNER_COUNT_COLUMNS if c not in header and c not in
               LATER_COUNT_COLUMNS]
    if missing:
        raise DatasetError(f"{path}: line 1: missing column '{missing[0]}' (the corner counts "
                           f"take all of {','.join(CORNER_COUNT_COLUMNS)} or none)")
    cols = [(j, c, header.index(c)) for j, c in enumerate(CORNER_COUNT_COLUMNS) if c in header]
    n = np.zeros((len(rows), len(CORNER_COUNT_COLUMNS)), dtype=np.int64)
    for k, (line, fields) in enumerate(rows):
        for j, col, i in cols:
            try:
                n[k, j] = int(fields[i])
            except ValueError:
                raise DatasetError(f"{path}: line {line}: field '{col}': expected an integer "
                                   f"count, got {fields[i]!r}") from None
            if n[k, j] < 0:
                raise DatasetError(f"{path}: line {line}: field '{col}': expected a count "
                                   f">= 0, got {n[k, j]}")
        if n[k, 0] != n[k, 1:].sum():
            raise DatasetError(f"{path}: line {line}: field 'corners_detected': {n[k, 0]}, "
                               f"expected corners_used + left_out_* = {n[k, 1:].sum()}")
    return CornerCounts(n[:, 0], n[:, 1], n[:, 2:])


def covariance_from_columns(c: np.ndarray) -> np.ndarray:
    """(m, 21) upper-triangle entries (`COVARIANCE_COLUMNS`) to (m, 6, 6) symmetric matrices."""
    iu = np.triu_indices(6)
    cov = np.zeros((c.shape[0], 6, 6))
    cov[:, iu[0], iu[1]] = c
    cov[:, iu[1], iu[0]] = c
    return cov


def read_corners(path: Path, known_ids: np.ndarray | None = None, board: Target | None = None,
                 camera: CameraIntrinsics | None = None) -> Corners:
    """corners.csv; every pose_id must be one of ``known_ids`` (the measured views) when
    given, and each of them have corners; a (pose_id, corner_id) pair appear once; with
    ``board`` every corner id be one of its corners, with ``camera`` every corner lie in the
    image (OpenCV's pixel centres: -0.5 to width - 0.5)."""
    header, rows = _read_csv(path, CORNER_COLUMNS)
    known = None if known_ids is None else {int(p) for p in known_ids}
    n_corners = None if board is None else int(board.n_corners)
    ids, seen = [], {}
    for line, fields in rows:
        pair = []
        for col in ("pose_id", "corner_id"):
            text = fields[header.index(col)]
            try:
                v = int(text)
            except ValueError:
                raise DatasetError(f"{path}: line {line}: field '{col}': expected an integer, "
                                   f"got {text!r}") from None
            if v < 0 and col == "corner_id":
                raise DatasetError(f"{path}: line {line}: field 'corner_id': expected an id "
                                   f">= 0, got {v}")
            pair.append(v)
        if known is not None and pair[0] not in known:
            raise DatasetError(f"{path}: line {line}: pose_id {pair[0]} has no measurement in "
                               "measurements.csv")
        if tuple(pair) in seen:
            raise DatasetError(f"{path}: line {line}: corner {pair[1]} of pose_id {pair[0]} "
                               f"repeats line {seen[tuple(pair)]}")
        seen[tuple(pair)] = line
        ids.append(pair)
    a = np.array(ids, dtype=np.int64).reshape(-1, 2)
    uv = _numeric_block(path, header, rows, ("u_px", "v_px"))
    if n_corners is not None and np.any(a[:, 1] >= n_corners):
        k = int(np.argmax(a[:, 1] >= n_corners))
        raise DatasetError(f"{path}: line {rows[k][0]}: field 'corner_id': {a[k, 1]} is not a "
                           f"corner of the board (ids 0..{n_corners - 1}, dataset.yaml board)")
    if camera is not None:
        size = np.array([camera.width, camera.height], dtype=float)
        out = np.any((uv < -0.5) | (uv > size - 0.5), axis=1)
        if out.any():
            k = int(np.argmax(out))
            raise DatasetError(f"{path}: line {rows[k][0]}: corner at ({uv[k, 0]:.6g}, "
                               f"{uv[k, 1]:.6g}) px is outside the {camera.width}x"
                               f"{camera.height} image (dataset.yaml camera)")
    if known_ids is not None:
        listed = set(a[:, 0].tolist())
        without = [int(p) for p in known_ids if int(p) not in listed]
        if without:
            raise DatasetError(f"{path}: pose_id {without[0]} of measurements.csv has no corners "
                               f"({len(without)} of {len(known_ids)} measured views have none; "
                               "each lists the corners its pose used)")
    return Corners(a[:, 0], a[:, 1], uv)


def read_dataset(folder: Path | str, *, require_measurements: bool = False) -> Dataset:
    """Read and validate a dataset folder (the README's "The dataset format").

    Raises
    ------
    DatasetError
        With the file and the line or field of the first problem.
    """
    root = Path(folder)
    if root.is_file():
        raise DatasetError(f"{root}: a file, not a dataset folder (give the folder that holds "
                           "dataset.yaml)")
    if not root.is_dir():
        raise DatasetError(f"{root}: dataset folder not found")
    ypath = root / "dataset.yaml"
    meta = _load_yaml(ypath)
    nominal = _matrix(ypath, "nominal_dh", meta.get("nominal_dh"), (N_ROWS, 4),
                      "a 9x4 list (rows b,1..7,n; columns theta,d,a,alpha)")
    limits = _matrix(ypath, "joint_limits", meta.get("joint_limits"), (N_JOINTS, 2),
                     "a 7x2 list of [lower, upper] in rad")
    if np.any(limits[:, 0] >= limits[:, 1]):
        j = int(np.argmax(limits[:, 0] >= limits[:, 1]))
        raise DatasetError(f"{ypath}: field 'joint_limits' [{j}]: lower must be below upper")
    _check_units(ypath, nominal, limits)
    _check_key_names(ypath, meta)
    camera = board = None
    if meta.get("camera") is not None:
        cam = meta["camera"]
        if not isinstance(cam, dict):
            raise DatasetError(f"{ypath}: field 'camera': expected {{width, height, K, dist}}")
        unknown = [k for k in cam if k not in CAMERA_KEYS]
        if unknown:
            raise DatasetError(f"{ypath}: field 'camera.{unknown[0]}': not a camera key "
                               f"(expected {', '.join(CAMERA_KEYS)})")
        K = _matrix(ypath, "camera.K", cam.get("K"), (3, 3), "a 3x3 list")
        problem = camera_matrix_problem(K)
        if problem:
            raise DatasetError(f"{ypath}: field 'camera.K': {problem}")
        try:
            dist = np.array(cam.get("dist") or [], dtype=float).reshape(-1)
        except (TypeError, ValueError):
            dist = np.array([np.nan])
        model = cam.get("distortion_model", "plumb_bob")
        if model not in DISTORTION_MODELS:
            raise DatasetError(f"{ypath}: field 'camera.distortion_model': expected one of "
                               f"{', '.join(DISTORTION_MODELS)}, got {model!r}")
        counts = DISTORTION_MODELS[model]
        if dist.size not in counts or not np.all(np.isfinite(dist)):
            what = ("4 numbers (k1..k4 of an equidistant lens)" if model == "equidistant"
                    else "0, 4, 5 or 8 numbers")
            raise DatasetError(f"{ypath}: field 'camera.dist': expected {what}, "
                               f"got {cam.get('dist')!r}")
        camera = CameraIntrinsics(_number(ypath, "camera.width", cam.get("width"), int),
                                  _number(ypath, "camera.height", cam.get("height"), int), K, dist,
                                  model)
    if meta.get("board") is not None:
        try:
            board = target_from_mapping(meta["board"], "board")
        except ValueError as exc:  # "board.key: what" or "board: what"
            key, _, what = str(exc).partition(": ")
            raise DatasetError(f"{ypath}: field '{key}': {what}") from None
        if board.square_m >= MAX_SQUARE_M:
            raise DatasetError(f"{ypath}: field 'board.square_m': {board.square_m:g} m is no "
                               "printed square (millimetres? the unit is m)")
    setup = meta.get("setup", DEFAULT_SETUP)
    if setup not in SETUPS:
        raise DatasetError(f"{ypath}: field 'setup': expected one of {', '.join(SETUPS)}, "
                           f"got {setup!r}")
    poses = read_poses(root / "poses.csv", limits)
    _check_validation_ids(ypath, meta.get("validation_pose_ids"), poses.pose_id)
    mpath = root / "measurements.csv"
    measurements = read_measurements(mpath, poses.pose_id, board, camera) \
        if mpath.is_file() else None
    if measurements is None and require_measurements:
        raise DatasetError(f"{mpath}: file not found")
    return Dataset(root, DHTable(nominal), limits, poses, camera, board, measurements, meta,
                   setup)


def read_truth(folder: Path | str) -> Truth:
    path = Path(folder) / "truth.yaml"
    t = _load_yaml(path)
    true_dh = _matrix(path, "true_dh", t.get("true_dh"), (N_ROWS, 4), "a 9x4 list")
    errors = t.get("errors") or {}
    if not isinstance(errors, dict) or set(errors) - set(PARAMETER_NAMES):
        raise DatasetError(f"{path}: field 'errors': expected a mapping FRAME.NAME -> error")
    err = np.array([float(errors.get(n, 0.0)) for n in PARAMETER_NAMES])
    poses = t.get("poses") or []
    try:
        pid = np.array([int(p["pose_id"]) for p in poses], dtype=np.int64)
        qa = np.array([p["q_actual"] for p in poses], dtype=float).reshape(-1, N_JOINTS)
        x = np.array([p["T_cam_board"] for p in poses], dtype=float).reshape(-1, 6)
    except (KeyError, TypeError, ValueError):
        raise DatasetError(f"{path}: field 'poses': expected a list of {{pose_id, q_actual (7), "
                           f"T_cam_board (tx,ty,tz,rx,ry,rz)}}") from None
    T_cmd = None
    if poses and all("T_cam_board_commanded" in p for p in poses):
        try:
            T_cmd = pose_from_vector(np.array([p["T_cam_board_commanded"] for p in poses],
                                              dtype=float).reshape(-1, 6))
        except (TypeError, ValueError):
            raise DatasetError(f"{path}: field 'poses': T_cam_board_commanded: expected "
                               "tx,ty,tz,rx,ry,rz") from None
    extra = t.get("injected_extra")
    if extra is not None and not isinstance(extra, dict):
        raise DatasetError(f"{path}: field 'injected_extra': expected a mapping name -> value")

    tau_g = None
    if poses and all("tau_g" in p for p in poses):
        try:
            tau_g = np.array([p["tau_g"] for p in poses], dtype=float).reshape(-1, N_JOINTS)
        except (TypeError, ValueError):
            raise DatasetError(f"{path}: field 'poses': tau_g must be 7 numbers (N m) per "
                               "pose") from None
    return Truth(DHTable(true_dh), err, dict(t.get("noise") or {}), pid, qa,
                 pose_from_vector(x), T_cam_board_commanded=T_cmd,
                 injected_extra=None if extra is None else
                 {str(k): float(v) for k, v in extra.items()}, tau_g_Nm=tau_g)


# ----------------------------------------------------------------------------- writers
def _fmt(x: float) -> str:
    return repr(float(x))


def write_poses(path: Path, poses: Poses) -> None:
    buf = io.StringIO()
    w = csv.writer(buf, lineterminator="\n")
    w.writerow(POSE_COLUMNS + (("image",) if poses.image is not None else ())
               + (TAU_COLUMNS if poses.tau_Nm is not None else ()))
    for k, pid in enumerate(poses.pose_id):
        row = [int(pid)] + [_fmt(v) for v in poses.q_rad[k]]
        if poses.image is not None:
            row.append(poses.image[k])
        if poses.tau_Nm is not None:
            row += [_fmt(v) for v in poses.tau_Nm[k]]
        w.writerow(row)
    atomic_write_text(path, buf.getvalue())


def write_measurements(path: Path | str, m: Measurements) -> None:
    """measurements.csv at ``path`` and, when ``m.corners`` is set, corners.csv beside it."""
    path = Path(path)
    buf = io.StringIO()
    w = csv.writer(buf, lineterminator="\n")
    w.writerow(MEASUREMENT_COLUMNS + (("reproj_rms_px",) if m.reproj_rms_px is not None else ())
               + (COVARIANCE_COLUMNS if m.covariance is not None else ())
               + (CORNER_COUNT_COLUMNS if m.corner_counts is not None else ()))
    x = pose_vector(m.T_cam_board) if len(m) else np.zeros((0, 6))
    iu = np.triu_indices(6)
    for k, pid in enumerate(m.pose_id):
        row = [int(pid)] + [_fmt(v) for v in x[k]]
        if m.reproj_rms_px is not None:
            row.append(_fmt(m.reproj_rms_px[k]))
        if m.covariance is not None:
            row += [_fmt(v) for v in m.covariance[k][iu]]
        if m.corner_counts is not None:
            c = m.corner_counts
            row += [int(c.detected[k]), int(c.used[k])] + [int(v) for v in c.left_out[k]]
        w.writerow(row)
    atomic_write_text(path, buf.getvalue())
    if m.corners is not None:
        write_corners(path.with_name("corners.csv"), m.corners)


def write_corners(path: Path | str, c: Corners) -> None:
    """corners.csv: ``pose_id,corner_id,u_px,v_px``, one row per corner."""
    buf = io.StringIO()
    w = csv.writer(buf, lineterminator="\n")
    w.writerow(CORNER_COLUMNS)
    for p, i, (u, v) in zip(c.pose_id, c.corner_id, c.uv_px):
        w.writerow([int(p), int(i), _fmt(u), _fmt(v)])
    atomic_write_text(path, buf.getvalue())


def lens_label(camera: Mapping[str, Any], digits: int = 5) -> str:
    """A dataset.yaml camera's coefficients, named by their model when it is not plumb_bob:
    ``[-0.2, 0.0, 0.0, 0.0, 0.0]``, ``equidistant [0.05, -0.01, 0.003, -0.0005]``."""
    d = str(np.round(np.asarray(camera["dist"], dtype=float), digits).tolist())
    model = camera.get("distortion_model", "plumb_bob")
    return d if model == "plumb_bob" else f"{model} {d}"


def intrinsics_line(camera: Mapping[str, Any]) -> str:
    """The printout's line of intrinsics estimated from the views (a dataset.yaml camera)."""
    K = np.asarray(camera["K"], dtype=float)
    return (f"estimated intrinsics: fx {K[0, 0]:.2f} fy {K[1, 1]:.2f} cx {K[0, 2]:.2f} "
            f"cy {K[1, 2]:.2f} px, dist {lens_label(camera, 4)}")


def camera_to_yaml(camera: CameraIntrinsics) -> dict:
    out = {"width": camera.width, "height": camera.height,
           "K": camera.K.tolist(), "dist": camera.dist.tolist()}
    if camera.distortion_model != "plumb_bob":   # the default is left implicit
        out["distortion_model"] = camera.distortion_model
    return out


def dataset_meta(nominal_dh: DHTable, joint_limits_rad: np.ndarray,
                 camera: CameraIntrinsics | None = None, board: Target | None = None,
                 extra: dict | None = None, setup: str = DEFAULT_SETUP) -> dict[str, Any]:
    """The dataset.yaml mapping (what `write_dataset` writes; `rmc-nominal` writes it alone).

    ``setup`` is written when it is not the default (``eye_in_hand``), right after the table
    whose frame it names.
    """
    if setup not in SETUPS:
        raise ValueError(f"setup must be one of {', '.join(SETUPS)}, got {setup!r}")
    meta: dict[str, Any] = {"nominal_dh": nominal_dh.to_list()}
    if setup != DEFAULT_SETUP:
        meta["setup"] = setup
    meta["joint_limits"] = np.asarray(joint_limits_rad, float).tolist()
    if camera is not None:
        meta["camera"] = camera_to_yaml(camera)
    if board is not None:
        meta["board"] = board.to_mapping()
    meta.update(extra or {})
    return meta


def write_dataset(folder: Path | str, *, nominal_dh: DHTable, joint_limits_rad: np.ndarray,
                  poses: Poses, camera: CameraIntrinsics | None = None,
                  board: Target | None = None, measurements: Measurements | None = None,
                  extra: dict | None = None, setup: str = DEFAULT_SETUP) -> Path:
    """Write dataset.yaml, poses.csv and (when given) measurements.csv.

    ``extra`` adds informative keys to dataset.yaml (e.g. the robot name, camera placement);
    ``setup`` is written unless it is the default (`dataset_meta`).
    """
    root = Path(folder)
    root.mkdir(parents=True, exist_ok=True)
    write_yaml(root / "dataset.yaml", dataset_meta(nominal_dh, joint_limits_rad, camera, board,
                                                   extra, setup))
    write_poses(root / "poses.csv", poses)
    if measurements is not None:
        write_measurements(root / "measurements.csv", measurements)
    return root


def write_truth(folder: Path | str, truth: Truth, extra: dict | None = None) -> None:
    x = pose_vector(truth.T_cam_board)
    data = {
        "true_dh": truth.true_dh.to_list(),
        "errors": {n: float(v) for n, v in zip(PARAMETER_NAMES, truth.errors)},
        "noise": truth.noise,
        "poses": [{"pose_id": int(p), "q_actual": truth.q_actual_rad[k].tolist(),
                   "T_cam_board": x[k].tolist()} for k, p in enumerate(truth.pose_id)],
    }
    if truth.T_cam_board_commanded is not None:
        xc = pose_vector(truth.T_cam_board_commanded)
        for k, entry in enumerate(data["poses"]):
            entry["T_cam_board_commanded"] = xc[k].tolist()
    if truth.injected_extra:
        data["injected_extra"] = {str(k): float(v) for k, v in truth.injected_extra.items()}
    if truth.tau_g_Nm is not None:  # the gravity equilibrium: link angles and their torques
        for k, pose in enumerate(data["poses"]):
            pose["q_link"] = truth.q_actual_rad[k].tolist()
            pose["tau_g"] = truth.tau_g_Nm[k].tolist()
    data.update(extra or {})
    write_yaml(Path(folder) / "truth.yaml", data)
