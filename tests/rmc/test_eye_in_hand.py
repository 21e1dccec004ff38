"""Eye-in-hand (rmc.setup, docs/method.md §5.1): the board-frame table, the one inversion of the
measurements, the ranks and unidentifiable sets, and an identification from camera-frame
measurements without a simulator."""

from __future__ import annotations

from dataclasses import replace

import numpy as np
import pytest
import yaml
from scipy.spatial.transform import Rotation
from simulated_views import measured

from conftest import random_q
from rmc.dataset import Measurements, Poses, read_dataset, write_dataset
from rmc.dh import IS_ANGLE, N_PARAMS, PARAMETER_NAMES, DHTable, forward_kinematics, parameter_index
from rmc.exceptions import DatasetError
from rmc.export import dh_to_urdf, urdf_forward_kinematics
from rmc.geometry import invert, pose_from_vector, pose_vector, transform
from rmc.identify import IdentifyOptions, identify, structural_identifiability
from rmc.nominal import BoardPlacement, nominal_model_eye_in_hand
from rmc.pipeline import PipelineInputs, run_pipeline
from rmc.robot import nominal_table_eye_in_hand
from rmc.setup import camera_view, chain_covariance, chain_pose

#: The default wrist camera of configs/setup/eye_in_hand.yaml: row n in rad and m.
MOUNT = np.array([np.pi / 2, 0.05, 0.07, 0.0])
PLACEMENT = BoardPlacement((0.9, -0.2, 0.2), (-1.0, 0.0, 1.0))


@pytest.fixture(scope="module")
def eih_nominal(wam):
    return nominal_model_eye_in_hand(wam, PLACEMENT, MOUNT)


def test_board_frame_table_is_the_camera_in_the_board_frame(wam, eih_nominal):
    """FK of the table == board <- base (placement) . base <- flange (manual) . flange <- camera
    (mount), composed here without the DH table's base row."""
    q = random_q(wam, 20, np.random.default_rng(1))
    mounted = replace(wam, mount_row=MOUNT)
    expect = invert(PLACEMENT.T_base_board()) @ mounted.base_fk(q)
    np.testing.assert_allclose(forward_kinematics(eih_nominal, q), expect, atol=1e-12)
    # the board's z-axis is the reference z-axis: it points away from the printed face
    T = PLACEMENT.T_base_board()
    np.testing.assert_allclose(T[:3, 2], -np.array([-1.0, 0.0, 1.0]) / np.sqrt(2), atol=1e-15)
    np.testing.assert_allclose(T[:3, :3].T @ T[:3, :3], np.eye(3), atol=1e-15)
    assert T[2, 0] == pytest.approx(0.0, abs=1e-15)  # the default x-axis is horizontal


def test_a_board_lying_flat_has_no_base_row(wam):
    flat = BoardPlacement((0.8, 0.0, 0.0), (0.0, 0.0, 1.0), x_axis_base=(1.0, 0.0, 0.0))
    with pytest.raises(ValueError, match="board z-axis and the joint-1 axis are parallel"):
        nominal_table_eye_in_hand(wam, flat.T_board_base(), MOUNT)


def test_chain_pose_inverts_only_for_eye_in_hand():
    rng = np.random.default_rng(2)
    T = transform(Rotation.random(5, random_state=3).as_matrix(), rng.normal(size=(5, 3)))
    assert chain_pose("eye_to_hand", T) is T and camera_view("eye_to_hand", T) is T
    np.testing.assert_allclose(chain_pose("eye_in_hand", T), np.linalg.inv(T), atol=1e-14)
    np.testing.assert_allclose(camera_view("eye_in_hand", chain_pose("eye_in_hand", T)), T,
                               atol=1e-14)
    with pytest.raises(ValueError, match="eye_to_hand, eye_in_hand"):
        chain_pose("eye_on_board", T)


def _visible_q(wam, nominal, n, rng):
    """``n`` configurations whose wrist camera sees the board (a measurement of a board behind
    the camera is refused on reading)."""
    from rmc.camera import CameraIntrinsics
    from rmc.plan.candidates import sample_candidates
    from rmc.targets import BoardSpec

    return sample_candidates(nominal, wam.joint_limits_rad, CameraIntrinsics.from_fovy(
        1280, 960, 45.0), BoardSpec(9, 6, 0.035), n, rng, setup="eye_in_hand")


