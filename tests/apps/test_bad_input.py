"""A new user's mistakes with a real rig's files and folders (the bad-input audit): each is one
line naming the file and the line or field (or the config key), exit status 2, and never a
result computed from the bad data. test_runsafe.py, test_identify_app.py and test_dataset.py
hold the cases that were right before; these are the ones that were not."""

from __future__ import annotations

import json
import os
import shutil
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
import yaml

from conftest import REPO, one_line_error
from rmc.dataset import (
    MEASUREMENT_COLUMNS,
    Corners,
    Measurements,
    read_dataset,
    write_measurements,
)
from rmc.exceptions import BagError, DatasetError, TooFewPosesError
from rmc.geometry import pose_from_vector

BIN = Path(sys.executable).parent
SMALL = REPO / "tests/data/wam_small"
CAMERA = {"width": 640, "height": 480, "K": [[900.0, 0.0, 319.5], [0.0, 900.0, 239.5],
                                             [0.0, 0.0, 1.0]], "dist": [0.0, 0.0, 0.0, 0.0, 0.0]}
BOARD = {"type": "chessboard", "cols": 9, "rows": 6, "square_m": 0.035, "origin_square": "auto"}


@pytest.fixture(scope="session")
def rig(tmp_path_factory) -> Path:
    """tests/data/wam_small as a real rig writes it: dataset.yaml with the camera and the board,
    measurements.csv with covariances, corners.csv (54 corners a view, inside the image);
    without truth.yaml (a real rig has none)."""
    root = tmp_path_factory.mktemp("rig") / "ds"
    root.mkdir()
    shutil.copy(SMALL / "poses.csv", root)
    meta = yaml.safe_load((SMALL / "dataset.yaml").read_text())
    meta.update(camera=CAMERA, board=BOARD, validation_pose_ids=[0, 5])
    (root / "dataset.yaml").write_text(yaml.safe_dump(meta, sort_keys=False))
    small = read_dataset(SMALL).measurements
    n = len(small)
    rng = np.random.default_rng(5)
    cov = np.tile(np.diag([1e-8] * 3 + [1e-6] * 3), (n, 1, 1))
    corners = Corners.from_views(small.pose_id, [np.arange(54)] * n,
                                 [rng.uniform([0, 0], [639, 479], (54, 2)) for _ in range(n)])
    write_measurements(root / "measurements.csv",
                       Measurements(small.pose_id, small.T_cam_board, np.full(n, 0.05), corners,
                                    cov))
    return root


@pytest.fixture
def ds(rig, tmp_path) -> Path:
    """A copy of the rig's dataset to break."""
    return Path(shutil.copytree(rig, tmp_path / "ds"))


def _lines(path: Path, fn) -> None:
    path.write_text("\n".join(fn(path.read_text().splitlines())) + "\n")


def _set(path: Path, line: int, column: str, value: str) -> None:
    """Set one field: ``line`` as the error messages count (the header is line 1)."""
    def edit(L):
        col = L[0].split(",").index(column)
        fields = L[line - 1].split(",")
        fields[col] = value
        L[line - 1] = ",".join(fields)
        return L
    _lines(path, edit)


def _yaml(path: Path, **changes) -> None:
    meta = yaml.safe_load(path.read_text())
    for key, value in changes.items():
        *head, last = key.split(".")
        node = meta
        for k in head:
            node = node[k]
        node[last] = value
    path.write_text(yaml.safe_dump(meta, sort_keys=False))


def _scale_columns(path: Path, columns: tuple[str, ...], factor: float) -> None:
    def edit(L):
        head = L[0].split(",")
        idx = [head.index(c) for c in columns]
        out = [L[0]]
        for row in L[1:]:
            f = row.split(",")
            for i in idx:
                f[i] = repr(float(f[i]) * factor)
            out.append(",".join(f))
        return out
    _lines(path, edit)


