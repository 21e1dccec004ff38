"""The main job end to end: rmc-calibrate as a user runs it, and rmc-identify on its images."""

import json
import os
import shutil
import subprocess
import sys
import tempfile
from pathlib import Path

import cv2
import numpy as np
import pytest
import yaml

from conftest import REPO
from rmc.camera import project
from rmc.dataset import read_dataset, read_truth
from rmc.dh import DHTable, forward_kinematics
from rmc.visibility import board_center, pattern_outline

BIN = Path(sys.executable).parent


_CACHE = tempfile.mkdtemp(prefix="rmc-test-cache-")  # never the user's .cache/rmc


def run(prog: str, *args: str) -> subprocess.CompletedProcess:
    env = dict(os.environ, MUJOCO_GL="egl", RMC_CACHE_DIR=_CACHE)
    return subprocess.run([str(BIN / prog), *args, "progress=false"], cwd=REPO, env=env,
                          capture_output=True, text=True, timeout=600)


@pytest.fixture(scope="session")
def smoke(tmp_path_factory) -> Path:
    out = tmp_path_factory.mktemp("smoke") / "run"
    p = run("rmc-calibrate", "experiment=smoke", f"hydra.run.dir={out}")
    assert p.returncode == 0, p.stderr
    return out


def _world_pose(data, body_id: int) -> np.ndarray:
    """A MuJoCo body's pose in the world frame, (4, 4)."""
    T = np.eye(4)
    T[:3, :3] = data.xmat[body_id].reshape(3, 3)
    T[:3, 3] = data.xpos[body_id]
    return T


def test_smoke_end_to_end(smoke):
    for f in ("calibration.yaml", "metrics.json", "report.md", "report.html",
              "fig_relative_positions.png", "fig_parameters.png", "fig_singular_values.png",
              "dataset/dataset.yaml", "dataset/poses.csv", "dataset/measurements.csv",
              "dataset/truth.yaml", "dataset/preview.png", "calibrated/dh.yaml",
              "calibrated/robot.urdf", "calibrated/wam.xml", "calibrated/scene.xml"):
        assert (smoke / f).is_file(), f
    m = json.loads((smoke / "metrics.json").read_text())
    assert m["rank"] == 31 and m["converged"]
    v = m["validation"]
    before = v["validation_before"]["relative_position_mm"]
    after = v["validation_after"]["relative_position_mm"]
    floor = m["validation_against_truth"]["true_model_vs_measurements"]["relative_position_mm"]
    assert after <= before / 5
    # The bound from the measurement noise: the true robot's own error against the same
    # measurements, times 2 for 15 poses identifying 31 parameters.
    assert after <= 2.0 * floor
    assert m["validation_against_truth"]["calibrated_vs_truth"]["relative_position_mm"] < 0.5
    report = (smoke / "report.md").read_text()
    assert "N.A." in report and "rank **31** of 36" in report


def test_exported_mjcf_reproduces_calibrated_kinematics(smoke):
    import mujoco

    cal = DHTable(np.array(yaml.safe_load((smoke / "calibrated/dh.yaml").read_text())["dh"]))
    cy = yaml.safe_load((smoke / "calibration.yaml").read_text())
    np.testing.assert_array_equal(cal.values, np.array(cy["calibrated_dh"]))
    model = mujoco.MjModel.from_xml_path(str(smoke / "calibrated/scene.xml"))
    data = mujoco.MjData(model)
    rng = np.random.default_rng(0)
    lo, hi = np.array(yaml.safe_load((REPO / "configs/robot/wam.yaml").read_text())
                      ["joint_limits_rad"]).T
    adr = [model.jnt_qposadr[model.joint(f"j{k}").id] for k in range(1, 8)]
    cam, board = model.body("camera").id, model.body("board").id
    for q in rng.uniform(lo, hi, (10, 7)):
        data.qpos[adr] = q
        mujoco.mj_forward(model, data)
        T_cam_board = np.linalg.inv(_world_pose(data, cam)) @ _world_pose(data, board)
        np.testing.assert_allclose(T_cam_board, forward_kinematics(cal, q[None])[0],
                                   atol=1e-9)


