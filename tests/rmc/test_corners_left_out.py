"""Corners left out inside a measured view are reported: per view, how many the detector
found, how many the pose used and how many were left out by reason (`rmc.dataset.CornerCounts`,
`LEFT_OUT_REASONS`), carried from the detection through `measure_views` and
`measure_dataset` into measurements.csv and back."""

from __future__ import annotations

import cv2
import numpy as np
import pytest

from conftest import load_helper, random_q
from rmc.camera import CameraIntrinsics, project
from rmc.dataset import (
    CORNER_COUNT_COLUMNS,
    LEFT_OUT_REASONS,
    CornerCounts,
    Measurements,
    Poses,
    corners_line,
    read_dataset,
    write_dataset,
    write_measurements,
)
from rmc.exceptions import DatasetError
from rmc.measure import measure_dataset, measure_views
from rmc.targets import CharucoSpec

synth = load_helper("rmc/synthetic_chessboard.py")

CAMERA = CameraIntrinsics.from_fovy(1280, 960, 30.0)
CHARUCO = CharucoSpec((10, 7), 0.035, 0.026, "DICT_5X5_100")
FOREIGN, OFF_PLANE, OFF_POSE, GLARE = (LEFT_OUT_REASONS.index(r) for r in
                                       ("foreign_pixels", "off_plane", "off_pose", "glare"))


def test_the_reasons_and_columns_are_the_documented_ones():
    assert LEFT_OUT_REASONS == ("foreign_pixels", "off_plane", "off_pose", "glare")
    assert CORNER_COUNT_COLUMNS == ("corners_detected", "corners_used",
                                    "left_out_foreign_pixels", "left_out_off_plane",
                                    "left_out_off_pose", "left_out_glare")


def _strip_view(half_width_m: float | None):
    """A ChArUco view 2 m away with a thin grey strip (the arm's edge: neither black nor white)
    along the board's corner row 2 from column 1 to 6, over the square edges between the
    markers (None: no strip); the view, its true pose and the ids of the corners under the
    strip."""
    T = synth.board_pose(2.0, 25.0, -10.0, 20.0, (0.0, 0.0))
    X = CHARUCO.object_points()
    per_row = int(np.isclose(X[:, 1], X[0, 1]).sum())  # 9 inner corners
    row = np.arange(2 * per_row + 1, 2 * per_row + 7)  # ids 19..24
    y = X[row[0], 1]
    x0, x1 = X[row[0], 0], X[row[-1], 0]
    occluders = None
    if half_width_m is not None:
        h = half_width_m
        occluders = [project(CAMERA, T, np.array([[x0, y - h, 0], [x1, y - h, 0],
                                                  [x1, y + h, 0], [x0, y + h, 0]]))]
    img = synth.render_view(CAMERA, CHARUCO, T, noise_sigma=1.0, supersample=4, seed=5,
                            occluders=occluders, occluder_grey=120.0)
    return img, T, row


def test_charuco_corners_the_strip_pulls_off_the_plane_are_counted_off_plane():
    img, T, under = _strip_view(2e-3)
    res = measure_views([img, _strip_view(None)[0]], CHARUCO, CAMERA, workers=1,
                        progress=False)
    assert list(res.pose_id) == [0, 1]
    c = res.corner_counts
    # detected: what OpenCV's own ChArUco detector finds in the image (a second count)
    _, ids, _, _ = cv2.aruco.CharucoDetector(CHARUCO.cv_board()).detectBoard(img)
    assert c.detected[0] == len(ids) == CHARUCO.n_corners
    used = np.isfinite(res.corners_px[0]).all(axis=1)
    left = np.flatnonzero(~used)
    assert c.used[0] == used.sum()
    assert c.detected[0] == c.used[0] + c.left_out[0].sum()
    # every corner left out lies under the strip, and most of the strip's six are
    assert set(left) <= set(under.tolist()) and len(left) >= 3
    assert c.left_out[0, OFF_PLANE] == len(left) and c.left_out[0, FOREIGN] == 0
    # those kept away from the strip are where they belong
    X = CHARUCO.object_points()
    away = used & ~np.isin(np.arange(CHARUCO.n_corners), under)
    assert np.linalg.norm(res.corners_px[0][away] - project(CAMERA, T, X[away]),
                          axis=1).max() < 0.1
    # without the strip nothing is left out
    assert (c.detected[1], c.used[1], c.left_out[1].sum()) == (54, 54, 0)