def _dh_in_degrees(ds: Path) -> list:
    dh = np.array(yaml.safe_load((ds / "dataset.yaml").read_text())["nominal_dh"])
    dh[:, [0, 3]] = np.round(np.rad2deg(dh[:, [0, 3]]), 9)
    return dh.tolist()


def _not_positive_definite(path: Path) -> None:
    """Line 4: cov_tx_ty ten times sqrt(var_x var_y): positive variances, indefinite matrix."""
    def edit(L):
        head, f = L[0].split(","), L[3].split(",")
        xx, yy, xy = (head.index(c) for c in ("cov_tx_tx", "cov_ty_ty", "cov_tx_ty"))
        f[xy] = repr(10 * float(np.sqrt(float(f[xx]) * float(f[yy]))))
        L[3] = ",".join(f)
        return L
    _lines(path, edit)


def _with_image_column(ds: Path, blank_after: int | None = None) -> None:
    def edit(L):
        out = [L[0] + ",image"] + [r + f",images/{k:04d}.png" for k, r in enumerate(L[1:])]
        if blank_after is not None:
            out.insert(blank_after, "")
        return out
    _lines(ds / "poses.csv", edit)


# ----------------------------------------------------------------------------- library level
# the first pose of wam_small: the board's distance from the camera (m), its rotation (rad)
_FIRST = np.array(yaml.safe_load("[" + (SMALL / "measurements.csv").read_text().splitlines()[1]
                                  + "]")[1:], dtype=float)
FIRST_M, FIRST_RAD = np.linalg.norm(_FIRST[:3]), np.linalg.norm(_FIRST[3:])


def test_the_rig_dataset_reads_and_keeps_every_value(rig):
    """The checks refuse nothing a real rig writes: the fixture reads back as written."""
    d = read_dataset(rig)
    small = read_dataset(SMALL)
    np.testing.assert_allclose(d.measurements.T_cam_board, small.measurements.T_cam_board,
                               rtol=0, atol=1e-14)  # through the rotation vector and back
    np.testing.assert_array_equal(d.measurements.covariance,
                                  np.tile(np.diag([1e-8] * 3 + [1e-6] * 3), (30, 1, 1)))
    assert len(d.measurements.corners) == 30 * 54 and d.board.n_corners == 54
    assert d.camera.K[0, 0] == 900.0 and d.meta["validation_pose_ids"] == [0, 5]


