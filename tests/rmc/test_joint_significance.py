"""The joint model's significance test (identify.joint_model_p): joint terms the data do not
support are fixed at 0 by backward elimination, the rest are identified (rmc.identify)."""

from statistics import NormalDist

import numpy as np
import pytest

from conftest import random_q
from rmc.dh import N_PARAMS, forward_kinematics
from rmc.geometry import so3_exp
from rmc.identify import IdentifyOptions, identify
from rmc.joint_model import effective_angles, parameter_names

N_POSES = 40


def _measured(T: np.ndarray, rng: np.random.Generator) -> np.ndarray:
    """Board poses moved by Gaussian noise: 0.05 mm per axis, 0.1 mrad about the board axes."""
    noisy = T.copy()
    noisy[:, :3, 3] += rng.normal(0.0, 5e-5, (len(T), 3))
    noisy[:, :3, :3] = T[:, :3, :3] @ so3_exp(rng.normal(0.0, 1e-4, (len(T), 3)))
    return noisy


def _case(nominal, wam, seed, ratio_sigma=0.0, compliance_sigma=0.0):
    rng = np.random.default_rng(seed)
    q = random_q(wam, N_POSES, rng)
    tau = rng.normal(0.0, 15.0, q.shape)
    tau[:, 0] = 0.0                       # joint 1 upright: no gravity torque
    ratio = rng.normal(0.0, ratio_sigma, 7)
    compliance = np.abs(rng.normal(0.0, compliance_sigma, 7))
    true = nominal + rng.normal(0.0, 1e-3, N_PARAMS)
    T = forward_kinematics(true, effective_angles(q, tau, ratio, compliance))
    return q, tau, ratio, compliance, _measured(T, rng)


def _identify(nominal, wam, q, tau, T, joint_model, p=0.0):
    return identify(nominal, q, T, IdentifyOptions(joint_model=joint_model, joint_model_p=p),
                    wam.joint_limits_rad, tau)


def test_without_joint_errors_every_term_is_fixed_and_the_fit_is_the_geometric_one(nominal,
                                                                                   wam):
    """No joint errors: at p = 0.01 all 13 identifiable joint terms fail the test (seed 0), are
    reported with |x|/sigma below z = 2.576, and the result is the geometric calibration, with
    the sigma of the model whose terms are free."""
    q, tau, _, _, T = _case(nominal, wam, 0)
    geometric = _identify(nominal, wam, q, tau, T, "geometric")
    tested = _identify(nominal, wam, q, tau, T, "compliance_ratio", 0.01)
    full = _identify(nominal, wam, q, tau, T, "compliance_ratio")
    z_crit = NormalDist().inv_cdf(1 - 0.005)
    fixed = dict(tested.joint_terms_fixed)
    assert set(fixed) == set(parameter_names("compliance_ratio")) - {"1.compliance"}
    assert all(z < z_crit for z in fixed.values())
    # the first term fixed is the least significant one of the full fit
    joint = slice(N_PARAMS, None)
    z_full = np.abs(full.error[joint]) / full.std[joint]
    names = np.array(full.names[N_PARAMS:])
    ok = np.isfinite(z_full)
    assert tested.joint_terms_fixed[0][0] == names[ok][np.argmin(z_full[ok])]
    assert tested.joint_terms_fixed[0][1] == pytest.approx(z_full[ok].min(), rel=1e-9)
    assert np.all(tested.error[joint] == 0) and not tested.identified[joint].any()
    assert np.allclose(tested.calibrated.flat, geometric.calibrated.flat, atol=1e-12)
    assert tested.rank == geometric.rank
    # sigma is not the geometric fit's (conditioned on the fixed terms) but that of the same
    # fit with them free: the full model's, to the noise levels' estimate from its residual
    ok = tested.identified[:N_PARAMS]
    np.testing.assert_allclose(tested.std[:N_PARAMS][ok], full.std[:N_PARAMS][ok], rtol=1e-4)
    assert (tested.std[:N_PARAMS][ok] / geometric.std[:N_PARAMS][ok]).max() > 1.3  # 1.49


def test_joint_errors_the_data_show_are_kept(nominal, wam):
    """Ratios of 2e-3 and compliances of 1e-4 rad/(N m) under 15 N m: every term with
    |true|/sigma > 6 stays, identified within 3 sigma, and every kept term passes the test."""
    q, tau, ratio, compliance, T = _case(nominal, wam, 1, 2e-3, 1e-4)
    full = _identify(nominal, wam, q, tau, T, "compliance_ratio")
    tested = _identify(nominal, wam, q, tau, T, "compliance_ratio", 0.01)
    truth = np.r_[ratio, compliance]
    joint = slice(N_PARAMS, None)
    strong = full.identified[joint] & (np.abs(truth) > 6 * np.nan_to_num(full.std[joint],
                                                                        nan=np.inf))
    assert strong.sum() >= 8
    kept = tested.identified[joint]
    assert np.all(kept[strong])
    z_true = np.abs(tested.error[joint][kept] - truth[kept]) / tested.std[joint][kept]
    assert np.all(z_true < 3)
    z = np.abs(tested.error[joint][kept]) / tested.std[joint][kept]
    assert np.all(z >= NormalDist().inv_cdf(1 - 0.005))
    fixed = {n for n, _ in tested.joint_terms_fixed}
    assert fixed == {n for n, k, ok in zip(tested.names[N_PARAMS:], kept,
                                           full.identified[joint]) if ok and not k}


def test_the_level_is_checked():
    with pytest.raises(ValueError, match="joint_model_p"):
        IdentifyOptions(joint_model_p=1.0)


def test_the_report_names_the_fixed_terms(nominal, wam):
    """A fixed term is shown as fixed by the test with its |x|/sigma, not as N.A."""
    from rmc.report import ReportInputs, further_parameters

    q, tau, _, _, T = _case(nominal, wam, 0)
    ident = _identify(nominal, wam, q, tau, T, "compliance_ratio", 0.01)
    table = further_parameters(ReportInputs(ident, None, None, None))
    name, z = ident.joint_terms_fixed[0]
    unit = "ppm" if name.endswith(".ratio") else "µrad/(N·m)"
    assert f"| {name} | {unit} | 0 (fixed by the test, \\|x\\|/σ = {z:.2f}) |" in table
    assert "| 1.compliance | µrad/(N·m) | N.A. |" in table