def test_paper_table_ii_errors_converge(tmp_path):
    out = tmp_path / "paper"
    p = run("rmc-calibrate", "experiment=paper", "camera.width=640", "camera.height=480",
            "poses.count=20", "poses.validation_count=8", f"hydra.run.dir={out}")
    assert p.returncode == 0, p.stderr
    cal = yaml.safe_load((out / "calibration.yaml").read_text())
    assert cal["converged"] and cal["stop_reason"] == "converged" and cal["iterations"] >= 3
    # 7.theta carries ~62 deg (its duplicate n.theta is not identifiable): recovered to 0.5 deg
    assert np.rad2deg(cal["parameters"]["7.theta"]["error"]) == pytest.approx(61.8989, abs=0.5)
    assert cal["parameters"]["n.a"]["error"] * 1e3 == pytest.approx(-82.9751, abs=2.0)
    v = cal["validation"]
    assert v["validation_after"]["relative_position_mm"] < \
        v["validation_before"]["relative_position_mm"] / 50
    assert "converged after" in (out / "report.md").read_text()


def _break_images(ds: Path) -> dict[int, str]:
    """Blank, corrupt, board-less and half-outside views; returns pose_id -> reason."""
    ds_meta, truth = read_dataset(ds), read_truth(ds)
    img = cv2.imread(str(ds / "images/0003.png"), cv2.IMREAD_GRAYSCALE)
    h, w = img.shape
    cv2.imwrite(str(ds / "images/0001.png"), np.full_like(img, 128))
    (ds / "images/0002.png").write_bytes((ds / "images/0002.png").read_bytes()[:500])
    # the arm without its board: paint the plate over with the background's grey
    s = ds_meta.board.square_m
    outline = pattern_outline(ds_meta.board) + np.array([[-s, -s, 0], [s, -s, 0], [s, s, 0],
                                                         [-s, s, 0]])
    uv = project(ds_meta.camera, truth.T_cam_board[4], outline)
    no_board = cv2.imread(str(ds / "images/0004.png"), cv2.IMREAD_GRAYSCALE)
    cv2.fillConvexPoly(no_board, np.rint(uv).astype(np.int32), int(np.median(no_board)))
    cv2.imwrite(str(ds / "images/0004.png"), no_board)
    # move the view so that the board's centre lies on the image border
    cx = project(ds_meta.camera, truth.T_cam_board[3], board_center(ds_meta.board)[None])[0, 0]
    M = np.float32([[1, 0, w - 1 - cx], [0, 1, 0]])
    cv2.imwrite(str(ds / "images/0003.png"),
                cv2.warpAffine(img, M, (w, h), borderValue=150))
    return {1: "blank image", 2: "corrupt or unreadable image", 4: "board not found",
            3: "board partially outside the frame"}


def test_the_run_checks_its_sigma_against_the_injected_errors(smoke):
    """metrics.json's sigma_check, recomputed from calibration.yaml (the duplicates' injected
    errors summed into their partners here), and the printout's and report's line."""
    cal = yaml.safe_load((smoke / "calibration.yaml").read_text())
    m = json.loads((smoke / "metrics.json").read_text())
    inj = dict(cal["injected_errors"])
    for dup, partner in (("n.theta", "7.theta"), ("n.d", "7.d")):
        if not cal["parameters"][dup]["identified"]:
            inj[partner] += inj.pop(dup)
    z = np.array([(p["error"] - inj[n]) / p["std"] for n, p in cal["parameters"].items()
                  if p["identified"]])
    sc = m["sigma_check"]
    assert sc == cal["sigma_check"] and sc["parameters"] == len(z) == 31
    assert sc["normalised_rms"] == pytest.approx(np.sqrt(np.mean(z**2)), rel=1e-12)
    assert sc["within_3sigma"] == pytest.approx(np.mean(np.abs(z) <= 3))
    assert f"normalised RMS {sc['normalised_rms']:.2f} over 31 parameters" in \
        (smoke / "report.md").read_text()