BAD = {  # what the user does to the rig's dataset -> what the one line must say
    "K without a focal length": (
        lambda d: _yaml(d / "dataset.yaml", **{"camera.K": [[0.0, 0, 319.5], [0, 900.0, 239.5],
                                                             [0, 0, 1]]}),
        "dataset.yaml", "field 'camera.K': expected fx = K[0][0] and fy = K[1][1] > 0 px"),
    "K with a last row of zeros": (
        lambda d: _yaml(d / "dataset.yaml", **{"camera.K": [[900.0, 0, 319.5], [0, 900.0, 239.5],
                                                             [0, 0, 0]]}),
        "dataset.yaml", "field 'camera.K': expected [[fx, s, cx], [0, fy, cy], [0, 0, 1]]"),
    "dist with text": (
        lambda d: _yaml(d / "dataset.yaml", **{"camera.dist": [0.1, "k2", 0, 0, 0]}),
        "dataset.yaml", "field 'camera.dist': expected 0, 4, 5 or 8 numbers, got [0.1, 'k2'"),
    "fisheye with five coefficients": (
        lambda d: _yaml(d / "dataset.yaml", **{"camera.distortion_model": "equidistant",
                                               "camera.dist": [0.1, 0, 0, 0, 0]}),
        "dataset.yaml", "field 'camera.dist': expected 4 numbers (k1..k4 of an equidistant "
                        "lens), got [0.1, 0, 0, 0, 0]"),
    "unknown lens model": (
        lambda d: _yaml(d / "dataset.yaml", **{"camera.distortion_model": "fisheye"}),
        "dataset.yaml", "field 'camera.distortion_model': expected one of plumb_bob, "
                        "equidistant, got 'fisheye'"),
    "board square in mm": (
        lambda d: _yaml(d / "dataset.yaml", **{"board.square_m": 35}),
        "dataset.yaml", "field 'board.square_m': 35 m is no printed square (millimetres?"),
    "distortion under another key": (
        lambda d: _yaml(d / "dataset.yaml", **{"camera.distortion": [0.1, 0, 0, 0, 0]}),
        "dataset.yaml", "field 'camera.distortion': not a camera key (expected width, height, "
                        "K, dist, distortion_model)"),
    "DH angles in degrees": (
        lambda d: _yaml(d / "dataset.yaml", nominal_dh=_dh_in_degrees(d)),
        "dataset.yaml", "field 'nominal_dh' [0][0]: theta = 180 rad is more than a turn "
                        "(degrees? the angles are in rad)"),
    "joint limits in degrees": (
        lambda d: _yaml(d / "dataset.yaml", joint_limits=np.rad2deg(
            yaml.safe_load((d / "dataset.yaml").read_text())["joint_limits"]).tolist()),
        "dataset.yaml", "field 'joint_limits' [0][0]: -148.969 rad is more than two turns "
                        "(degrees? the limits are in rad)"),
    "a key nearly spelt": (
        lambda d: _yaml(d / "dataset.yaml", validation_pose_id=[3]),
        "dataset.yaml", "field 'validation_pose_id': not a dataset key; did you mean "
                        "'validation_pose_ids'?"),
    "poses.csv with semicolons": (
        lambda d: (d / "poses.csv").write_text((d / "poses.csv").read_text().replace(",", ";")),
        "poses.csv", "line 1: missing column 'pose_id' (expected pose_id,q1,q2,q3,q4,q5,q6,q7,"
                     "[image,tau1,tau2,tau3,tau4,tau5,tau6,tau7]; the header is separated by "
                     "';', rmc reads commas)"),
    "validation pose that does not exist": (
        lambda d: _yaml(d / "dataset.yaml", validation_pose_ids=[3, 99]),
        "dataset.yaml", "field 'validation_pose_ids': pose_id 99 is not in poses.csv"),
    "empty image field": (
        lambda d: (_with_image_column(d), _set(d / "poses.csv", 6, "image", "")),
        "poses.csv", "line 6: field 'image': expected a path under the dataset folder"),
    "image path outside, after a blank line": (
        lambda d: (_with_image_column(d, blank_after=2),
                   _set(d / "poses.csv", 5, "image", "../x.png")),
        "poses.csv", "line 5: field 'image': expected a path under the dataset folder"),
    "positions in mm": (
        lambda d: _scale_columns(d / "measurements.csv", MEASUREMENT_COLUMNS[1:4], 1000.0),
        "measurements.csv", f"line 2: fields 'tx,ty,tz': the board is {1e3 * FIRST_M:.6g} m "
                            "from the camera (millimetres? the unit is m)"),
    "rotation vectors in degrees": (
        lambda d: _scale_columns(d / "measurements.csv", MEASUREMENT_COLUMNS[4:], 180 / np.pi),
        "measurements.csv", f"line 2: fields 'rx,ry,rz': a rotation vector of "
                            f"{np.rad2deg(FIRST_RAD):.6g} rad, more than a full turn (degrees? "
                            "the unit is rad)"),
    "negative reprojection RMS": (
        lambda d: _set(d / "measurements.csv", 7, "reproj_rms_px", "-0.2"),
        "measurements.csv", "line 7: field 'reproj_rms_px': expected a number >= 0"),
    "covariance not positive definite": (
        lambda d: _not_positive_definite(d / "measurements.csv"),
        "measurements.csv", "line 4: fields 'cov_*': the covariance is not positive definite"),
    "corner id off the board": (
        lambda d: _set(d / "corners.csv", 9, "corner_id", "54"),
        "corners.csv", "line 9: field 'corner_id': 54 is not a corner of the board (ids 0..53"),
    "corner outside the image": (
        lambda d: _set(d / "corners.csv", 12, "v_px", "480.0"),
        "corners.csv", "line 12: corner at ("),
    "measured view without corners": (
        lambda d: _lines(d / "corners.csv", lambda L: [r for r in L if not r.startswith("2,")]),
        "corners.csv", "pose_id 2 of measurements.csv has no corners"),
}


