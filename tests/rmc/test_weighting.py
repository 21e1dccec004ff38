"""Per-view weighting: the whitening against dense linear algebra, honest sigma over seeded
simulations with heteroscedastic noise, and weighted against unweighted on the same data."""

import numpy as np
import pytest
from scipy.linalg import block_diag
from simulated_views import measured, view_covariances

from conftest import random_q
from rmc.dh import IS_ANGLE, N_PARAMS, forward_kinematics
from rmc.exceptions import ConfigError
from rmc.geometry import so3_exp, so3_log, so3_right_jacobian, transform
from rmc.identify import IdentifyOptions, effective_weighting, identify, structural_identifiability
from rmc.pose_errors import Pairing
from rmc.residuals import error_rms, pose_errors
from rmc.weighting import Whitening, error_noise_covariance


def dense_D(T: np.ndarray, ij: np.ndarray | None) -> np.ndarray:
    """D of e = D n written out entry by entry (rmc.uncertainty's pair algebra)."""
    n = T.shape[0]
    if ij is None:
        return np.eye(6 * n)
    D = np.zeros((6 * len(ij), 6 * n))
    for p, (i, j) in enumerate(ij):
        Q = T[i, :3, :3].T @ T[j, :3, :3]
        D[6 * p:6 * p + 6, 6 * j:6 * j + 6] = np.eye(6)
        D[6 * p:6 * p + 3, 6 * i:6 * i + 3] = -np.eye(3)
        D[6 * p + 3:6 * p + 6, 6 * i + 3:6 * i + 6] = -Q.T
    return D


@pytest.mark.parametrize("structure", ["absolute", "consecutive", "star"])
def test_whitening_against_dense_covariance(structure):
    rng = np.random.default_rng(3)
    n = 9
    T = transform(so3_exp(rng.normal(0, 1, (n, 3))), rng.normal(0, 1, (n, 3)))
    A = rng.normal(size=(n, 6, 6))
    C = A @ np.swapaxes(A, 1, 2) + 0.1 * np.eye(6)
    ij = None if structure == "absolute" else Pairing(structure).pairs(n)
    W = Whitening.build(C, T, ij, "consecutive" if ij is None else structure)
    D = dense_D(T, ij)
    Ce = D @ block_diag(*C) @ D.T
    m = Ce.shape[0]
    Wd = W.apply(np.eye(m))
    np.testing.assert_allclose(Wd @ Ce @ Wd.T, np.eye(m), atol=1e-12)
    M = rng.normal(size=(m, 4))
    np.testing.assert_allclose(W.solve(M), np.linalg.solve(Ce, M), atol=1e-10)
    np.testing.assert_allclose(W.apply(M[:, 0]), Wd @ M[:, 0], atol=1e-12)
    np.testing.assert_allclose(W.apply_Dt(M).reshape(-1, 4), D.T @ M, atol=1e-12)
    # the null-space formula of D^T C_e^-1 D's diagonal blocks
    full = D.T @ np.linalg.solve(Ce, D)
    blocks = np.stack([full[6 * k:6 * k + 6, 6 * k:6 * k + 6] for k in range(n)])
    np.testing.assert_allclose(W.view_information(), blocks, atol=1e-10)
    # C_e^-1 M from W M; a preimage K of M under D; D^T C_e^-1 D = B - L_N L_N^T in full
    np.testing.assert_allclose(W.solve_whitened(W.apply(M)), np.linalg.solve(Ce, M), atol=1e-10)
    K = W.noise_preimage(M)
    assert K.shape == (n, 6, 4)
    np.testing.assert_allclose(D @ K.reshape(-1, 4), M, atol=1e-12)
    np.testing.assert_allclose(D @ W.noise_preimage(M[:, 0]).reshape(-1), M[:, 0], atol=1e-12)
    B, LN = W.information_factors()
    LNf = np.zeros((6 * n, 0)) if LN is None else LN.reshape(6 * n, -1)
    np.testing.assert_allclose(block_diag(*B) - LNf @ LNf.T, full, atol=1e-10)


def test_right_jacobian_and_the_noise_mapping():
    rng = np.random.default_rng(4)
    r = rng.normal(0, 1, 3)
    h = 1e-6
    fd = np.stack([(so3_log(so3_exp(r).T @ so3_exp(r + h * u))
                    - so3_log(so3_exp(r).T @ so3_exp(r - h * u))) / (2 * h) for u in np.eye(3)],
                  axis=1)
    np.testing.assert_allclose(so3_right_jacobian(r), fd, atol=1e-8)
    # Monte Carlo: the body-frame rotation noise of R(r + n_r) has covariance Jr C Jr^T
    C = view_covariances(rng, 1)
    T = transform(so3_exp(r), np.zeros(3))[None]
    n = rng.multivariate_normal(np.zeros(6), C[0], 200000)
    body = so3_log(so3_exp(r).T @ so3_exp(r + n[:, 3:]))
    mapped = error_noise_covariance(T, C)[0]
    np.testing.assert_allclose(np.cov(np.c_[n[:, :3], body].T), mapped,
                               atol=0.02 * np.abs(mapped).max())