@pytest.fixture
def given_corners(monkeypatch):
    """A ChArUco detector that returns exact corners of a known pose, two of them moved 3 px
    (off the pose), and a refinement that leaves out corner 10 for foreign pixels and corner 11
    off the plane: the truth is every count."""
    import rmc.measure.detect as detect

    T = synth.board_pose(1.8, 20.0, -15.0, 10.0, (0.0, 0.0))
    X = CHARUCO.object_points()
    seen = np.setdiff1d(np.arange(CHARUCO.n_corners), [0, 1, 2])  # three never found
    uv = project(CAMERA, T, X[seen])
    uv[np.isin(seen, [30, 31])] += [3.0, -2.0]

    class Given:
        def detectBoard(self, gray):
            return (uv.astype(np.float32).reshape(-1, 1, 2), seen.reshape(-1, 1), None,
                    np.arange(20).reshape(-1, 1))

    def refine(gray, board, ids, corners_px, camera):
        why = np.full(len(ids), -1)
        why[ids == 10], why[ids == 11] = FOREIGN, OFF_PLANE
        out = np.asarray(corners_px, dtype=float).copy()
        out[why >= 0] = np.nan
        return out, why

    monkeypatch.setattr(detect, "_charuco_detector", lambda board: (None, Given()))
    monkeypatch.setattr(detect, "refine_charuco_why", refine)
    img = synth.render_view(CAMERA, CHARUCO, T, noise_sigma=1.0, supersample=2)
    return img, T


def test_counts_by_reason_through_measure_views(given_corners):
    img, T = given_corners
    res = measure_views([img], CHARUCO, CAMERA, workers=1, progress=False)
    c = res.corner_counts
    assert (c.detected[0], c.used[0]) == (51, 47)
    np.testing.assert_array_equal(c.left_out[0], [1, 1, 2, 0])
    gone = np.flatnonzero(~np.isfinite(res.corners_px[0]).all(axis=1))
    np.testing.assert_array_equal(gone, [0, 1, 2, 10, 11, 30, 31])


def test_counts_round_trip_through_the_dataset_files(given_corners, tmp_path, nominal, wam):
    img, _ = given_corners
    root = tmp_path / "ds"
    (root / "images").mkdir(parents=True)
    for k in range(3):
        cv2.imwrite(str(root / "images" / f"{k}.png"), img)
    write_dataset(root, nominal_dh=nominal, joint_limits_rad=wam.joint_limits_rad,
                  poses=Poses(np.array([4, 5, 6]), np.zeros((3, 7)),
                              tuple(f"images/{k}.png" for k in range(3))),
                  camera=CAMERA, board=CHARUCO)
    measured = measure_dataset(read_dataset(root), workers=1, progress=False)
    m = measured.dataset.measurements
    np.testing.assert_array_equal(m.corner_counts.detected, [51, 51, 51])
    np.testing.assert_array_equal(m.corner_counts.left_out, [[1, 1, 2, 0]] * 3)
    write_measurements(root / "measurements.csv", m)
    header = (root / "measurements.csv").read_text().splitlines()[0].split(",")
    # the existing columns stay as they were; the counts come after them
    assert header[:8] == ["pose_id", "tx", "ty", "tz", "rx", "ry", "rz", "reproj_rms_px"]
    assert tuple(header[-6:]) == CORNER_COUNT_COLUMNS and len(header) == 8 + 21 + 6
    back = read_dataset(root).measurements
    for f in ("detected", "used", "left_out"):
        np.testing.assert_array_equal(getattr(back.corner_counts, f),
                                      getattr(m.corner_counts, f))
    # corners.csv holds the corners used, as many as counted
    for pid, n_used in zip(back.pose_id, back.corner_counts.used):
        assert len(back.corners.of_pose(pid)[0]) == n_used == 47


def _file_with_counts(tmp_path, counts: CornerCounts):
    T = np.tile(np.eye(4), (len(counts), 1, 1))
    T[:, 2, 3] = 2.0
    path = tmp_path / "measurements.csv"
    write_measurements(path, Measurements(np.arange(len(counts)), T, np.full(len(counts), 0.1),
                                          corner_counts=counts))
    return path