@pytest.mark.parametrize("case", list(BAD))
def test_a_mistake_in_a_file_names_the_file_and_the_line_or_field(ds, case):
    breaker, name, message = BAD[case]
    breaker(ds)
    with pytest.raises(DatasetError) as exc:
        read_dataset(ds)
    text = str(exc.value)
    assert text.startswith(f"{ds / name}: ") and message in text, text
    assert "\n" not in text


def test_the_unit_checks_refuse_no_pose_in_range(ds):
    """A rotation of 179 degrees (3.12 rad) and a board 40 m away are poses in m and rad:
    the unit checks are no pose limits."""
    x = np.array([[0.0, 0.0, 40.0, 0.0, 0.0, np.deg2rad(179.0)]])
    write_measurements(ds / "measurements.csv", Measurements(np.array([0]), pose_from_vector(x)))
    (ds / "corners.csv").unlink()
    np.testing.assert_allclose(read_dataset(ds).measurements.T_cam_board, pose_from_vector(x),
                               atol=1e-15)


def test_no_calibration_pose_left_is_one_line_error(ds, tmp_path):
    """validation_pose_ids listing every pose: the pipeline says so (it reached the solver with
    no rows and numpy's 'zero-size array' message)."""
    from rmc.apps.identify import identify_folder
    from rmc.identify import IdentifyOptions

    _yaml(ds / "dataset.yaml", validation_pose_ids=list(range(30)))
    with pytest.raises(TooFewPosesError) as exc:
        identify_folder(ds, IdentifyOptions(), tmp_path / "run", progress=False)
    assert str(exc.value) == (f"{ds}: no calibration pose remains (0 of 30 views without a "
                              "measurement, 30 held out)")


def test_import_refuses_stops_outside_the_joint_limits(tmp_path):
    pytest.importorskip("rosbags")
    from bagfiles import WAM_JOINTS, stop_and_go, write_bag

    from rmc.bag import import_bag
    from rmc.dh import DHTable
    from rmc.targets import BoardSpec

    q = np.random.default_rng(3).uniform(-0.4, 0.4, (3, 7))
    q[1, 3] = 0.9  # joint 4 of the second stop beyond the 0.5 rad limit
    img = np.zeros((12, 16), np.uint8)
    bag = write_bag(tmp_path / "bag", "db3", stop_and_go(q), still_image=lambda k: img + k,
                    moving_image=img + 200, K=np.array([[20.0, 0, 7.5], [0, 20, 5.5], [0, 0, 1]]))
    with pytest.raises(BagError) as exc:
        import_bag(bag, tmp_path / "ds", joint_names=WAM_JOINTS, nominal_dh=DHTable(np.eye(9, 4)),
                   joint_limits_rad=np.tile([-0.5, 0.5], (7, 1)), board=BoardSpec(9, 6, 0.03))
    text = str(exc.value)
    assert text.startswith(f"{bag}: still period ") and "\n" not in text
    assert "wam_j4 (q4) = 0.9 rad is outside the joint limits [-0.5, 0.5] rad (1 of 3" in text
    assert not (tmp_path / "ds").exists()


def test_an_unwritable_output_folder_is_named(tmp_path, monkeypatch):
    from rmc.apps import _common

    assert _common.output_folder_problem(tmp_path / "new" / "run") is None
    (tmp_path / "f").write_text("x")
    assert _common.output_folder_problem(tmp_path / "f" / "run") == f"{tmp_path / 'f'} is a " \
                                                                     "file, not a folder"
    monkeypatch.setattr(_common.os, "access", lambda path, mode: False)  # as for a user, not root
    assert _common.output_folder_problem(tmp_path / "new" / "run") == \
        f"cannot write into {tmp_path} (permission denied)"


