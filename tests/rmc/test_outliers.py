"""The view-level outlier test: displaced views are found, listed and left out, and what
remains is exactly the calibration of the clean views."""

import numpy as np
import pytest
from scipy.stats import chi2
from simulated_views import measured, standard_normal, view_covariances

from conftest import random_q
from rmc.dh import IS_ANGLE, N_PARAMS, forward_kinematics
from rmc.geometry import so3_exp, transform
from rmc.identify import IdentifyOptions, identify, structural_identifiability
from rmc.residuals import error_rms, pose_errors

CLEAN = chi2.isf(1e-3, 6)
CASES = [("absolute", "none"), ("relative", "none"), ("absolute", "per_view"),
         ("relative", "per_view")]


def _scene(nominal, wam, mode, weighting, seed, n=40):
    """True errors, joints, clean measurements and their covariances (None: the §6 model,
    0.1 mm and 5e-5 rad in every view). Clean means clean by the test's own measure: a view
    whose noise lies beyond the chi^2_6 quantile of outlier_p (1 in 1000 views) is drawn
    again."""
    rng = np.random.default_rng(seed)
    keep, _ = structural_identifiability(nominal, wam.joint_limits_rad, mode, "consecutive")
    delta = np.where(IS_ANGLE, rng.normal(0, np.deg2rad(0.3), N_PARAMS),
                     rng.normal(0, 0.003, N_PARAMS)) * keep
    true = nominal + delta
    q = random_q(wam, n, rng)
    T = forward_kinematics(true, q)
    if weighting == "none":
        xi = standard_normal(rng, n, CLEAN)
        noise = transform(so3_exp(5e-5 * xi[:, 3:]), 1e-4 * xi[:, :3])
        return true, q, T @ noise, None, rng
    C = view_covariances(rng, n, lateral_m=3e-5)
    return true, q, measured(rng, T, C, CLEAN), C, rng


def _displace(T, rows, sizes_m, rng):
    """Move the measured board of ``rows`` by ``sizes_m`` across the line of sight (x-y)."""
    T = T.copy()
    for r, size in zip(rows, sizes_m):
        angle = rng.uniform(0, 2 * np.pi)
        T[r, :3, 3] += size * np.array([np.cos(angle), np.sin(angle), 0.0])
    return T


@pytest.mark.parametrize("mode,weighting", CASES)
def test_one_displaced_view_is_found_and_the_rest_is_the_clean_calibration(
        nominal, wam, mode, weighting):
    true, q, T, C, rng = _scene(nominal, wam, mode, weighting, seed=21)
    bad = 17
    T_bad = _displace(T, [bad], [2e-3], rng)
    pose_id = np.arange(100, 140)
    opts = IdentifyOptions(mode=mode, weighting=weighting)
    res = identify(nominal, q, T_bad, opts, wam.joint_limits_rad, covariance=C, pose_id=pose_id)
    assert [o.pose_id for o in res.outlier_views] == [117]
    o = res.outlier_views[0]
    assert o.normalised_residual > 10 and 1.5 < o.position_mm < 2.5
    assert o.chance < 1e-12  # no clean set of 40 views goes this far
    clean = np.delete(np.arange(40), bad)
    ref = identify(nominal, q[clean], T[clean], opts, wam.joint_limits_rad,
                   covariance=None if C is None else C[clean])
    assert ref.outlier_views == ()
    np.testing.assert_allclose(res.error, ref.error, rtol=0, atol=1e-9)
    np.testing.assert_allclose(res.std[res.identified], ref.std[ref.identified], rtol=1e-9)
    # off: the displaced view stays in and moves the fit
    off = identify(nominal, q, T_bad, IdentifyOptions(mode=mode, weighting=weighting,
                                                      outlier_p=0.0), covariance=C)
    assert off.outlier_views == () and np.abs(off.error - ref.error).max() > 1e-5


@pytest.mark.parametrize("mode,weighting", CASES)
def test_three_displaced_views_among_forty(nominal, wam, mode, weighting):
    """3 views moved by 2-5 mm: all 3 listed, no clean one, and the held-out task-space error
    against the truth within 1.1x of the clean dataset's (median over 5 seeds)."""
    robust, clean = [], []
    for seed in range(5):
        true, q, T, C, rng = _scene(nominal, wam, mode, weighting, seed=300 + seed)
        bad = rng.choice(40, 3, replace=False)
        T_bad = _displace(T, bad, rng.uniform(2e-3, 5e-3, 3), rng)
        opts = IdentifyOptions(mode=mode, weighting=weighting)
        res = identify(nominal, q, T_bad, opts, wam.joint_limits_rad, covariance=C)
        assert sorted(o.pose_id for o in res.outlier_views) == sorted(bad.tolist())
        ref = identify(nominal, q, T, opts, wam.joint_limits_rad, covariance=C)
        q_val = random_q(wam, 60, rng)
        T_val = forward_kinematics(true, q_val)
        robust.append(error_rms(pose_errors(res.calibrated, q_val, T_val, mode))[0])
        clean.append(error_rms(pose_errors(ref.calibrated, q_val, T_val, mode))[0])
    assert np.median(robust) <= 1.1 * np.median(clean)