def test_old_files_without_counts_are_read_and_bad_counts_named(tmp_path):
    from rmc.dataset import read_measurements

    counts = CornerCounts.stack([54, 40], [50, 40], [[3, 0, 1, 0], [0, 0, 0, 0]])
    path = _file_with_counts(tmp_path, counts)
    lines = path.read_text().splitlines()
    assert lines[1].endswith(",54,50,3,0,1,0")
    # an older file: without the six columns, no counts (and nothing else changes)
    old = "\n".join(",".join(r.split(",")[:-6]) for r in lines) + "\n"
    path.write_text(old)
    m = read_measurements(path)
    assert m.corner_counts is None and len(m) == 2
    # one written before left_out_glare: no corner left out for glare
    path.write_text("\n".join(",".join(r.split(",")[:-1]) for r in lines) + "\n")
    m = read_measurements(path)
    np.testing.assert_array_equal(m.corner_counts.left_out, [[3, 0, 1, 0], [0, 0, 0, 0]])
    for edit, message in [
        (lambda L: [",".join(r.split(",")[:-2]) for r in L],
         "line 1: missing column 'left_out_off_pose'"),
        (lambda L: L[:2] + [L[2].rsplit(",", 1)[0] + ",1"],
         "line 3: field 'corners_detected': 40, expected corners_used + left_out_* = 41"),
        (lambda L: L[:1] + [L[1].rsplit(",", 1)[0] + ",x"] + L[2:],
         "line 2: field 'left_out_glare': expected an integer count, got 'x'"),
    ]:
        path.write_text("\n".join(edit(lines)) + "\n")
        with pytest.raises(DatasetError) as e:
            read_measurements(path)
        assert str(e.value).startswith(str(path)) and message in str(e.value)


def test_summary_totals_and_views_most_affected():
    counts = CornerCounts.stack([54, 40, 30, 54], [50, 40, 20, 53], [[3, 0, 1, 0], [0, 0, 0, 0],
                                                                      [8, 2, 0, 0], [0, 0, 1, 0]])
    s = counts.summary(np.array([7, 8, 9, 10]), most=2)
    assert s["corners_detected"] == 178 and s["corners_used"] == 163
    assert s["corners_left_out"] == {"foreign_pixels": 11, "off_plane": 2, "off_pose": 2,
                                     "glare": 0}
    # by share left out: view 9 (10 of 30), then view 7 (4 of 54); view 8 lost none
    assert s["corners_left_out_views"] == [
        {"pose_id": 9, "detected": 30, "used": 20,
         "left_out": {"foreign_pixels": 8, "off_plane": 2}},
        {"pose_id": 7, "detected": 54, "used": 50,
         "left_out": {"foreign_pixels": 3, "off_pose": 1}}]
    assert corners_line(s) == ("corners: 178 detected, 163 used, 15 left out (foreign_pixels "
                               "11, off_plane 2, off_pose 2); most in view 9: 10 of 30")
    none = CornerCounts.stack([54], [54], [[0, 0, 0, 0]]).summary(np.array([1]))
    assert none["corners_left_out_views"] == []
    assert corners_line(none) == "corners: 54 detected, 54 used, 0 left out"


def _bench_measure():
    """benchmarks/measure.py, loaded once (as test_measure_benchmark.py loads it)."""
    import importlib.util
    import sys
    from pathlib import Path

    if "bench_measure" not in sys.modules:
        path = Path(__file__).resolve().parents[2] / "benchmarks" / "measure.py"
        spec = importlib.util.spec_from_file_location("bench_measure", path)
        mod = importlib.util.module_from_spec(spec)
        sys.modules["bench_measure"] = mod
        spec.loader.exec_module(mod)
    return sys.modules["bench_measure"]


