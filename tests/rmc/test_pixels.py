"""Bundle adjustment from the raw corners (rmc.pixels): the analytic Jacobian against central
differences, noise-free recovery, honest sigma over seeds, the view test, and pixels against
PnP -> relative pose errors on the same noisy corners."""

import cv2
import numpy as np
import pytest
from simulated_views import corner_views

from conftest import random_q
from rmc.camera import CameraIntrinsics
from rmc.dh import IS_ANGLE, N_PARAMS, forward_kinematics
from rmc.geometry import pose_from_vector
from rmc.identify import IdentifyOptions, identify, structural_identifiability
from rmc.parameters import INTRINSICS_BLOCK, Parameters
from rmc.pixels import Pixels, camera_values, view_shape
from rmc.residuals import Observations, error_rms, pose_errors
from rmc.targets import BoardSpec

BOARD = BoardSpec(9, 6, 0.035)
PINHOLE = CameraIntrinsics.from_fovy(1280, 960, 30.0)
DISTORTED = CameraIntrinsics(1280, 960, PINHOLE.K, [-0.12, 0.06, 8e-4, -5e-4, 0.02])
# OpenCV's rational model (ROS's rational_polynomial: 8 coefficients)
RATIONAL = CameraIntrinsics(1280, 960, PINHOLE.K,
                            [-0.1, 0.05, 5e-4, -3e-4, 0.01, 0.05, -0.02, 0.01])
# a fisheye of 60 degrees across the height (its k from a real 150-degree lens, scaled up)
FISHEYE = CameraIntrinsics(1280, 960, CameraIntrinsics.from_fovy(1280, 960, 60.0).K,
                           [0.08, -0.05, 0.02, -0.01], "equidistant")


def _errors(rng, keep=None):
    d = np.where(IS_ANGLE, rng.normal(0, np.deg2rad(0.3), N_PARAMS),
                 rng.normal(0, 0.003, N_PARAMS))
    return d if keep is None else d * keep


def _true_camera(camera, rng):
    if camera.equidistant:
        c = camera_values(camera) + np.r_[rng.normal(0, 5, 4), rng.normal(0, 0.005, 4)]
    elif camera.dist.size == 8:
        c = camera_values(camera) + np.r_[rng.normal(0, 5, 4), rng.normal(0, 0.01, 2),
                                          rng.normal(0, 2e-4, 2), rng.normal(0, 0.005, 4)]
    else:
        c = camera_values(camera) + np.r_[rng.normal(0, 5, 4), rng.normal(0, 0.01, 2),
                                          rng.normal(0, 2e-4, 2), rng.normal(0, 0.005)]
    K = np.array([[c[0], 0, c[2]], [0, c[1], c[3]], [0, 0, 1.0]])
    return c, CameraIntrinsics(camera.width, camera.height, K, c[4:], camera.distortion_model)


@pytest.mark.parametrize("camera,free", [(PINHOLE, False), (DISTORTED, False),
                                         (DISTORTED, True), (FISHEYE, False), (FISHEYE, True),
                                         (RATIONAL, False), (RATIONAL, True)])
def test_jacobian_against_central_differences(nominal, wam, camera, free):
    rng = np.random.default_rng(1)
    q, _, corners = corner_views(rng, wam, nominal + _errors(rng), camera, BOARD, 6, 0.3)
    obs = Observations(q, forward_kinematics(nominal, q), corners=corners)
    kind = Pixels("free" if free else "fixed")
    params = kind.parameters(Parameters.from_dh(nominal + _errors(rng)), corners)
    n_cam = len(camera_values(camera))
    if free:  # away from the camera's own values, so that the intrinsics columns matter
        away = {9: (1e-4, -1e-4, 0.003), 8: (0.004, -0.002),
                12: (1e-4, -1e-4, 0.003, 0.01, -0.005, 0.002)}[n_cam]
        params = params + np.r_[np.zeros(N_PARAMS), 3.0, -2.0, 1.5, 1.0, 0.01, -0.01, away]
    e, J = kind.errors_and_jacobian(params, obs)
    assert J.shape == (2 * len(corners), N_PARAMS + (n_cam if free else 0))
    np.testing.assert_allclose(e, kind.errors(params, obs), atol=1e-12)
    h = np.full(params.size, 1e-7)
    if free:
        h[N_PARAMS:N_PARAMS + 4] = 1e-4     # px
    fd = np.empty_like(J)
    for k in range(params.size):
        step = np.zeros(params.size)
        step[k] = h[k]
        fd[:, k] = (kind.errors(params + (-step), obs) - kind.errors(params + step, obs)) \
            / (2 * h[k])
    scale = np.abs(fd).max(axis=0) + 1e-9
    assert np.max(np.abs(J - fd) / scale) < 1e-5