def _write(folder, nominal, q, T_cam_board, setup, **kw):
    n = len(q)
    write_dataset(folder, nominal_dh=nominal, joint_limits_rad=np.array(
        [[-2.6, 2.6], [-2.0, 2.0], [-2.8, 2.8], [-0.9, 3.1], [-4.76, 1.24], [-1.6, 1.6],
         [-3.0, 3.0]]), poses=Poses(np.arange(n), q),
        measurements=Measurements(np.arange(n), T_cam_board), setup=setup, **kw)
    return read_dataset(folder)


def test_dataset_setup_is_written_read_and_checked(tmp_path, wam, eih_nominal):
    q = _visible_q(wam, eih_nominal, 4, np.random.default_rng(4))
    T_cam_board = camera_view("eye_in_hand", forward_kinematics(eih_nominal, q))
    ds = _write(tmp_path / "eih", eih_nominal, q, T_cam_board, "eye_in_hand")
    assert ds.setup == "eye_in_hand"
    assert yaml.safe_load((tmp_path / "eih/dataset.yaml").read_text())["setup"] == "eye_in_hand"
    # measurements.csv keeps the camera's view; the chain sees its inverse
    _, _, T_ref = ds.observations()
    np.testing.assert_allclose(T_ref, forward_kinematics(eih_nominal, q), atol=1e-12)
    np.testing.assert_allclose(ds.paired()[2], T_cam_board, atol=1e-12)
    # the default is not written, so eye-to-hand folders stay as they were
    ds2 = _write(tmp_path / "eth", eih_nominal, q, T_cam_board, "eye_to_hand")
    assert "setup" not in yaml.safe_load((tmp_path / "eth/dataset.yaml").read_text())
    assert ds2.setup == "eye_to_hand"
    text = (tmp_path / "eih/dataset.yaml").read_text().replace("setup: eye_in_hand",
                                                               "setup: eye-in-hand")
    (tmp_path / "eih/dataset.yaml").write_text(text)
    with pytest.raises(DatasetError) as err:
        read_dataset(tmp_path / "eih")
    assert str(err.value) == (f"{tmp_path / 'eih/dataset.yaml'}: field 'setup': expected one "
                              "of eye_to_hand, eye_in_hand, got 'eye-in-hand'")


@pytest.mark.parametrize("mode,rank,na", [
    ("relative", 31, ["b.d", "b.a", "1.d", "n.theta", "n.d"]),
    ("absolute", 34, ["n.theta", "n.d"]),
])
def test_structural_rank_and_unidentified_parameters(wam, eih_nominal, mode, rank, na):
    keep, r = structural_identifiability(eih_nominal, wam.joint_limits_rad, mode)
    assert r == rank
    assert sorted(np.array(PARAMETER_NAMES)[~keep]) == sorted(na)


def _relative_errors_from_camera_views(dh: DHTable, q: np.ndarray, T_cam_board: np.ndarray):
    """Consecutive relative errors written out from the camera's views (an implementation
    independent of rmc.pose_errors): invert the PnP poses, then the paper's Eqs. 3-6."""
    T_meas = np.linalg.inv(T_cam_board)
    T_mod = forward_kinematics(dh, q)
    i, j = np.arange(len(q) - 1), np.arange(1, len(q))
    dp = (T_meas[j, :3, 3] - T_meas[i, :3, 3]) - (T_mod[j, :3, 3] - T_mod[i, :3, 3])
    rel = lambda T: np.swapaxes(T[i, :3, :3], 1, 2) @ T[j, :3, :3]  # noqa: E731
    dphi = Rotation.from_matrix(np.swapaxes(rel(T_mod), 1, 2) @ rel(T_meas)).as_rotvec()
    return np.hstack([dp, dphi]).ravel()


def test_the_unidentifiable_set_by_finite_differences_of_the_camera_views(wam, eih_nominal):
    """The rank of relative errors of inverted PnP poses, by central differences, and the
    invariance behind it: a translation of the board leaves them unchanged, a rotation not."""
    rng = np.random.default_rng(5)
    q = random_q(wam, 40, rng)
    x0 = eih_nominal.flat
    T_obs = camera_view("eye_in_hand", forward_kinematics(eih_nominal, q))
    h = 1e-6
    J = np.empty((6 * (len(q) - 1), x0.size))
    for k in range(x0.size):
        d = np.zeros_like(x0)
        d[k] = h
        J[:, k] = (_relative_errors_from_camera_views(DHTable.from_flat(x0 + d), q, T_obs)
                   - _relative_errors_from_camera_views(DHTable.from_flat(x0 - d), q, T_obs)
                   ) / (2 * h)
    s = np.linalg.svd(J, compute_uv=False)
    assert int(np.sum(s > 1e-7 * s[0])) == 31
    drop = [parameter_index(n) for n in ("b.d", "b.a", "1.d", "n.theta", "n.d")]
    rest = np.delete(J, drop, axis=1)
    s_rest = np.linalg.svd(rest, compute_uv=False)
    assert int(np.sum(s_rest > 1e-7 * s_rest[0])) == 31  # the 31 others are independent
    # the invariance: move the board by a pure translation (every camera pose in the board
    # frame shifts by one vector) -> relative errors unchanged; turn it -> changed
    T_mod = forward_kinematics(eih_nominal, q)
    e0 = _relative_errors_from_camera_views(eih_nominal, q, T_obs)
    for G, changes in ((transform(np.eye(3), np.array([0.3, -0.2, 0.5])), False),
                       (transform(Rotation.from_rotvec([0.0, 0.05, 0.0]).as_matrix(),
                                  np.zeros(3)), True)):
        moved = np.linalg.inv(G @ T_mod)  # the camera views of a board placed elsewhere
        e = _relative_errors_from_camera_views(eih_nominal, q, moved)
        assert (np.abs(e - e0).max() > 1e-3) == changes


