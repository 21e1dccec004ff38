"""Benchmark of rmc.measure on synthetic 1280x960 views: time per view and accuracy.

Prints one JSON object per line:

* ``detect``: ms per view and corner error (RMS over the corners of the distance to the
  projection of the true corners, px) for ``coarse_to_fine`` (locate at half resolution,
  ``cornerSubPix`` at full resolution) and ``sb_accuracy`` (``findChessboardCornersSB`` with
  ``CALIB_CB_ACCURACY`` on the full image);
* ``pnp``: ms per view of :func:`rmc.measure.estimate_pose` and its pose error (mm, deg);
* ``measure_views``: wall-clock ms per view of the whole batch (PNG files in, poses out) in
  this process and in a process pool;
* ``condition`` (``--conditions``): the domain-randomised grid (`CONDITIONS`: both chessboard
  phases and ChArUco, distortion on/off, a fisheye, blur 0-1.5 px, noise 0-4 grey levels,
  light jitter, an arm occluding the board, glare): accepted share, per-corner error against
  the true projection (median, p95, max, px, over the corners the accepted views gave),
  per-view pose error (median, p95, max, mm and deg), the share of accepted views within 3
  sigma of their own covariance (``e^T C^-1 e <= chi2_6(0.9973) = 20.06``) and the Mahalanobis
  distance
  ``sqrt(e^T C^-1 e)`` (median, p95, max; about 2.3 median if the covariances were exact, less
  where they are conservative), wall-clock and CPU ms per view (one
  process, one OpenCV thread, image array to pose; on a shared machine the CPU time is the
  cost);
* ``rendered`` (``--rendered``): the same figures for views that ``sim`` renders (MuJoCo) of a
  rig config: the default, or a hard scenario of ``configs/experiment`` (docs/measurement.md),
  with the nominal model's predictions, and how many views hiding corners were measured.

Per-view timings use one OpenCV thread (``--threads``), i.e. the cost on one core. Views are
rendered exactly by ``tests/rmc/synthetic_chessboard.py`` (board 9x6 corners, 35 mm squares,
1.5-2.5 m away, tilts up to 40 deg, grey-level noise sigma 1).

    .venv/bin/python benchmarks/measure.py [--views 12] [--threads 1] [--conditions [NAME ...]]
        [--rendered [default|hard_sharp|hard_lens|hard_fisheye|hard_charuco ...]]
"""

from __future__ import annotations

import argparse
import importlib.util
import json
import sys
import tempfile
import time
from dataclasses import dataclass
from pathlib import Path

import cv2
import numpy as np

from rmc.camera import BoardSpec, CameraIntrinsics, project
from rmc.geometry import invert, pose_vector, so3_exp, so3_log
from rmc.measure import detect_corners, estimate_pose, measure_views
from rmc.targets import CharucoSpec

ROOT = Path(__file__).resolve().parents[1]


def _synth():
    path = ROOT / "tests" / "rmc" / "synthetic_chessboard.py"
    spec = importlib.util.spec_from_file_location("synthetic_chessboard", path)
    mod = importlib.util.module_from_spec(spec)
    sys.modules["synthetic_chessboard"] = mod
    spec.loader.exec_module(mod)
    return mod


@dataclass(frozen=True)
class Condition:
    """One cell of the benchmark grid.

    ``target``: ``white`` / ``black`` (chessboard phase, measured with ``origin_square:
    auto``), ``charuco`` (35 mm squares, 26 mm markers) or ``charuco40`` (40 / 28 mm);
    ``dist``: k1 = -0.2 lens; ``fisheye``: an equidistant lens of the same focal length
    (k = 0.05, -0.01, 0.003, -0.0005), measured through its own model; ``blur_px``: Gaussian
    blur sigma;
    ``noise``: grey-level noise sigma; ``light``: per-view gain jitter (uniform +-);
    ``occluded``: an arm (a 50-90 px bar) across the board in every view; ``glare``: a
    specular highlight on the board in every view (`glare_params`).
    """

    name: str
    target: str = "white"
    dist: bool = False
    fisheye: bool = False
    blur_px: float = 0.0
    noise: float = 1.0
    light: float = 0.0
    occluded: bool = False
    glare: bool = False