def test_structure_is_absolute(nominal, wam):
    rng = np.random.default_rng(2)
    _, _, corners = corner_views(rng, wam, nominal, PINHOLE, BOARD, 2)
    like = Observations(np.zeros((1, 7)), np.eye(4)[None], corners=corners.subset([0]))
    keep, rank = structural_identifiability(nominal, wam.joint_limits_rad, Pixels(), like=like)
    assert rank == 34
    names = np.array(Parameters.from_dh(nominal).names)
    assert sorted(names[~keep]) == ["n.d", "n.theta"]
    kind = Pixels("free")
    params = kind.parameters(Parameters.from_dh(nominal), corners)
    keep, rank = structural_identifiability(params, wam.joint_limits_rad, kind, like=like)
    assert rank == 34 + 9 and sorted(np.array(params.names)[~keep]) == ["n.d", "n.theta"]


@pytest.mark.parametrize("camera,free", [(DISTORTED, False), (DISTORTED, True),
                                         (FISHEYE, False), (FISHEYE, True), (RATIONAL, False)])
def test_noise_free_corners_recover_the_errors(nominal, wam, free, camera):
    rng = np.random.default_rng(3)
    keep, _ = structural_identifiability(nominal, wam.joint_limits_rad, "absolute")
    delta = _errors(rng, keep)
    c_true, cam_true = _true_camera(camera, rng) if free else (None, camera)
    # 16 views: full rank with room to spare (43 parameters, 1728 rows), a third of the time
    q, _, corners = corner_views(rng, wam, nominal + delta, camera, BOARD, 16,
                                 true_camera=cam_true)
    opts = IdentifyOptions(mode="absolute", residual="pixels",
                           intrinsics="free" if free else "fixed")
    res = identify(nominal, q, forward_kinematics(nominal, q), opts, wam.joint_limits_rad,
                   corners=corners)
    n_cam = len(camera_values(camera)) if free else 0
    assert res.converged and res.rank == 34 + n_cam and res.mode == "pixels"
    assert sorted(res.unidentified) == ["n.d", "n.theta"]
    np.testing.assert_allclose(res.error[:N_PARAMS], delta, atol=1e-9)
    if free:
        got = res.calibrated_parameters.block("intrinsics")
        assert np.all(np.abs(got - c_true) <= 1e-9 * np.maximum(1.0, np.abs(c_true)))
    assert res.sigma_hat < 1e-6 and res.outlier_views == ()


def test_free_rational_intrinsics_at_30_degrees_are_refused_by_the_rank(nominal, wam):
    """At r^2 < 0.1 the rational model's denominator trades off against its numerator (to first
    order only k1 - k4 is seen): from 16 noise-free views the data reach rank 44 of the 46 that
    generic poses give, and the fit is refused naming what it cannot identify, not run."""
    from rmc.exceptions import RankDeficiencyError

    rng = np.random.default_rng(3)
    _, cam_true = _true_camera(RATIONAL, rng)
    q, _, corners = corner_views(rng, wam, nominal, RATIONAL, BOARD, 16, true_camera=cam_true)
    with pytest.raises(RankDeficiencyError) as exc:
        identify(nominal, q, forward_kinematics(nominal, q),
                 IdentifyOptions(mode="absolute", residual="pixels", intrinsics="free"),
                 wam.joint_limits_rad, corners=corners)
    assert exc.value.rank < exc.value.expected_rank == 34 + 12
    assert set(exc.value.affected) <= {"k4", "k5", "k6"} and exc.value.affected


@pytest.mark.parametrize("outlier_p,camera", [(0.0, DISTORTED), (1e-3, DISTORTED),
                                               (1e-3, FISHEYE)])