def test_identification_from_camera_frame_measurements(tmp_path, wam, eih_nominal):
    """A dataset folder as a real wrist-camera rig writes it (PnP poses of the board in the
    camera frame): the pipeline inverts them once and recovers the true robot; read as
    eye-to-hand the same numbers do not fit."""
    rng = np.random.default_rng(6)
    true = DHTable.from_flat(eih_nominal.flat + rng.normal(0, 1, 36) * np.where(
        np.isin(np.arange(36) % 4, (0, 3)), 2e-3, 1e-3))
    q = _visible_q(wam, eih_nominal, 36, rng)
    T_cam_board = camera_view("eye_in_hand", forward_kinematics(true, q))
    ds = _write(tmp_path / "ds", eih_nominal, q, T_cam_board, "eye_in_hand",
                extra={"validation_pose_ids": list(range(30, 36))})
    res = run_pipeline(PipelineInputs(ds, IdentifyOptions()), tmp_path / "out")
    assert res.identification.rank == 31 and res.identification.converged
    assert sorted(res.identification.unidentified) == sorted(
        ["b.d", "b.a", "1.d", "n.theta", "n.d"])
    after = res.validation.validation_after
    assert after.relative_position_mm < 1e-6 and after.relative_orientation_deg < 1e-6
    assert res.validation.validation_before.relative_position_mm > 1.0
    cal = yaml.safe_load((tmp_path / "out/calibration.yaml").read_text())
    assert cal["setup"] == "eye_in_hand"
    # the export names the frames of the setup and reproduces the calibrated chain
    urdf = (tmp_path / "out/calibrated/robot.urdf").read_text()
    assert '<link name="board"/>' in urdf.split("\n")[1] and "camera_mount" in urdf
    calibrated = res.identification.calibrated
    np.testing.assert_allclose(urdf_forward_kinematics(urdf, q[0]),
                               forward_kinematics(calibrated, q[:1])[0], atol=1e-9)
    assert dh_to_urdf(calibrated, ds.joint_limits_rad).split("\n")[1] == '  <link name="camera"/>'
    # without the inversion (the folder read as eye-to-hand) the model cannot fit
    text = (tmp_path / "ds/dataset.yaml").read_text().replace("setup: eye_in_hand\n", "")
    (tmp_path / "ds/dataset.yaml").write_text(text)
    res2 = run_pipeline(PipelineInputs(read_dataset(tmp_path / "ds"),
                                       IdentifyOptions(max_iterations=10)), tmp_path / "out2")
    assert res2.validation.validation_after.relative_position_mm > 100 * max(
        after.relative_position_mm, 1e-4)


def test_chain_covariance_is_the_inverse_pose_jacobian():
    """A * C * A^T against central differences of pose_vector(invert(pose_from_vector(v))),
    and the identity for eye-to-hand."""
    rng = np.random.default_rng(8)
    v = np.r_[rng.normal(0, 0.3, 3), 0.4, -0.2, 1.1]  # t (m), r (rad)
    T = pose_from_vector(v[None])
    L = rng.normal(size=(6, 6))
    C = (L @ L.T)[None] * 1e-6
    assert chain_covariance("eye_to_hand", T, C) is C
    h, A = 1e-6, np.empty((6, 6))
    for k in range(6):
        d = np.zeros(6)
        d[k] = h
        A[:, k] = (pose_vector(invert(pose_from_vector((v + d)[None])))
                   - pose_vector(invert(pose_from_vector((v - d)[None]))))[0] / (2 * h)
    np.testing.assert_allclose(chain_covariance("eye_in_hand", T, C)[0], A @ C[0] @ A.T,
                               rtol=1e-6, atol=1e-15)