def test_an_os_error_naming_a_file_is_one_line_error(capsys):
    from rmc.apps._common import user_errors

    with pytest.raises(SystemExit) as exc, user_errors("rmc-x"):
        raise PermissionError(13, "Permission denied", "/data/out/calibration.yaml")
    assert exc.value.code == 2
    assert capsys.readouterr().err == ("rmc-x: error: /data/out/calibration.yaml: Permission "
                                       "denied\n")


def test_aggregate_of_only_failed_jobs_is_an_error(tmp_path, capsys):
    from rmc.apps.aggregate import main

    for k in range(2):
        job = tmp_path / str(k)
        (job / ".hydra").mkdir(parents=True)
        (job / ".hydra/overrides.yaml").write_text(f"- seed={k}\n")
        (job / "metrics.json").write_text(json.dumps({
            "status": "failed", "reason": f"poses.csv: line {k + 2}: bad", "mode": "relative",
            "pairs": "consecutive", "seed": k}))
    with pytest.raises(SystemExit) as exc:
        main([str(tmp_path)])
    assert exc.value.code == 2
    out, err = capsys.readouterr()
    assert err == (f"rmc-aggregate: error: {tmp_path}: all 2 jobs failed, nothing to aggregate "
                   "(the first, 0: poses.csv: line 2: bad)\n")
    assert "failed job 1 (seed=1): poses.csv: line 3: bad" in out  # listed, and the table
    assert (tmp_path / "summary.csv").is_file()                  # written all the same


# ----------------------------------------------------------------------------- the commands
def run(prog: str, *args: str, cwd: Path) -> subprocess.CompletedProcess:
    env = dict(os.environ, MUJOCO_GL="egl", RMC_CACHE_DIR=str(cwd / "cache"))
    return subprocess.run([str(BIN / prog), *args], cwd=cwd, env=env, capture_output=True,
                          text=True, timeout=300)




def test_identify_of_a_dataset_whose_views_all_fail_says_why(ds, tmp_path):
    """Images named but none there: one line with the first view's reason (was numpy's
    'zero-size array to reduction operation maximum')."""
    _with_image_column(ds)
    (ds / "measurements.csv").unlink()
    (ds / "corners.csv").unlink()
    p = run("rmc-identify", f"dataset={ds}", f"hydra.run.dir={tmp_path / 'run'}",
            "progress=false", cwd=tmp_path)
    assert one_line_error(p, "rmc-identify") == (
        f"{ds}: none of the 30 views could be measured (file missing 30; the first, pose 0: "
        f"file missing: {ds / 'images/0000.png'})")
    assert not (tmp_path / "run/calibration.yaml").exists()


def test_identify_holdout_every_one_is_refused(ds, tmp_path):
    p = run("rmc-identify", f"dataset={ds}", "holdout_every=1",
            f"hydra.run.dir={tmp_path / 'run'}", "progress=false", cwd=tmp_path)
    assert one_line_error(p, "rmc-identify") == (
        "holdout_every: 1 holds out every pose; expected 0 (none) or K >= 2 (every K-th pose)")


@pytest.mark.parametrize("prog, args", [
    ("rmc-identify", ("dataset=ds", "hydra.run.dir=notes.txt")),
    ("rmc-simulate", ("hydra.run.dir=notes.txt/run",)),
    ("rmc-calibrate", ("-m", "seed=0,1", "hydra.sweep.dir=notes.txt/sweep")),
])
def test_a_run_folder_that_is_a_file_is_one_line_error(tmp_path, prog, args):
    """Hydra made the folder before the job and failed with its traceback, exit 1."""
    (tmp_path / "notes.txt").write_text("mine\n")
    p = run(prog, *args, cwd=tmp_path)
    assert one_line_error(p, prog) == \
        f"{args[-1]}: {tmp_path / 'notes.txt'} is a file, not a folder"
    assert not (tmp_path / "multirun").exists() and not (tmp_path / "outputs").exists()
    assert (tmp_path / "notes.txt").read_text() == "mine\n"