@pytest.mark.parametrize("free", [False, True])
@pytest.mark.parametrize("seeds,views", [(8, 12), pytest.param(25, 20, marks=pytest.mark.slow)])
def test_pixel_sigma_is_honest(nominal, wam, free, seeds, views, outlier_p, camera):
    """0.1 px corner noise over seeded simulations: >= 95% of identified errors within 3
    sigma and normalised RMS in 0.8-1.25; the pixel noise is estimated from the residual.
    The fast variant (8 seeds x 12 views: about 300 normalised errors, the RMS known to
    +-5%) catches a sigma wrong by a third; the slow one has the full statistics. With the
    corner and view tests on (``outlier_p`` 1e-3) clean data keep the same sigma, through a
    fisheye too."""
    keep, _ = structural_identifiability(nominal, wam.joint_limits_rad, "absolute")
    z = []
    for seed in range(seeds):
        rng = np.random.default_rng(700 + seed)
        delta = _errors(rng, keep)
        c_true, cam_true = _true_camera(camera, rng) if free else (None, camera)
        q, _, corners = corner_views(rng, wam, nominal + delta, camera, BOARD, views, 0.1,
                                     true_camera=cam_true)
        res = identify(nominal, q, forward_kinematics(nominal, q),
                       IdentifyOptions(residual="pixels", intrinsics="free" if free else "fixed",
                                       outlier_p=outlier_p), corners=corners)
        assert res.sigma_hat == pytest.approx(0.1, rel=0.1)
        assert sum(len(o.corner_ids) for o in res.outlier_corners) <= 2
        truth = np.r_[delta, c_true - camera_values(camera)] if free else delta
        z.append(((res.error - truth) / res.std)[res.identified])
    z = np.concatenate(z)
    assert np.mean(np.abs(z) < 3) >= 0.95
    assert 0.8 < np.sqrt(np.mean(z**2)) < 1.25


def test_a_view_shifted_in_the_image_is_an_outlier(nominal, wam):
    rng = np.random.default_rng(4)
    q, _, corners = corner_views(rng, wam, nominal + _errors(rng), PINHOLE, BOARD, 40, 0.1)
    uv = corners.uv_px.copy()
    uv[corners.view == 9] += [1.5, -1.0]        # the whole view moved by ~2 px
    moved = type(corners)(corners.view, corners.corner_id, uv, corners.object_points_m,
                          corners.camera)
    res = identify(nominal, q, forward_kinematics(nominal, q), IdentifyOptions(residual="pixels"),
                   wam.joint_limits_rad, corners=moved, pose_id=np.arange(40) + 1)
    assert [o.pose_id for o in res.outlier_views] == [10]
    clean = identify(nominal, np.delete(q, 9, 0), forward_kinematics(nominal, np.delete(q, 9, 0)),
                     IdentifyOptions(residual="pixels"), wam.joint_limits_rad,
                     corners=moved.subset(np.delete(np.arange(40), 9)))
    np.testing.assert_allclose(res.error, clean.error, atol=1e-9)


def _pnp(corners, n):
    T = np.empty((n, 4, 4))
    for i in range(n):          # a test's reference route: OpenCV's PnP, view by view
        rows = corners.view == i
        ok, r, t = cv2.solvePnP(corners.object_points_m[corners.corner_id[rows]],
                                corners.uv_px[rows], corners.camera.K, corners.camera.dist,
                                flags=cv2.SOLVEPNP_ITERATIVE)
        assert ok
        T[i] = pose_from_vector(np.r_[t.ravel(), r.ravel()])
    return T


def test_pixels_beat_pnp_then_relative(nominal, wam):
    """Same noisy corners (0.15 px, distorted lens): bundle adjustment against PnP followed by
    relative pose errors; held-out relative position error against the truth, median over 5
    seeds."""
    keep, _ = structural_identifiability(nominal, wam.joint_limits_rad, "absolute")
    held = {"pixels": [], "pnp_relative": []}
    for seed in range(5):
        rng = np.random.default_rng(900 + seed)
        true = nominal + _errors(rng, keep)
        q, _, corners = corner_views(rng, wam, true, DISTORTED, BOARD, 40, 0.15)
        T_pnp = _pnp(corners, 40)
        px = identify(nominal, q, T_pnp, IdentifyOptions(residual="pixels"),
                      wam.joint_limits_rad, corners=corners)
        rel = identify(nominal, q, T_pnp, IdentifyOptions(mode="relative", weighting="none"),
                       wam.joint_limits_rad)
        q_val = random_q(wam, 60, rng)
        T_val = forward_kinematics(true, q_val)
        for name, r in (("pixels", px), ("pnp_relative", rel)):
            held[name].append(error_rms(pose_errors(r.calibrated, q_val, T_val, "relative"))[0])
    assert np.median(held["pixels"]) < 0.67 * np.median(held["pnp_relative"])