def test_per_view_weighting_sees_the_inverted_covariances(tmp_path, wam, eih_nominal):
    """Camera-view noise drawn with measurements.csv's covariances: weighted by the chain's
    covariances (rmc.setup.chain_covariance) the estimated noise components say so (the
    measured covariances at about their own scale, no joint noise); weighted by the camera-view
    ones as they are (wrong frame) the fit needs a far larger scale and invents joint noise."""
    rng = np.random.default_rng(9)
    q = _visible_q(wam, eih_nominal, 40, rng)
    T_true = camera_view("eye_in_hand", forward_kinematics(eih_nominal, q))
    # anisotropic noise: 0.2 mm across the view, 1 mm along the optical axis, 1 mrad
    C = np.diag([0.2e-3, 0.2e-3, 1e-3, 1e-3, 1e-3, 1e-3]) ** 2
    v = pose_vector(T_true) + rng.multivariate_normal(np.zeros(6), C, len(q))
    cov = np.repeat(C[None], len(q), axis=0)
    meas = Measurements(np.arange(len(q)), pose_from_vector(v), covariance=cov)
    n = len(q)
    write_dataset(tmp_path / "ds", nominal_dh=eih_nominal, joint_limits_rad=wam.joint_limits_rad,
                  poses=Poses(np.arange(n), q), measurements=meas, setup="eye_in_hand")
    res = run_pipeline(PipelineInputs(read_dataset(tmp_path / "ds"),
                                      IdentifyOptions(weighting="per_view", outlier_p=0.0)),
                       tmp_path / "out")
    ident = res.identification
    assert ident.weighting == "per_view"
    assert 0.7 < ident.measurement_scale < 1.4 and ident.joint_sigma_rad < 1e-4  # 0.96, 0
    wrong = identify(eih_nominal, q, chain_pose("eye_in_hand", meas.T_cam_board),
                     IdentifyOptions(weighting="per_view", outlier_p=0.0), wam.joint_limits_rad,
                     covariance=cov)
    assert wrong.measurement_scale > 3.0 and wrong.joint_sigma_rad > 5e-4  # 4.95, 0.78 mrad


@pytest.mark.parametrize("mode", ["relative", "absolute"])
def test_sigma_is_honest_for_inverted_views_with_joint_noise(wam, eih_nominal, mode):
    """The default wrist camera's noise (12 seeds, 40 + 20 visible views of the 9x6 board at
    1280x960, fovy 45 deg): joints 1e-4 rad, and PnP errors of 0.015 px corners, which the
    inversion turns into a camera position as uncertain as the view's tilt times the distance,
    correlated with the camera's rotation. Weighted by the inverted covariances plus the joint
    noise through the camera's twists: >= 95% of identified errors within 3 sigma, normalised
    RMS 0.8-1.25 (relative 0.91, absolute 0.94), both components found (camera scale 1.0,
    joints 1.04e-4 rad), and the held-out relative error against the truth is what the
    estimate's covariance predicts (relative: 0.050 mm, predicted 0.057 mm)."""
    from rmc.camera import CameraIntrinsics
    from rmc.measure.pose import white_noise_covariance
    from rmc.plan.candidates import sample_candidates
    from rmc.residuals import error_rms, identification_jacobian, pose_errors
    from rmc.targets import BoardSpec

    board, camera = BoardSpec(9, 6, 0.035), CameraIntrinsics.from_fovy(1280, 960, 45.0)
    keep, _ = structural_identifiability(eih_nominal, wam.joint_limits_rad, mode)
    z, components, held, predicted = [], [], [], []
    cal, val = slice(0, 40), slice(40, None)
    for seed in range(12):
        rng = np.random.default_rng(800 + seed)
        delta = np.where(IS_ANGLE, rng.normal(0, np.deg2rad(0.3), N_PARAMS),
                         rng.normal(0, 0.003, N_PARAMS)) * keep
        true = eih_nominal + delta
        q = sample_candidates(eih_nominal, wam.joint_limits_rad, camera, board, 60, rng,
                              setup="eye_in_hand")
        views = camera_view("eye_in_hand", forward_kinematics(true, q + rng.normal(0, 1e-4,
                                                                                     q.shape)))
        C = white_noise_covariance(views, board.object_points(), camera, 0.015)
        T_view = measured(rng, views, C)
        res = identify(eih_nominal, q[cal], chain_pose("eye_in_hand", T_view)[cal],
                       IdentifyOptions(mode=mode, outlier_p=0.0),
                       covariance=chain_covariance("eye_in_hand", T_view, C)[cal])
        assert res.weighting == "per_view"
        z.append(((res.error - delta) / res.std)[res.identified])
        components.append((res.measurement_scale, res.joint_sigma_rad))
        held.append(error_rms(pose_errors(res.calibrated, q[val],
                                          forward_kinematics(true, q[val])))[0])
        J = identification_jacobian(res.calibrated, q[val])[:, res.identified]
        Sigma = res.covariance[np.ix_(res.identified, res.identified)]
        var = np.einsum("ij,jk,ik->i", J, Sigma, J).reshape(-1, 6)[:, :3].sum(axis=1)
        predicted.append(np.sqrt(var.mean()) * 1e3)
    z = np.concatenate(z)
    assert np.mean(np.abs(z) < 3) >= 0.95
    assert 0.8 < np.sqrt(np.mean(z**2)) < 1.25
    scale, joint = np.median(components, axis=0)
    assert scale == pytest.approx(1.0, abs=0.3) and joint == pytest.approx(1e-4, rel=0.15)
    ratio = np.sqrt(np.mean(np.square(held)) / np.mean(np.square(predicted)))
    assert 0.75 < ratio < 1.25