def glare_params(rng: np.random.Generator) -> tuple[tuple[float, float], float, float]:
    """A seeded specular highlight for `synthetic_chessboard.add_highlight`: semi-axes 20-60
    px, turned at random, peak 80-200 grey levels (its core saturates)."""
    a, b = rng.uniform(20, 60, 2)
    ang, peak = rng.uniform(0, np.pi), rng.uniform(80, 200)
    return (float(a), float(b)), float(ang), float(peak)


CONDITIONS = (
    Condition("white"),
    Condition("black", "black"),
    Condition("charuco", "charuco"),
    Condition("noise0", noise=0.0),
    Condition("white_dist", dist=True),
    Condition("charuco_dist", "charuco", dist=True),
    Condition("blur0.6_noise1.5_light", blur_px=0.6, noise=1.5, light=0.2),
    Condition("blur1_noise2", blur_px=1.0, noise=2.0),
    Condition("blur1.5_noise4", blur_px=1.5, noise=4.0),
    Condition("white_occluded", occluded=True),
    Condition("charuco_occluded", "charuco", occluded=True),
    Condition("black_dist_blur0.6_noise1.5_light", "black", dist=True, blur_px=0.6, noise=1.5,
              light=0.2),
    Condition("charuco40", "charuco40"),
    Condition("charuco40_dist_blur0.6_noise1.5_light_occluded", "charuco40", dist=True,
              blur_px=0.6, noise=1.5, light=0.2, occluded=True),
    Condition("white_glare", glare=True),
    Condition("charuco_glare", "charuco", glare=True),
    Condition("white_fisheye", fisheye=True),
    Condition("charuco_fisheye", "charuco", fisheye=True),
)
FISHEYE_D = (0.05, -0.01, 0.003, -0.0005)
CHESSBOARD = BoardSpec(9, 6, 0.035)
CHARUCO = CharucoSpec((10, 7), 0.035, 0.026, "DICT_5X5_100")
# the board scenario (c) prints for 2 m (docs/measurement.md): 6 mm of paper around a corner
CHARUCO_2M = CharucoSpec((10, 7), 0.040, 0.028, "DICT_5X5_100")
CHI2_6_3SIGMA = 20.06  # chi-square quantile, 6 dof, 0.9973


def _quantiles(x: list[float], scale: float = 1.0, nd: int = 4) -> dict:
    if not x:
        return {"median": None, "p95": None, "max": None}
    a = np.asarray(x) * scale
    return {"median": round(float(np.median(a)), nd), "p95": round(float(np.quantile(a, 0.95)), nd),
            "max": round(float(a.max()), nd)}


def run_condition(cond: Condition, n_views: int, seed: int = 0, synth=None) -> dict:
    """Render ``n_views`` seeded views of ``cond``, measure them, and compare with the truth."""
    views, truth, pred, camera, board = render_condition(cond, n_views, seed, synth)
    measured_board = board if isinstance(board, CharucoSpec) else board.with_origin_square("auto")
    t0, c0 = time.perf_counter(), time.process_time()
    res = measure_views(views, measured_board, camera, T_cam_board_pred=pred,
                        workers=1, progress=False)
    ms = 1e3 * (time.perf_counter() - t0) / n_views
    cpu_ms = 1e3 * (time.process_time() - c0) / n_views
    return {"bench": "condition", "condition": cond.name,
            **_figures(res, truth, camera, board.object_points(), n_views, ms, cpu_ms)}