def test_pixels_needs_corners_and_the_block_names(nominal):
    with pytest.raises(ValueError, match="needs the detected corners"):
        Pixels().errors(Parameters.from_dh(nominal), Observations(np.zeros((1, 7)),
                                                                  np.eye(4)[None]))
    assert INTRINSICS_BLOCK.names == ("fx", "fy", "cx", "cy", "k1", "k2", "p1", "p2", "k3")
    with pytest.raises(ValueError, match="identify.intrinsics=free needs"):
        IdentifyOptions(intrinsics="free")


def test_corners_from_pose_ids_and_subsets():
    from rmc.pixels import CornerObservations

    X = BOARD.object_points()
    c = CornerObservations.from_pose_ids([30, 10, 20], [10, 10, 20, 99, 30],
                                         [0, 5, 7, 1, 53], np.arange(10.0).reshape(5, 2),
                                         X, PINHOLE)
    assert c.view.tolist() == [1, 1, 2, 0] and c.corner_id.tolist() == [0, 5, 7, 53]
    assert c.uv_px[:, 0].tolist() == [0.0, 2.0, 4.0, 8.0]       # pose 99 is not a view
    s = c.subset(np.array([2, 0]))
    assert s.view.tolist() == [0, 1] and s.corner_id.tolist() == [7, 53]


def _pnp_covariance(T, corners, sigma_px):
    """Covariance of each PnP pose in measurements.csv's ``[t, r]``: ``s^2 (Z^T Z)^-1`` of
    its corners' board-twist Jacobian, mapped from the left twist to the rotation vector by
    ``Jl^-1(r)`` (what the measurement will attach to each view)."""
    from rmc.geometry import skew, so3_left_jacobian_inv, so3_log
    from rmc.pixels import project_corners

    pr = project_corners(camera_values(corners.camera), 0.0, T, corners.view,
                         corners.object_points_m[corners.corner_id])
    Z = np.concatenate([pr.duv_dX, -pr.duv_dX @ skew(pr.X_rel)], axis=2)
    info = np.zeros((len(T), 6, 6))
    np.add.at(info, corners.view, np.einsum("kai,kaj->kij", Z, Z))
    M = np.zeros((len(T), 6, 6))
    M[:, :3, :3] = np.eye(3)
    M[:, 3:, 3:] = so3_left_jacobian_inv(so3_log(T[:, :3, :3]))
    return M @ (sigma_px**2 * np.linalg.inv(info)) @ np.swapaxes(M, 1, 2)


def test_pnp_weighted_by_its_covariance_matches_pixels(nominal, wam):
    """PnP poses weighted by their own covariance carry what the corners know to first order:
    weighted absolute is as good as bundle adjustment (and its variance factor is 1), both far
    better than unweighted absolute; median held-out absolute error over 5 seeds."""
    keep, _ = structural_identifiability(nominal, wam.joint_limits_rad, "absolute")
    held = {"pixels": [], "weighted": [], "unweighted": []}
    for seed in range(5):
        rng = np.random.default_rng(900 + seed)
        true = nominal + _errors(rng, keep)
        q, _, corners = corner_views(rng, wam, true, DISTORTED, BOARD, 40, 0.15)
        T_pnp = _pnp(corners, 40)
        # independent corners (no joint noise here): the bundle adjustment PnP's covariance
        # linearises
        runs = {"pixels": identify(nominal, q, T_pnp, IdentifyOptions(residual="pixels",
                                                                      weighting="none"),
                                   wam.joint_limits_rad, corners=corners),
                "weighted": identify(nominal, q, T_pnp, IdentifyOptions(mode="absolute"),
                                     wam.joint_limits_rad,
                                     covariance=_pnp_covariance(T_pnp, corners, 0.15)),
                "unweighted": identify(nominal, q, T_pnp, IdentifyOptions(
                    mode="absolute", weighting="none"), wam.joint_limits_rad)}
        assert runs["weighted"].weighting == "per_view"
        assert 0.6 < runs["weighted"].variance_factor < 1.5
        q_val = random_q(wam, 60, rng)
        T_val = forward_kinematics(true, q_val)
        for name, r in runs.items():
            held[name].append(error_rms(pose_errors(r.calibrated, q_val, T_val, "absolute"))[0])
    med = {k: np.median(v) for k, v in held.items()}
    assert med["pixels"] <= 1.02 * med["weighted"]
    assert med["weighted"] < 0.3 * med["unweighted"]