def test_nominal_into_a_file_is_one_line_error(tmp_path):
    (tmp_path / "myrig").write_text("mine\n")
    p = run("rmc-nominal", "robot=wam", "camera.position=[-1.5,0.5,0.3]",
            "camera.look_at=[0.2,-0.1,0.7]", "out=myrig", f"hydra.run.dir={tmp_path / 'run'}",
            cwd=tmp_path)
    assert one_line_error(p, "rmc-nominal") == \
        f"out={tmp_path / 'myrig'}: {tmp_path / 'myrig'} is a file, not a folder"


def _failed_job(folder: Path, k: int) -> None:
    (folder / ".hydra").mkdir(parents=True)
    (folder / ".hydra/overrides.yaml").write_text(f"- seed={k}\n")
    (folder / "metrics.json").write_text(json.dumps({
        "status": "failed", "reason": "bad", "mode": "relative", "pairs": "consecutive",
        "seed": k}))


def test_aggregate_of_a_metrics_file_that_is_no_object_is_one_line(tmp_path, capsys):
    from rmc.apps.aggregate import main

    _failed_job(tmp_path / "0", 0)
    (tmp_path / "1/.hydra").mkdir(parents=True)
    (tmp_path / "1/metrics.json").write_text("[1, 2]\n")
    with pytest.raises(SystemExit) as exc:
        main([str(tmp_path)])
    assert exc.value.code == 2
    assert capsys.readouterr().err == (f"rmc-aggregate: error: {tmp_path / '1/metrics.json'}: "
                                       "expected a JSON object of a job's metrics, got a list\n")


@pytest.mark.skipif(os.geteuid() == 0 and not shutil.which("chattr"),
                    reason="root writes anywhere; needs chattr +i to make a folder unwritable")
def test_aggregate_into_a_folder_it_cannot_write_is_one_line(tmp_path, capsys):
    from rmc.apps.aggregate import main

    _failed_job(tmp_path / "0", 0)
    _failed_job(tmp_path / "1", 1)
    lock = ["chattr", "+i", str(tmp_path)] if os.geteuid() == 0 else None
    if lock:
        if subprocess.run(lock, capture_output=True).returncode != 0:
            pytest.skip("chattr +i is not permitted here")
    else:
        tmp_path.chmod(0o555)
    try:
        with pytest.raises(SystemExit) as exc:
            main([str(tmp_path)])
    finally:
        if lock:
            subprocess.run(["chattr", "-i", str(tmp_path)], check=True)
        else:
            tmp_path.chmod(0o755)
    assert exc.value.code == 2
    err = capsys.readouterr().err
    assert err.startswith(f"rmc-aggregate: error: {tmp_path}/.summary.csv.") and \
        err.endswith(": Operation not permitted\n" if lock else ": Permission denied\n")
    assert err.count("\n") == 1


def test_a_linear_algebra_failure_is_not_passed_off_as_a_user_mistake(capsys):
    """numpy's LinAlgError is a ValueError, so it read as "error: Matrix is not positive
    definite", exit 2, as if the user had named a wrong field."""
    from numpy.linalg import LinAlgError

    from rmc.apps._common import user_errors

    with pytest.raises(SystemExit) as exc, user_errors("rmc-x"):
        raise LinAlgError("Matrix is not positive definite")
    assert exc.value.code == 1
    assert capsys.readouterr().err == (
        "rmc-x: error: a linear-algebra step failed (Matrix is not positive definite): the data "
        "is degenerate in a way rmc's input checks do not catch; the traceback is in the run "
        "folder's log (please report it)\n")


def test_aggregate_of_a_file_says_it_is_a_file(tmp_path, capsys):
    from rmc.apps.aggregate import main

    f = tmp_path / "summary.csv"
    f.write_text("job\n")
    with pytest.raises(SystemExit) as exc:
        main([str(f)])
    assert exc.value.code == 2
    assert capsys.readouterr().err == f"rmc-aggregate: error: {f}: a file, not a multirun folder\n"