def test_glare_on_charuco_corners_is_measured_or_counted_as_glare(monkeypatch):
    # benchmarks/measure.py's charuco_glare views (a saturating highlight on every board): the
    # corners under it are put by the junction model (to the clean views' accuracy), not left
    # out as foreign pixels; the few it cannot put are counted as glare, and each of those lies
    # at the highlight's saturated pixels
    from scipy.ndimage import distance_transform_edt

    bench = _bench_measure()
    seen = {}

    def spy(views, *args, **kwargs):
        seen["views"], seen["res"] = views, measure_views(views, *args, **kwargs)
        return seen["res"]

    monkeypatch.setattr(bench, "measure_views", spy)
    cond = {c.name: c for c in bench.CONDITIONS}["charuco_glare"]
    figures = bench.run_condition(cond, n_views=6, seed=0)
    res, c = seen["res"], seen["res"].corner_counts
    assert len(c) == len(res.pose_id) == 6
    assert figures["corner_err_px"]["p95"] <= 0.1      # was 0.16 px with the glare in the fit
    assert figures["pose_err_mm"]["max"] <= 0.5 and figures["within_3sigma"] == 1.0
    np.testing.assert_array_equal(c.used, np.isfinite(res.corners_px).all(axis=2).sum(axis=1))
    np.testing.assert_array_equal(c.detected, c.used + c.left_out.sum(axis=1))
    assert c.left_out[:, FOREIGN].sum() == 0 and c.left_out[:, GLARE].sum() >= 1
    X, camera = bench.CHARUCO.object_points(), CameraIntrinsics(1280, 960, CAMERA.K, [])
    checked = 0
    # in the views whose detector found every corner and that lost them to glare only
    for k in np.flatnonzero((c.detected == bench.CHARUCO.n_corners)
                            & (c.left_out[:, GLARE] > 0)
                            & (c.left_out.sum(axis=1) == c.left_out[:, GLARE])):
        img = seen["views"][res.pose_id[k]]
        to_glare = distance_transform_edt(img < 250)  # px to the nearest saturated pixel
        gone = ~np.isfinite(res.corners_px[k]).all(axis=1)
        uv = np.rint(project(camera, res.T_cam_board[k], X[gone])).astype(int)
        assert to_glare[uv[:, 1], uv[:, 0]].max() <= 3.0
        checked += int(gone.sum())
    assert checked >= 1


def test_the_pipeline_summarises_them_in_calibration_yaml_metrics_and_report(tmp_path, nominal,
                                                                            wam):
    import json

    import yaml

    from rmc.dh import forward_kinematics
    from rmc.geometry import pose_from_vector
    from rmc.identify import IdentifyOptions
    from rmc.pipeline import PipelineInputs, run_pipeline

    rng = np.random.default_rng(4)
    n = 24
    q = random_q(wam, n, rng)
    T = forward_kinematics(nominal + rng.normal(0, 1e-3, 36), q) @ pose_from_vector(
        rng.normal(0, 5e-5, (n, 6)))
    left = np.zeros((n, len(LEFT_OUT_REASONS)), np.int64)
    left[5], left[9] = [6, 1, 0, 0], [0, 0, 2, 0]
    counts = CornerCounts.stack(np.full(n, 54), 54 - left.sum(axis=1), left)
    ids = np.arange(n)
    for name, c in (("with", counts), ("without", None)):
        write_dataset(tmp_path / name, nominal_dh=nominal, joint_limits_rad=wam.joint_limits_rad,
                      poses=Poses(ids, q), measurements=Measurements(ids, T, corner_counts=c),
                      extra={"validation_pose_ids": list(range(18, n))})
        run_pipeline(PipelineInputs(read_dataset(tmp_path / name), IdentifyOptions()),
                     tmp_path / name / "out")
    out = tmp_path / "with" / "out"
    cal = yaml.safe_load((out / "calibration.yaml").read_text())
    assert cal["corners_left_out"] == {"foreign_pixels": 6, "off_plane": 1, "off_pose": 2,
                                       "glare": 0}
    assert (cal["corners_detected"], cal["corners_used"]) == (54 * n, 54 * n - 9)
    assert [v["pose_id"] for v in cal["corners_left_out_views"]] == [5, 9]
    metrics = json.loads((out / "metrics.json").read_text())
    assert corners_line(metrics) == ("corners: 1296 detected, 1287 used, 9 left out "
                                     "(foreign_pixels 6, off_plane 1, off_pose 2); most in "
                                     "view 5: 7 of 54")
    md = (out / "report.md").read_text()
    assert "## Corners left out" in md and "| foreign_pixels | 6 |" in md
    assert "| 5 | 54 | 47 | foreign_pixels 6, off_plane 1 |" in md
    # measurements without counts: nothing is made up
    cal = yaml.safe_load((tmp_path / "without" / "out" / "calibration.yaml").read_text())
    assert "corners_left_out" not in cal
    assert "## Corners left out" not in (tmp_path / "without" / "out" / "report.md").read_text()