def render_condition(cond: Condition, n_views: int, seed: int = 0, synth=None):
    """The seeded views of ``cond``: ``(views [(960, 1280) uint8], T_cam_board (n, 4, 4) true,
    T_cam_board_pred (n, 4, 4) 1 cm and 1 deg off, camera, board)``."""
    synth = synth or _synth()
    rng = np.random.default_rng([seed, sum(map(ord, cond.name))])
    K = CameraIntrinsics.from_fovy(1280, 960, 30.0).K
    camera = (CameraIntrinsics(1280, 960, K, FISHEYE_D, "equidistant") if cond.fisheye else
              CameraIntrinsics(1280, 960, K, [-0.2, 0.05, 0.0, 0.0, 0.0] if cond.dist else []))
    lens = {"fisheye": np.array(FISHEYE_D)} if cond.fisheye else {}
    charuco = {"charuco": CHARUCO, "charuco40": CHARUCO_2M}.get(cond.target)
    board = charuco or CHESSBOARD.with_origin_square(cond.target)
    X = board.object_points()
    centre = X.mean(axis=0)
    views, truth, pred = [], [], []
    for k in range(n_views):
        a, tilt = rng.uniform(0, 2 * np.pi), 40.0 * np.sqrt(rng.uniform())
        T = synth.board_pose(rng.uniform(1.6, 2.4), tilt * np.cos(a), tilt * np.sin(a),
                             rng.uniform(-180, 180), tuple(rng.uniform(-0.15, 0.15, 2)))
        T[:3, 3] -= T[:3, :3] @ centre  # the board's centre where board_pose puts the origin
        gain = 1.0 + rng.uniform(-cond.light, cond.light)
        occ = []
        if cond.occluded:
            c = project(camera, T, X[rng.integers(len(X))][None])[0]
            w, ang = rng.uniform(50, 90), rng.uniform(0, np.pi)
            d = np.array([np.cos(ang), np.sin(ang)])
            n = np.array([-d[1], d[0]]) * w / 2
            occ = [np.array([c - 2000 * d - n, c - 2000 * d + n, c + n, c - n])]
        img = synth.render_view(CameraIntrinsics(1280, 960, K) if cond.fisheye else camera,
                                board, T, supersample=4, black=25 * gain, white=225 * gain,
                                background=110 * gain, noise_sigma=cond.noise,
                                blur_sigma_px=cond.blur_px, seed=int(rng.integers(1 << 30)),
                                occluders=occ, **lens)
        if cond.glare:
            c = project(camera, T, X[rng.integers(len(X))][None])[0]
            img = synth.add_highlight(img, c, *glare_params(rng))
        views.append(img)
        truth.append(T)
        u, w = rng.normal(size=3), rng.normal(size=3)  # a nominal prediction 1 cm, 1 deg off
        Tp = T.copy()
        Tp[:3, 3] += 0.01 * u / np.linalg.norm(u)
        Tp[:3, :3] = so3_exp(np.deg2rad(1.0) * w / np.linalg.norm(w)) @ T[:3, :3]
        pred.append(Tp)
    return views, np.array(truth), np.array(pred), camera, board


def _figures(res, truth: np.ndarray, camera: CameraIntrinsics, X: np.ndarray, n_views: int,
             ms: float, cpu_ms: float) -> dict:
    """The per-condition figures of a `measure_views` result against the true poses."""
    corner_err, dp, da, within, maha = [], [], [], [], []
    for k, pid in enumerate(res.pose_id):
        T = truth[pid]
        seen = np.isfinite(res.corners_px[k]).all(axis=1)
        corner_err += np.linalg.norm(res.corners_px[k][seen] - project(camera, T, X[seen]),
                                     axis=1).tolist()
        dT = invert(T) @ res.T_cam_board[k]
        dp.append(float(np.linalg.norm(res.T_cam_board[k][:3, 3] - T[:3, 3])))
        da.append(float(np.rad2deg(np.linalg.norm(so3_log(dT[:3, :3])))))
        e = pose_vector(res.T_cam_board[k]) - pose_vector(T)
        m2 = float(e @ np.linalg.solve(res.covariance[k], e))
        within.append(m2 <= CHI2_6_3SIGMA)
        maha.append(float(np.sqrt(m2)))
    reasons: dict[str, int] = {}
    for r in res.rejections:
        reasons[r.reason.value] = reasons.get(r.reason.value, 0) + 1
    return {"views": n_views,
            "accepted_share": round(len(res.pose_id) / n_views, 3), "rejected": reasons,
            "corner_err_px": _quantiles(corner_err), "pose_err_mm": _quantiles(dp, 1e3, 3),
            "pose_err_deg": _quantiles(da, 1.0, 4),
            "within_3sigma": round(float(np.mean(within)), 3) if within else None,
            "mahalanobis": _quantiles(maha, 1.0, 2),
            "ms_per_view": round(ms, 1), "cpu_ms_per_view": round(cpu_ms, 1),
            "phase": None if res.phase is None else res.phase.to_mapping(),
            # corners the detector found in the measured views but their poses left out
            "corners_left_out": None if res.corner_counts is None else
            res.corner_counts.summary(res.pose_id)["corners_left_out"]}