def test_joint_noise_weighted_corners_keep_sigma_honest(nominal, wam):
    """Joint noise of 1e-4 rad moves all corners of a view together: unweighted, sigma is
    three times too small; weighted (the view's rows share ``b B_v B_v^T``) the components
    come out (0.1 px, 1e-4 rad), sigma is honest and the held-out error lower (5 seeds)."""
    keep, _ = structural_identifiability(nominal, wam.joint_limits_rad, "absolute")
    z = {"none": [], "per_view": []}
    held = {"none": [], "per_view": []}
    comps = []
    for seed in range(5):
        rng = np.random.default_rng(900 + seed)
        delta = _errors(rng, keep)
        true = nominal + delta
        q, _, corners = corner_views(rng, wam, true, PINHOLE, BOARD, 24, 0.1)
        q_reported = q - rng.normal(0, 1e-4, q.shape)
        q_val = random_q(wam, 50, rng)
        for w in z:
            res = identify(nominal, q_reported, forward_kinematics(nominal, q_reported),
                           IdentifyOptions(residual="pixels", weighting=w, outlier_p=0.0),
                           corners=corners)
            z[w].append(((res.error - delta) / res.std)[res.identified])
            held[w].append(error_rms(pose_errors(res.calibrated, q_val,
                                                 forward_kinematics(true, q_val)))[0])
            if w == "per_view":
                comps.append((res.sigma_hat, res.joint_sigma_rad))
    zw, zn = np.concatenate(z["per_view"]), np.concatenate(z["none"])
    assert np.mean(np.abs(zw) < 3) >= 0.95 and 0.8 < np.sqrt(np.mean(zw**2)) < 1.25
    assert np.sqrt(np.mean(zn**2)) > 2.0          # what the unweighted fit claims
    px, joint = np.median(comps, axis=0)
    assert px == pytest.approx(0.1, rel=0.1) and joint == pytest.approx(1e-4, rel=0.15)
    assert np.median(held["per_view"]) < np.median(held["none"])


def test_views_with_unlike_corner_noise_keep_sigma_honest(nominal, wam, monkeypatch):
    """Each view's corners with their own noise (0.02-0.55 px, 30 times in variance) and 1e-4
    rad of joint noise: each view's weight follows its own scatter (``ln rho_v`` off the truth
    by its sampling spread), sigma is honest over 8 seeds, no view is called an outlier, and
    the held-out error is lower than with one pixel variance for every view."""
    import rmc.pixels as pixels

    keep, _ = structural_identifiability(nominal, wam.joint_limits_rad, "absolute")
    z, held, shape_err, views_out = [], {"own": [], "one": []}, [], 0
    for seed in range(8):
        rng = np.random.default_rng(1700 + seed)
        delta = _errors(rng, keep)
        true = nominal + delta
        q, _, corners = corner_views(rng, wam, true, PINHOLE, BOARD, 24, 0.0)
        var_v = (0.1 * np.exp(rng.uniform(-1.7, 1.7, 24))) ** 2
        uv = corners.uv_px + rng.normal(size=corners.uv_px.shape) \
            * np.sqrt(var_v[corners.view])[:, None]
        noisy = type(corners)(corners.view, corners.corner_id, uv, corners.object_points_m,
                              corners.camera)
        q_reported = q - rng.normal(0, 1e-4, q.shape)
        q_val = random_q(wam, 50, rng)
        T0 = forward_kinematics(nominal, q_reported)
        for kind in held:
            seen = {}

            def shape(s, dof, kind=kind, seen=seen):   # "one": every view's rho is 1
                seen["rho"] = view_shape(s, dof)
                return seen["rho"] if kind == "own" else np.ones_like(s)

            monkeypatch.setattr(pixels, "view_shape", shape)
            res = identify(nominal, q_reported, T0, IdentifyOptions(residual="pixels"),
                           corners=noisy)
            held[kind].append(error_rms(pose_errors(res.calibrated, q_val,
                                                    forward_kinematics(true, q_val)))[0])
            if kind == "own":
                z.append(((res.error - delta) / res.std)[res.identified])
                views_out += len(res.outlier_views)
                rel = seen["rho"] / np.exp(np.mean(np.log(seen["rho"])))
                shape_err.append(np.log(rel) - np.log(var_v / np.exp(np.mean(np.log(var_v)))))
    z = np.concatenate(z)
    assert np.mean(np.abs(z) < 3) >= 0.95 and 0.8 < np.sqrt(np.mean(z**2)) < 1.25
    assert views_out == 0
    # ln rho of a view's mean square over 2 x 54 - 6 dof scatters by sqrt(2 / 102) = 0.14
    assert np.sqrt(np.mean(np.concatenate(shape_err) ** 2)) < 0.2           # 0.145
    assert np.mean(held["own"]) < 0.9 * np.mean(held["one"])                # 0.83