def test_noise_free_data_has_no_outliers(nominal, wam):
    rng = np.random.default_rng(5)
    q = random_q(wam, 40, rng)
    for mode in ("absolute", "relative"):
        res = identify(nominal, q, forward_kinematics(nominal + np.full(N_PARAMS, 1e-3), q),
                       IdentifyOptions(mode=mode), wam.joint_limits_rad)
        assert res.outlier_views == ()


def test_outliers_and_kappa_reach_calibration_yaml_summary_and_report(nominal, wam, tmp_path):
    import yaml

    from rmc.calibration import summary, write_calibration
    from rmc.identify import PAPER_CONDITION_NUMBER, condition_number_mm_deg
    from rmc.metrics import validate
    from rmc.report import ReportInputs, write_report

    true, q, T, C, rng = _scene(nominal, wam, "relative", "none", seed=21)
    T_bad = _displace(T, [5], [3e-3], rng)
    res = identify(nominal, q, T_bad, IdentifyOptions(), wam.joint_limits_rad,
                   pose_id=np.arange(40) + 7)
    val = validate(nominal, res.calibrated, q, T_bad)
    write_calibration(tmp_path / "calibration.yaml", res, val)
    rec = yaml.safe_load((tmp_path / "calibration.yaml").read_text())
    assert [o["pose_id"] for o in rec["outlier_views"]] == [12]
    assert rec["outlier_views"][0]["position_mm"] == pytest.approx(3.0, abs=0.5)
    assert rec["weighting"] == "none" and rec["residual"] == "pose"
    assert rec["condition_number_paper"] == PAPER_CONDITION_NUMBER
    # kappa in mm and degrees by hand: rows and columns rescaled by diagonal matrices
    from rmc.residuals import errors_and_jacobian

    _, J = errors_and_jacobian(res.calibrated, np.delete(q, 5, 0), np.delete(T_bad, 5, 0))
    J = J[:, res.identified]
    rows = np.diag(np.tile([1e3] * 3 + [np.degrees(1.0)] * 3, J.shape[0] // 6))
    cols = np.diag(np.where(IS_ANGLE[res.identified], np.radians(1.0), 1e-3))
    s = np.linalg.svd(rows @ J @ cols, compute_uv=False)
    assert rec["condition_number_mm_deg"] == pytest.approx(s[0] / s[-1], rel=1e-6)
    units = tuple("rad" if a else "m" for a in IS_ANGLE[res.identified])
    assert condition_number_mm_deg(J, np.ones(J.shape[0]), ("1",) * J.shape[1]) == \
        pytest.approx(rec["condition_number"], rel=1e-6)
    assert condition_number_mm_deg(J, np.diag(rows), units) == pytest.approx(s[0] / s[-1])
    text = summary(res, val)
    assert "outlier views left out: 12 (" in text and "the paper: 208.88" in text
    md = write_report(tmp_path, ReportInputs(res, val, q, T_bad)).read_text()
    assert "## Outlier views" in md and "| 12 |" in md and "208.88" in md


def test_the_chance_of_an_outlier_is_that_of_the_largest_of_n_clean_statistics():
    """OutlierView.chance, 1 - (1 - P(chi^2_6 > T))^n, against the largest of n = 40 chi^2_6
    draws simulated 200 000 times: the share of sets whose largest exceeds T."""
    from rmc.robust import ViewTest, chance_label, outlier_view

    rng = np.random.default_rng(3)
    largest = rng.chisquare(6, (200_000, 40)).max(axis=1)
    for T in (22.46, 25.3, 30.0):  # the bound at 1e-3, 5.03 sigma, 5.5 sigma
        stat = np.full(40, 3.0)
        stat[7] = T
        o = outlier_view(5, ViewTest(stat, np.zeros((40, 6)), 1.0, 22.46), 7)
        mc = float(np.mean(largest > T))
        assert o.chance == pytest.approx(mc, rel=0.05, abs=2e-4), (T, o.chance, mc)
    assert chance_label(0.0123) == "1.2%" and chance_label(1e-7) == "<0.001%"