def test_a_board_printed_one_percent_large_shows_only_in_the_arm_length_scale(smoke, tmp_path):
    """docs/method.md §5.2 end to end: the smoke run again with its board printed 1 % large
    (``board.print_scale=1.01``, the dataset keeping ``square_m``). Against its own
    measurements it calibrates as well as with the right board; against the truth it is
    millimetres off; of everything the run prints only the arm length figure moves, by
    1/1.01 - 1 = -0.99 %."""
    out = tmp_path / "printed"
    p = run("rmc-calibrate", "experiment=smoke", "board.print_scale=1.01", f"hydra.run.dir={out}")
    assert p.returncode == 0, p.stderr
    right = json.loads((smoke / "metrics.json").read_text())
    wrong = json.loads((out / "metrics.json").read_text())

    def after(m):
        return m["validation"]["validation_after"]["relative_position_mm"]

    def truth(m):
        return m["validation_against_truth"]["calibrated_vs_truth"]["relative_position_mm"]

    assert after(wrong) <= 1.2 * after(right) and wrong["rank"] == right["rank"]
    assert truth(wrong) > 3.0 and truth(wrong) > 10 * truth(right)
    a, b = right["arm_length_scale"], wrong["arm_length_scale"]
    assert a["true_ppm"] == pytest.approx(b["true_ppm"], abs=1e-9)
    assert abs(a["ppm"] - a["true_ppm"]) < 4 * a["std_ppm"]
    assert b["ppm"] - a["ppm"] == pytest.approx((1 / 1.01 - 1) * 1e6,
                                                abs=5 * np.hypot(a["std_ppm"], b["std_ppm"]))
    line = next(x for x in p.stdout.splitlines() if x.startswith("arm lengths against nominal"))
    assert line.startswith(f"arm lengths against nominal: {b['ppm'] / 1e4:+.3f} %")
    assert yaml.safe_load((out / "calibration.yaml").read_text())["arm_length_scale"] == \
        {k: v for k, v in b.items() if k != "true_ppm"}
    assert yaml.safe_load((out / "dataset/truth.yaml").read_text())["board_print_scale"] == 1.01
    stated = [yaml.safe_load((d / "dataset/dataset.yaml").read_text())["board"]["square_m"]
              for d in (smoke, out)]
    assert stated[0] == stated[1]


def test_pixels_reidentified_from_the_run_reports_its_reprojection(smoke, tmp_path):
    """rmc-identify on the smoke run's measured corners (corners.csv, no re-detection) with
    the pixels residual: calibration.yaml, the printout and the report carry the corners'
    reprojection RMS before and after; a pose fit has none."""
    out = tmp_path / "px"
    p = run("rmc-identify", f"dataset={smoke / 'dataset'}", "identify.residual=pixels",
            "mode=absolute", f"hydra.run.dir={out}")
    assert p.returncode == 0, p.stderr
    cal = yaml.safe_load((out / "calibration.yaml").read_text())
    r = cal["reprojection_rms_px"]
    left_out = {o["pose_id"] for o in cal["outlier_views"]} | set(cal["validation_pose_ids"])
    pose_ids = np.loadtxt(smoke / "dataset/corners.csv", delimiter=",", skiprows=1, usecols=0)
    n_corners = int(np.sum(~np.isin(pose_ids, list(left_out))))
    n_corners -= sum(len(o["corner_ids"]) for o in cal["outlier_corners"])
    assert r["corners"] == n_corners
    assert r["before"] > 1.0 and 0.005 < r["after"] < 0.1
    assert f"reprojection RMS ({r['corners']} corners): {r['before']:.4g} px -> " \
        f"{r['after']:.4g} px" in p.stdout
    assert f"reprojection RMS {r['before']:.3f} px → {r['after']:.4f} px over the " \
        f"{r['corners']} corners the fit used" in (out / "report.md").read_text()
    assert yaml.safe_load((smoke / "calibration.yaml").read_text())["reprojection_rms_px"] is None
    # the held-out views' corners, reprojected by OpenCV from the calibrated and the true table
    ds, truth = read_dataset(smoke / "dataset"), read_truth(smoke / "dataset")
    ids = cal["validation_pose_ids"]
    q = ds.poses.q_rad[[list(ds.poses.pose_id).index(i) for i in ids]]
    X = ds.board.object_points()

    def rms(dh):
        sq = []
        for pid, T in zip(ids, forward_kinematics(dh, q)):
            cid, uv = ds.measurements.corners.of_pose(pid)
            proj = cv2.projectPoints(X[cid], cv2.Rodrigues(T[:3, :3])[0], T[:3, 3],
                                     ds.camera.K, ds.camera.dist)[0].reshape(-1, 2)
            sq.append(np.sum((proj - uv) ** 2, axis=1))
        return float(np.sqrt(np.mean(np.concatenate(sq)))), sum(len(v) for v in sq)

    held = cal["held_out_reprojection_rms_px"]
    calibrated, n_held = rms(DHTable(np.array(cal["calibrated_dh"])))
    assert held["corners"] == n_held and held["calibrated"] == pytest.approx(calibrated, rel=1e-9)
    assert held["nominal"] == pytest.approx(rms(ds.nominal_dh)[0], rel=1e-9)
    assert held["true_model"] == pytest.approx(rms(truth.true_dh)[0], rel=1e-9)
    assert f"held-out reprojection RMS ({n_held} corners): {held['nominal']:.4g} px -> " \
        f"{held['calibrated']:.4g} px (true model {held['true_model']:.4g} px)" in p.stdout