def test_user_mistakes_are_one_line_errors(nominal, wam):
    from rmc.exceptions import ConfigError

    q = random_q(wam, 40, np.random.default_rng(0))
    T = forward_kinematics(nominal, q)
    with pytest.raises(ConfigError, match="identify.residual=pixels needs the detected corners"):
        identify(nominal, q, T, IdentifyOptions(residual="pixels"))
    with pytest.raises(ConfigError, match="identify.weighting=per_view needs pose covariances"):
        identify(nominal, q, T, IdentifyOptions(weighting="per_view"))


def _board_twist_rows(corners, T):
    """Each corner's image motion per board twist ``[dp, dphi]`` (camera frame), (k, 2, 6):
    a second route to the view's rigid motions (the screen uses the joint columns)."""
    from rmc.geometry import skew
    from rmc.pixels import project_corners

    pr = project_corners(camera_values(corners.camera), 0.0, T, corners.view,
                         corners.object_points_m[corners.corner_id])
    return np.concatenate([pr.duv_dX, -pr.duv_dX @ skew(pr.X_rel)], axis=2)


def test_corner_screen_against_each_views_own_fit(nominal, wam):
    """Noise of each view from its own rigid fit (least squares on the board twist, not the
    joint columns the screen uses), one gross corner found and predicted from the others."""
    from rmc.pixels import screen_corners

    rng = np.random.default_rng(31)
    true = nominal + _errors(rng)
    q, T, corners = corner_views(rng, wam, true, PINHOLE, BOARD, 8, 0.1)
    uv = corners.uv_px.copy()
    bad = np.flatnonzero(corners.view == 3)[20]
    uv[bad] += [0.8, -0.6]                           # 10 sigma off
    moved = type(corners)(corners.view, corners.corner_id, uv, corners.object_points_m,
                          corners.camera)
    obs = Observations(q, forward_kinematics(true, q), corners=moved)
    e, J = Pixels().errors_and_jacobian(Parameters.from_dh(true), obs)
    B = J[:, np.arange(1, 8) * 4]                     # theta of joints 1..7
    off = screen_corners(B, e, moved.view, 8, 0.0)
    on = screen_corners(B, e, moved.view, 8, 1e-3)
    assert off.keep.all() and np.flatnonzero(~on.keep).tolist() == [bad]
    Z = _board_twist_rows(moved, T)
    E = e.reshape(-1, 2)
    for v in range(8):
        k = np.flatnonzero((moved.view == v) & on.keep)
        Zv, ev = Z[k].reshape(-1, 6), E[k].ravel()
        d, *_ = np.linalg.lstsq(Zv, ev, rcond=None)
        r = ev - Zv @ d
        assert on.view_variance_px2[v] == pytest.approx(r @ r / (ev.size - 6), rel=1e-6)
        if v == 3:                                    # the gross corner from the others
            rb = E[bad] - Z[bad] @ d
            Hb = Z[bad] @ np.linalg.inv(Zv.T @ Zv) @ Z[bad].T
            s_rob = on.view_variance_px2[v]           # robust and mean agree within 10%
            t = rb @ np.linalg.solve(np.eye(2) + Hb, rb) / s_rob
            assert on.statistic[bad] == pytest.approx(t, rel=0.1)
            assert np.sqrt(on.statistic[bad]) > 8