def test_effective_weighting():
    assert effective_weighting(IdentifyOptions(), True) == "per_view"
    assert effective_weighting(IdentifyOptions(), False) == "none"
    assert effective_weighting(IdentifyOptions(weighting="none"), True) == "none"
    with pytest.raises(ConfigError, match="per_view needs pose covariances"):
        effective_weighting(IdentifyOptions(weighting="per_view"), False)
    with pytest.raises(ValueError, match="identify.weighting"):
        IdentifyOptions(weighting="heavy")


def _seeded_runs(nominal, wam, mode, pairs, weighting, seeds=40):
    keep, _ = structural_identifiability(nominal, wam.joint_limits_rad, mode, pairs)
    z, held = [], []
    for seed in range(seeds):
        rng = np.random.default_rng(500 + seed)
        delta = np.where(IS_ANGLE, rng.normal(0, np.deg2rad(0.3), N_PARAMS),
                         rng.normal(0, 0.003, N_PARAMS)) * keep
        true = nominal + delta
        q = random_q(wam, 40, rng)
        C = view_covariances(rng, 40)
        T = measured(rng, forward_kinematics(true, q), C)
        res = identify(nominal, q, T, IdentifyOptions(mode=mode, pairs=pairs,
                                                      weighting=weighting, outlier_p=0.0),
                       covariance=C)
        assert res.weighting == weighting
        z.append(((res.error - delta) / res.std)[res.identified])
        q_val = random_q(wam, 50, rng)
        held.append(error_rms(pose_errors(res.calibrated, q_val, forward_kinematics(true, q_val),
                                          mode))[0])
    return np.concatenate(z), np.array(held)


@pytest.mark.parametrize("mode,pairs", [("absolute", "consecutive"),
                                        ("relative", "consecutive"), ("relative", "star")])
def test_sigma_is_honest_and_weighting_wins(nominal, wam, mode, pairs):
    """40 seeds, per-view noise as at 2 m (depth 5-10x lateral, each view its own scale):
    >= 95% of identified errors within 3 sigma, normalised RMS in 0.8-1.25, weighted and
    unweighted alike; weighted has the lower held-out error against the truth."""
    held = {}
    for weighting in ("none", "per_view"):
        z, held[weighting] = _seeded_runs(nominal, wam, mode, pairs, weighting)
        assert np.mean(np.abs(z) < 3) >= 0.95, weighting
        assert 0.8 < np.sqrt(np.mean(z**2)) < 1.25, weighting
    assert np.median(held["per_view"]) < 0.7 * np.median(held["none"])


@pytest.mark.parametrize("mode", ["absolute", "relative"])
def test_joint_noise_is_estimated_and_sigma_stays_honest(nominal, wam, mode):
    """The joints' repeatability (1e-4 rad, 0.1 mm at the board) dominating a camera 3x better
    and depth-heavy, as in the default scenario: the weighted fit estimates the joint noise
    and the camera's scale, keeps sigma honest, and is no worse than unweighted (12 seeds)."""
    keep, _ = structural_identifiability(nominal, wam.joint_limits_rad, mode)
    z = {"none": [], "per_view": []}
    held = {"none": [], "per_view": []}
    components = []
    for seed in range(12):
        rng = np.random.default_rng(700 + seed)
        delta = np.where(IS_ANGLE, rng.normal(0, np.deg2rad(0.3), N_PARAMS),
                         rng.normal(0, 0.003, N_PARAMS)) * keep
        true = nominal + delta
        q = random_q(wam, 40, rng)
        q_actual = q + rng.normal(0, 1e-4, q.shape)
        C = view_covariances(rng, 40, lateral_m=1.3e-5, rotation_rad=2e-5)
        T = measured(rng, forward_kinematics(true, q_actual), C)
        q_val = random_q(wam, 50, rng)
        for weighting in z:
            res = identify(nominal, q, T, IdentifyOptions(mode=mode, weighting=weighting,
                                                          outlier_p=0.0), covariance=C)
            z[weighting].append(((res.error - delta) / res.std)[res.identified])
            held[weighting].append(error_rms(pose_errors(
                res.calibrated, q_val, forward_kinematics(true, q_val), mode))[0])
            if weighting == "per_view":
                components.append((res.measurement_scale, res.joint_sigma_rad))
    for weighting, zs in z.items():
        zs = np.concatenate(zs)
        assert np.mean(np.abs(zs) < 3) >= 0.95, weighting
        assert 0.8 < np.sqrt(np.mean(zs**2)) < 1.25, weighting
    scale, joint = np.median(components, axis=0)
    assert joint == pytest.approx(1e-4, rel=0.1) and scale == pytest.approx(1.0, abs=0.3)
    assert np.median(held["per_view"]) <= np.median(held["none"])


def test_components_without_joint_noise_leave_the_camera_alone(nominal, wam):
    """No joint noise: the joint component is (near) zero and the camera's scale 1."""
    rng = np.random.default_rng(9)
    q = random_q(wam, 40, rng)
    C = view_covariances(rng, 40)
    T = measured(rng, forward_kinematics(nominal, q), C)
    res = identify(nominal, q, T, IdentifyOptions(mode="absolute", outlier_p=0.0), covariance=C)
    assert res.joint_sigma_rad < 2e-5 and res.measurement_scale == pytest.approx(1.0, abs=0.25)