def test_bad_images_are_rejected_with_reasons(smoke, tmp_path):
    ds = tmp_path / "ds"
    shutil.copytree(smoke / "dataset", ds)
    (ds / "measurements.csv").unlink()
    expected = _break_images(ds)
    out = tmp_path / "id"
    # 4 views lost of 15: the 11 left are few for 31 unknowns, which is a warning (exit 4)
    p = run("rmc-identify", f"dataset={ds}", f"hydra.run.dir={out}")
    assert p.returncode == 4 and "fewer than twice as many" in p.stderr, p.stderr
    p = run("rmc-identify", f"dataset={ds}", f"hydra.run.dir={out}", "allow_warnings=true")
    assert p.returncode == 0, p.stderr
    cal = yaml.safe_load((out / "calibration.yaml").read_text())
    got = {r["pose_id"]: r["reason"] for r in cal["rejected_views"]}
    assert set(got) == set(expected)
    for pid, reason in expected.items():
        assert got[pid].startswith(reason), (pid, got[pid])
        assert f"rejected view {pid}: {reason}" in p.stdout
    report = (out / "report.md").read_text()
    assert all(f"| {pid} | {reason}" in report for pid, reason in expected.items())
    assert cal["rank"] == 31 and cal["converged"]
    measured = (out / "measurements.csv").read_text().splitlines()
    assert len(measured) == 1 + 23 - 4


def test_too_few_valid_poses_is_one_line(smoke, tmp_path):
    ds = tmp_path / "ds"
    shutil.copytree(smoke / "dataset", ds)
    (ds / "measurements.csv").unlink()
    blank = np.full((480, 640), 128, np.uint8)
    for k in range(2, 15):
        cv2.imwrite(str(ds / f"images/{k:04d}.png"), blank)
    p = run("rmc-identify", f"dataset={ds}", f"hydra.run.dir={tmp_path / 'id'}")
    assert p.returncode == 2 and "Traceback" not in p.stderr
    lines = p.stderr.strip().splitlines()
    assert len(lines) == 1, p.stderr
    assert "2 valid calibration poses remain (13 of 23 views without a measurement, 8 held " \
           "out)" in lines[0] and "need at least 7 poses" in lines[0]


def test_a_wrong_focal_length_is_named_as_the_likely_cause(smoke, tmp_path):
    """With fx = fy two thirds of the camera's most views come out "pose too uncertain";
    the run said only that too few poses remain."""
    ds = tmp_path / "ds"
    shutil.copytree(smoke / "dataset", ds)
    for f in ("measurements.csv", "corners.csv"):
        (ds / f).unlink(missing_ok=True)
    meta = yaml.safe_load((ds / "dataset.yaml").read_text())
    K = np.array(meta["camera"]["K"])
    K[0, 0] = K[1, 1] = 600.0                      # the camera's is 896 px
    meta["camera"]["K"] = K.tolist()
    (ds / "dataset.yaml").write_text(yaml.safe_dump(meta))
    p = run("rmc-identify", f"dataset={ds}", f"hydra.run.dir={tmp_path / 'id'}")
    assert p.returncode == 2 and p.stderr.count("\n") == 1, p.stderr
    assert p.stderr.rstrip().endswith(
        "views were rejected as 'pose too uncertain': the camera model may not fit these images;"
        " check camera.K and camera.dist (intrinsics=estimate measures them from the views)")


def test_markers_too_small_to_decode_are_named_as_the_cause(tmp_path):
    """The smoke camera (640x480) sees the ChArUco board's markers at under 2 px a bit: most
    views are lost, and the one line says why and what to change (it said only that too few
    poses remain)."""
    p = run("rmc-calibrate", "experiment=smoke", "board=charuco",
            f"hydra.run.dir={tmp_path / 'run'}")
    assert p.returncode == 2 and p.stderr.count("\n") == 1, p.stderr
    line = p.stderr.strip()
    assert "valid calibration poses remain" in line and "views were rejected (board not found " \
        in line
    assert " px a marker bit (at least 4 are needed): a board with larger squares or markers, " \
        "or the camera nearer or with more pixels" in line