def _shared_view_errors(rng, corners, T, sigma_px):
    """A rigid error of each view's board with covariance ``sigma^2 (Z^T Z)^-1`` (the pose
    error of a fit to its corners at sigma px): image motion ``Z nabla`` per corner."""
    Z = _board_twist_rows(corners, T)
    shift = np.empty((len(corners), 2))
    for v in range(T.shape[0]):
        k = corners.view == v
        Zv = Z[k].reshape(-1, 6)
        L = np.linalg.cholesky(sigma_px**2 * np.linalg.inv(Zv.T @ Zv))
        shift[k] = (Zv @ (L @ rng.normal(size=6))).reshape(-1, 2)
    return shift


def test_a_view_component_keeps_sigma_honest(nominal, wam):
    """Each view's corners share a rigid error as large as their own scatter twice over
    (0.2 px against 0.1 px, through the pose's covariance shape): the view component comes
    out (0.2 px), sigma stays honest over 8 seeds, and no view or corner is called an
    outlier."""
    keep, _ = structural_identifiability(nominal, wam.joint_limits_rad, "absolute")
    z, view_sigma = [], []
    for seed in range(8):
        rng = np.random.default_rng(1300 + seed)
        delta = _errors(rng, keep)
        q, T, corners = corner_views(rng, wam, nominal + delta, PINHOLE, BOARD, 30, 0.1)
        uv = corners.uv_px + _shared_view_errors(rng, corners, T, 0.2)
        shared = type(corners)(corners.view, corners.corner_id, uv, corners.object_points_m,
                               corners.camera)
        res = identify(nominal, q, forward_kinematics(nominal, q),
                       IdentifyOptions(residual="pixels"), corners=shared)
        assert res.outlier_views == () and res.outlier_corners == ()
        z.append(((res.error - delta) / res.std)[res.identified])
        view_sigma.append(res.view_sigma_px)
    z = np.concatenate(z)
    assert np.mean(np.abs(z) < 3) >= 0.95 and 0.8 < np.sqrt(np.mean(z**2)) < 1.25
    assert np.median(view_sigma) == pytest.approx(0.2, rel=0.15)