def _eih_corner_views(wam, nominal, true, n, seed):
    """``n`` views the nominal eye-in-hand chain predicts usable, their corners seen by the
    true robot's camera (the inverse of its chain), and the camera-frame poses."""
    from rmc.camera import CameraIntrinsics, project
    from rmc.pixels import CornerObservations
    from rmc.plan.candidates import sample_candidates
    from rmc.targets import BoardSpec

    board = BoardSpec(9, 6, 0.035)
    cam = CameraIntrinsics(640, 480, CameraIntrinsics.from_fovy(640, 480, 60.0).K,
                           [-0.1, 0.05, 5e-4, -4e-4, 0.01])
    rng = np.random.default_rng(seed)
    q = sample_candidates(nominal, wam.joint_limits_rad, cam, board, n, rng, setup="eye_in_hand")
    X = board.object_points()
    uv = project(cam, camera_view("eye_in_hand", forward_kinematics(true, q)), X)
    k = X.shape[0]
    return q, CornerObservations(np.repeat(np.arange(n), k), np.tile(np.arange(k), n),
                                 uv.reshape(-1, 2), X, cam, "eye_in_hand")


def test_pixels_jacobian_eye_in_hand_against_central_differences(wam, eih_nominal):
    """The corners move against the camera's twist (rmc.pixels): the analytic Jacobian of the
    eye-in-hand reprojection errors equals central differences of the errors."""
    from rmc.parameters import Parameters
    from rmc.pixels import Pixels
    from rmc.residuals import Observations

    rng = np.random.default_rng(11)
    true = eih_nominal + np.where(np.isin(np.arange(36) % 4, (0, 3)), 1e-3, 2e-3) * \
        rng.normal(size=36)
    q, corners = _eih_corner_views(wam, eih_nominal, true, 6, 12)
    obs = Observations(q, forward_kinematics(eih_nominal, q), corners=corners)
    kind, params = Pixels(), Parameters.from_dh(eih_nominal)
    e, J = kind.errors_and_jacobian(params, obs)
    np.testing.assert_allclose(e, kind.errors(params, obs), atol=1e-12)
    fd = np.empty_like(J)
    for k in range(params.size):
        step = np.zeros(params.size)
        step[k] = 1e-7
        fd[:, k] = (kind.errors(params + (-step), obs) - kind.errors(params + step, obs)) / 2e-7
    assert np.max(np.abs(J - fd) / (np.abs(fd).max(axis=0) + 1e-9)) < 1e-5


def test_pixels_eye_in_hand_recovers_the_camera_views(wam, eih_nominal):
    """Noise-free corners of a wrist camera: bundle adjustment from the board-frame nominal
    table reproduces every true view to 1e-9 m (the unidentifiable parameters aside)."""
    rng = np.random.default_rng(13)
    true = eih_nominal + np.where(np.isin(np.arange(36) % 4, (0, 3)), 2e-3, 3e-3) * \
        rng.normal(size=36)
    q, corners = _eih_corner_views(wam, eih_nominal, true, 30, 14)
    res = identify(eih_nominal, q, forward_kinematics(eih_nominal, q),
                   IdentifyOptions(mode="absolute", residual="pixels"), wam.joint_limits_rad,
                   corners=corners)
    assert res.converged and res.rank == 36 - len(res.unidentified)
    np.testing.assert_allclose(camera_view("eye_in_hand", forward_kinematics(res.calibrated, q)),
                               camera_view("eye_in_hand", forward_kinematics(true, q)),
                               atol=1e-9)