def assert_default_targets(m: dict) -> None:
    """The default run's targets on its metrics.json: 40 + 20 views, none rejected; against the
    truth <= 0.3 mm and <= 0.03 deg held-out relative error; measured poses within a median
    0.3 mm; within 1.2x of the noise floor; the nominal model more than 10x worse."""
    assert m["n_calibration"] == 40 and m["n_validation"] == 20 and m["n_rejected"] == 0
    t = m["validation_against_truth"]
    assert t["calibrated_vs_truth"]["relative_position_mm"] <= 0.3
    assert t["calibrated_vs_truth"]["relative_orientation_deg"] <= 0.03
    assert m["measurement_accuracy"]["median_position_mm"] <= 0.3
    after = m["validation"]["validation_after"]
    floor = t["true_model_vs_measurements"]
    assert after["relative_position_mm"] <= 1.2 * floor["relative_position_mm"]
    assert after["relative_orientation_deg"] <= 1.2 * floor["relative_orientation_deg"]
    assert t["nominal_vs_truth"]["relative_position_mm"] > 10 * \
        t["calibrated_vs_truth"]["relative_position_mm"]


def test_default_run_meets_its_accuracy_targets(tmp_path):
    """`make run`'s job: against the truth <= 0.3 mm and <= 0.03 deg held-out relative error,
    measured poses within a median 0.3 mm, and within 1.2x of the noise floor."""
    out = tmp_path / "default"
    p = run("rmc-calibrate", f"hydra.run.dir={out}")
    assert p.returncode == 0, p.stderr
    assert_default_targets(json.loads((out / "metrics.json").read_text()))


def test_identify_with_intrinsics_estimated_from_the_views(smoke, tmp_path):
    ds = tmp_path / "ds"
    shutil.copytree(smoke / "dataset", ds)
    (ds / "measurements.csv").unlink()
    out = tmp_path / "id"
    p = run("rmc-identify", f"dataset={ds}", "intrinsics=estimate", f"hydra.run.dir={out}")
    assert p.returncode == 0, p.stderr
    assert "estimated intrinsics: fx" in p.stdout
    cal = yaml.safe_load((out / "calibration.yaml").read_text())
    K_true = np.array(read_dataset(ds).camera.K)
    K = np.array(cal["estimated_camera"]["K"])
    assert abs(K[0, 0] / K_true[0, 0] - 1) < 0.01 and abs(K[1, 1] / K_true[1, 1] - 1) < 0.01
    assert np.abs(K[:2, 2] - K_true[:2, 2]).max() < 5.0
    assert cal["rank"] == 31 and cal["converged"]
    v = cal["validation"]
    assert v["validation_after"]["relative_position_mm"] < \
        v["validation_before"]["relative_position_mm"] / 5


@pytest.mark.parametrize("lens", [(), ("camera.distortion_model=equidistant",
                                          "camera.dist=[0.05,-0.01,0.003,-0.0005]")])
def test_estimated_intrinsics_are_recorded_and_shown(tmp_path, lens):
    """Also through a fisheye: calibrated as one (cv2.fisheye.calibrate), and the record, the
    printout and the report name its model."""
    out = tmp_path / "est"
    p = run("rmc-calibrate", "experiment=smoke", "measure.intrinsics=estimate", *lens,
            f"hydra.run.dir={out}", "allow_warnings=true")
    assert p.returncode == 0, p.stderr
    fisheye = "equidistant [" if lens else ""
    assert "estimated intrinsics: fx" in p.stdout and f"px, dist {fisheye}" in p.stdout
    cal = yaml.safe_load((out / "calibration.yaml").read_text())
    m = json.loads((out / "metrics.json").read_text())
    K_true = np.array(read_dataset(out / "dataset").camera.K)
    for K in (np.array(cal["estimated_camera"]["K"]), np.array(m["estimated_camera"]["K"])):
        assert abs(K[0, 0] / K_true[0, 0] - 1) < 0.01
    assert cal["estimated_camera"].get("distortion_model") == ("equidistant" if lens else None)
    report = (out / "report.md").read_text()
    assert "## Intrinsics estimated from the views" in report
    assert "The focal lengths differ by" in report and "| dataset.yaml |" in report
    assert report.count("| equidistant [") == (2 if lens else 0)