def test_bad_corners_leave_their_views_in(nominal, wam, tmp_path):
    """Three neighbouring corners 2-4 px off in each of 10 views (an occluder's edge): the
    corners are listed (and only they), no view is left out, the calibration is that of the
    clean corners, and better than with them in (kept, they raise their views' own corner
    variance some 30 times, so the per-view weights all but drop those 10 views: 1.3 times
    the error, where one pixel variance for all views let them pull the fit: 1.8 times);
    calibration.yaml, the summary and the report say so."""
    import yaml

    from rmc.calibration import summary, write_calibration
    from rmc.metrics import validate
    from rmc.report import ReportInputs, write_report

    keep, _ = structural_identifiability(nominal, wam.joint_limits_rad, "absolute")
    rng = np.random.default_rng(41)
    delta = _errors(rng, keep)
    q, _, corners = corner_views(rng, wam, nominal + delta, PINHOLE, BOARD, 40, 0.1)
    uv = corners.uv_px.copy()
    bad = {}
    for v in range(2, 40, 4):
        rows = np.flatnonzero(corners.view == v)[[30, 31, 32]]
        uv[rows] += rng.uniform(2.0, 4.0, 3)[:, None] * rng.choice([-1, 1], (3, 2)) / np.sqrt(2)
        bad[v + 100] = sorted(corners.corner_id[rows].tolist())
    moved = type(corners)(corners.view, corners.corner_id, uv, corners.object_points_m,
                          corners.camera)
    T0 = forward_kinematics(nominal, q)
    pid = np.arange(40) + 100
    res = identify(nominal, q, T0, IdentifyOptions(residual="pixels"), wam.joint_limits_rad,
                   corners=moved, pose_id=pid)
    assert res.outlier_views == ()
    assert {o.pose_id: sorted(o.corner_ids) for o in res.outlier_corners} == bad
    assert all(o.corners_in_view == 54 and min(o.normalised_residuals) > 4.8
               for o in res.outlier_corners)
    clean_rows = uv[:, 0] == corners.uv_px[:, 0]
    clean = type(corners)(moved.view[clean_rows], moved.corner_id[clean_rows],
                          moved.uv_px[clean_rows], moved.object_points_m, moved.camera)
    ref = identify(nominal, q, T0, IdentifyOptions(residual="pixels"), wam.joint_limits_rad,
                   corners=clean, pose_id=pid)
    ok = res.identified
    assert np.max(np.abs(res.error - ref.error)[ok] / ref.std[ok]) < 0.05
    kept_in = identify(nominal, q, T0, IdentifyOptions(residual="pixels", outlier_p=0.0),
                       wam.joint_limits_rad, corners=moved, pose_id=pid)
    rms = {k: np.sqrt(np.mean(((r.error - delta) / ref.std)[ok] ** 2))
           for k, r in (("screened", res), ("kept", kept_in))}
    assert rms["screened"] < 1.25 and rms["kept"] > 1.2 * rms["screened"]
    write_calibration(tmp_path / "calibration.yaml", res)
    rec = yaml.safe_load((tmp_path / "calibration.yaml").read_text())
    assert {o["pose_id"]: sorted(o["corner_ids"]) for o in rec["outlier_corners"]} == bad
    assert rec["view_sigma_px"] >= 0.0
    assert "outlier corners left out: 30 in 10 views (540 corners)" in summary(res)
    md = write_report(tmp_path, ReportInputs(res, validate(nominal, res.calibrated, q, T0), q,
                                             T0)).read_text()
    assert "## Outlier corners" in md and "| 102 | 3 / 54 |" in md


def test_reprojection_rms_before_and_after(nominal, wam):
    """The reprojection figures of a pixel fit against OpenCV's projection of the corners with
    the nominal and the calibrated table, over the corners the fit used: a corner moved by
    3 px is left out of both, and at 0.1 px noise the calibrated RMS is ``0.1 sqrt(2)``
    (less the fitted share)."""
    rng = np.random.default_rng(11)
    q, _, corners = corner_views(rng, wam, nominal + _errors(rng), DISTORTED, BOARD, 12, 0.1)
    uv = corners.uv_px.copy()
    bad = np.flatnonzero(corners.view == 4)[20]
    uv[bad] += [3.0, 0.0]
    corners = type(corners)(corners.view, corners.corner_id, uv, corners.object_points_m,
                            corners.camera)
    res = identify(nominal, q, forward_kinematics(nominal, q), IdentifyOptions(residual="pixels"),
                   wam.joint_limits_rad, corners=corners)
    assert [o.corner_ids for o in res.outlier_corners] == [(int(corners.corner_id[bad]),)]
    used = np.arange(len(corners)) != bad
    assert res.reprojection_corners == used.sum()

    def rms(dh):
        T = forward_kinematics(dh, q)
        sq = []
        for i in range(len(q)):
            rows = (corners.view == i) & used
            r, t = cv2.Rodrigues(T[i, :3, :3])[0], T[i, :3, 3]
            uv_i = cv2.projectPoints(corners.object_points_m[corners.corner_id[rows]], r, t,
                                     DISTORTED.K, DISTORTED.dist)[0].reshape(-1, 2)
            sq.append(np.sum((uv_i - corners.uv_px[rows]) ** 2, axis=1))
        return float(np.sqrt(np.mean(np.concatenate(sq))))

    before, after = res.reprojection_rms_px
    assert before == pytest.approx(rms(nominal), rel=1e-9) and before > 10.0
    assert after == pytest.approx(rms(res.calibrated), abs=1e-6)
    assert after == pytest.approx(0.1 * np.sqrt(2 * (1 - res.rank / res.n_rows)), rel=0.05)
    pose = identify(nominal, q, forward_kinematics(nominal, q), IdentifyOptions(),
                    wam.joint_limits_rad)
    assert pose.reprojection_rms_px is None and pose.reprojection_corners == 0