RENDERED = ("default", "hard_sharp", "hard_lens", "hard_fisheye", "hard_charuco")


def run_rendered(scenario: str, n_views: int, seed: int = 0) -> dict:
    """``n_views`` views of a rig config (``default`` or ``configs/experiment/<scenario>``)
    rendered by ``sim`` (MuJoCo), measured with the nominal model's predictions as
    ``rmc-calibrate`` does, and compared with the true poses."""
    import os

    os.environ.setdefault("MUJOCO_GL", "egl")
    from hydra import compose, initialize_config_dir

    from rmc.apps.calibrate import settings_from_config
    from rmc.dh import forward_kinematics
    from sim.config import CONFIG_DIR
    from sim.simulate import simulate_dataset

    overrides = [f"poses.count={n_views}", "poses.validation_count=0", f"seed={seed}",
                 "progress=false"] + ([] if scenario == "default" else
                                      [f"experiment={scenario}"])
    with initialize_config_dir(config_dir=str(CONFIG_DIR), version_base=None):
        s = settings_from_config(compose("rmc_calibrate", overrides=overrides))
    sim = simulate_dataset(s.robot, s.placement, s.camera, s.board, s.plate, s.noise, s.errors,
                           s.seed, n_views, view_limits=s.view_limits, occlusion=s.occlusion,
                           render_spec=s.render)
    pred = forward_kinematics(sim.nominal_dh, sim.q_commanded_rad)
    t0, c0 = time.perf_counter(), time.process_time()
    res = measure_views(list(sim.images), s.board, s.camera, T_cam_board_pred=pred, workers=1,
                        progress=False, min_corners=s.min_corners)
    ms = 1e3 * (time.perf_counter() - t0) / n_views
    cpu_ms = 1e3 * (time.process_time() - c0) / n_views
    hidden = np.asarray(sim.hidden_corners).sum(axis=1)
    measured = set(int(p) for p in res.pose_id)
    return {"bench": "rendered", "scenario": scenario,
            "views_hiding_corners": int((hidden > 0).sum()),
            "measured_of_views_hiding_corners": int(sum(hidden[p] > 0 for p in measured)),
            **_figures(res, np.asarray(sim.T_cam_board), s.camera, s.board.object_points(),
                       n_views, ms, cpu_ms)}


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--views", type=int, default=12)
    ap.add_argument("--threads", type=int, default=1, help="OpenCV threads for per-view timings")
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--conditions", nargs="*", default=None,
                    help="run the condition grid (all, or the names given) instead")
    ap.add_argument("--rendered", nargs="*", default=None,
                    help=f"views rendered by sim for rig configs ({', '.join(RENDERED)}; all "
                    "when none is named) instead")
    args = ap.parse_args()
    if args.rendered is not None:
        cv2.setNumThreads(args.threads)
        for name in args.rendered or RENDERED:
            print(json.dumps(run_rendered(name, args.views, args.seed)), flush=True)
        return
    synth = _synth()
    if args.conditions is not None:
        cv2.setNumThreads(args.threads)
        names = args.conditions or [c.name for c in CONDITIONS]
        for cond in CONDITIONS:
            if cond.name in names:
                print(json.dumps(run_condition(cond, args.views, args.seed, synth)), flush=True)
        return
    camera = CameraIntrinsics.from_fovy(1280, 960, 30.0)
    board = BoardSpec(9, 6, 0.035, "white")
    X = board.object_points()
    rng = np.random.default_rng(args.seed)
    views = []
    for k in range(args.views):
        a, tilt = rng.uniform(0, 2 * np.pi), 40.0 * np.sqrt(rng.uniform())
        T = synth.board_pose(rng.uniform(1.5, 2.5), tilt * np.cos(a), tilt * np.sin(a),
                             rng.uniform(-180, 180), tuple(rng.uniform(-0.15, 0.15, 2)), board)
        views.append((synth.render_view(camera, board, T, noise_sigma=1.0, seed=k), T))

    cv2.setNumThreads(args.threads)
    common = {"resolution": "1280x960", "views": len(views), "cv2_threads": args.threads}
    detections = {}
    for method in ("coarse_to_fine", "sb_accuracy"):
        ms, err, found = [], [], 0
        for img, T in views:
            t0 = time.perf_counter()
            det = detect_corners(img, board, camera=camera, T_cam_board_pred=T, method=method)
            ms.append(1e3 * (time.perf_counter() - t0))
            found += 1
            err.append(float(np.sqrt(np.mean(np.sum((det.corners_px - project(camera, T, X)) ** 2,
                                                    axis=1)))))
            detections.setdefault(method, []).append(det.corners_px)
        print(json.dumps({"bench": "detect", "method": method, **common,
                          "ms_per_view_mean": round(float(np.mean(ms)), 1),
                          "ms_per_view_max": round(float(np.max(ms)), 1),
                          "corner_rms_px_mean": round(float(np.mean(err)), 4),
                          "corner_rms_px_max": round(float(np.max(err)), 4)}))

    for method, corner_sets in detections.items():
        ms, dp_mm, dr_deg, rms = [], [], [], []
        for (_, T), corners in zip(views, corner_sets, strict=True):
            t0 = time.perf_counter()
            T_est, r = estimate_pose(corners, board, camera)
            ms.append(1e3 * (time.perf_counter() - t0))
            dT = invert(T) @ T_est
            dp_mm.append(1e3 * float(np.linalg.norm(T_est[:3, 3] - T[:3, 3])))
            dr_deg.append(float(np.rad2deg(np.linalg.norm(so3_log(dT[:3, :3])))))
            rms.append(r)
        print(json.dumps({"bench": "pnp", "corners_from": method, **common,
                          "ms_per_view_mean": round(float(np.mean(ms)), 2),
                          "position_err_mm_max": round(float(np.max(dp_mm)), 3),
                          "rotation_err_deg_max": round(float(np.max(dr_deg)), 4),
                          "reproj_rms_px_mean": round(float(np.mean(rms)), 4)}))

    with tempfile.TemporaryDirectory() as tmp:
        paths = []
        for k, (img, _) in enumerate(views):
            paths.append(Path(tmp) / f"{k:04d}.png")
            cv2.imwrite(str(paths[-1]), img)
        T_pred = np.array([T for _, T in views])
        for workers, threads in ((1, 1), (1, 2), (2, 1)):
            cv2.setNumThreads(threads)  # the pool's workers always use 1 thread each
            t0 = time.perf_counter()
            res = measure_views(paths, board, camera, T_cam_board_pred=T_pred, workers=workers,
                                progress=False)
            dt = time.perf_counter() - t0
            print(json.dumps({"bench": "measure_views", "workers": workers,
                              "cv2_threads": threads, "resolution": "1280x960",
                              "views": len(views), "measured": len(res.pose_id),
                              "ms_per_view": round(1e3 * dt / len(views), 1)}))


if __name__ == "__main__":  # the process pool re-imports this module
    main()