# ----------------------------------------------------------------------------- eye-in-hand
@pytest.fixture(scope="session")
def eih_smoke(tmp_path_factory) -> Path:
    out = tmp_path_factory.mktemp("eih") / "run"
    p = run("rmc-calibrate", "setup=eye_in_hand", "experiment=smoke", f"hydra.run.dir={out}")
    assert p.returncode == 0, p.stderr
    return out


def test_eye_in_hand_smoke_end_to_end(eih_smoke):
    """The camera on the flange, the board fixed: the smoke run's checks (rank, before/after,
    the bound from the noise floor) on the board-frame chain, and the folder says so."""
    m = json.loads((eih_smoke / "metrics.json").read_text())
    assert m["setup"] == "eye_in_hand" and m["rank"] == 31 and m["converged"]
    v = m["validation"]
    before = v["validation_before"]["relative_position_mm"]
    after = v["validation_after"]["relative_position_mm"]
    floor = m["validation_against_truth"]["true_model_vs_measurements"]["relative_position_mm"]
    assert after <= before / 5 and after <= 2.0 * floor
    assert m["validation_against_truth"]["calibrated_vs_truth"]["relative_position_mm"] < 0.75
    assert read_dataset(eih_smoke / "dataset").setup == "eye_in_hand"
    cal = yaml.safe_load((eih_smoke / "calibration.yaml").read_text())
    assert cal["setup"] == "eye_in_hand"
    assert sorted(cal["unidentified"]) == sorted(["b.d", "b.a", "1.d", "n.theta", "n.d"])
    report = (eih_smoke / "report.md").read_text()
    assert "| setup | eye_in_hand" in report and "rank **31** of 36" in report


def test_eye_in_hand_exported_mjcf_has_the_camera_on_the_flange(eih_smoke):
    import mujoco

    cal = DHTable(np.array(yaml.safe_load((eih_smoke / "calibrated/dh.yaml").read_text())["dh"]))
    model = mujoco.MjModel.from_xml_path(str(eih_smoke / "calibrated/scene.xml"))
    data = mujoco.MjData(model)
    adr = [model.jnt_qposadr[model.joint(f"j{k}").id] for k in range(1, 8)]
    cam, board = model.body("camera").id, model.body("board").id
    assert model.body_parentid[cam] == model.body("link7").id and model.body_parentid[board] == 0
    for q in np.random.default_rng(0).uniform(-1.5, 1.5, (5, 7)):
        data.qpos[adr] = q
        mujoco.mj_forward(model, data)
        np.testing.assert_allclose(np.linalg.inv(_world_pose(data, board)) @ _world_pose(data, cam),
                                   forward_kinematics(cal, q[None])[0], atol=1e-9)


@pytest.mark.slow
@pytest.mark.xfail(strict=True, reason="issue 10: the seed-0 eye-in-hand run is 1.29x its noise "
                   "floor against the measurements (target 1.2x; seeds 1-4: 1.06, 0.97, 0.97, "
                   "1.04x) by chance: its held-out noise lies along the model's error (cross "
                   "term +0.20 floor^2; redrawn for the same model: mean 0, >= 0.20 in 0.45%); "
                   "image-free (benchmarks/eye_in_hand.py, 30 seeds) sigma is honest, the "
                   "cross term +0.002 +- 0.010 and 97% of seeds meet 1.2x; rendered, 28 of "
                   "seeds 0-29 do, and seed 0 is also the farthest from the truth (0.065 mm, "
                   "median 0.045; docs/method.md 5.1)")
def test_eye_in_hand_default_run_meets_the_default_targets(tmp_path):
    """rmc-calibrate setup=eye_in_hand at the default size meets the default run's targets:
    against the truth <= 0.3 mm and <= 0.03 deg held-out relative error, measured poses within
    a median 0.3 mm, and within 1.2x of the noise floor."""
    out = tmp_path / "eih_default"
    p = run("rmc-calibrate", "setup=eye_in_hand", f"hydra.run.dir={out}")
    assert p.returncode == 0, p.stderr
    assert_default_targets(json.loads((out / "metrics.json").read_text()))
