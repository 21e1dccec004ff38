"""The joint model's effective angles and names, and its Jacobian columns in the residual kinds
(against central differences of the pose errors at the effective angles)."""

import numpy as np
import pytest

from conftest import random_q
from rmc.dh import N_PARAMS, forward_kinematics
from rmc.joint_model import (
    JOINT_MODELS,
    effective_angles,
    needs_torques,
    parameter_names,
    parameter_vector,
    ratio_and_compliance,
)
from rmc.parameters import Parameters, joint_block
from rmc.residuals import Observations, errors_and_jacobian, pose_errors, residual_kind


def _case(nominal, wam, seed, n=10):
    rng = np.random.default_rng(seed)
    q = random_q(wam, n, rng)
    tau = rng.normal(0.0, 15.0, (n, 7))
    ratio = rng.normal(0.0, 2e-3, 7)
    compliance = np.abs(rng.normal(0.0, 1e-4, 7))
    # measurements far from the model: DH errors of ~0.05 and joint errors of a few mrad
    true = nominal + rng.normal(0, 0.05, N_PARAMS)
    q_true = effective_angles(q, tau, 3 * ratio, 2 * compliance)
    return q, tau, ratio, compliance, forward_kinematics(true, q_true)


def test_names_and_vectors():
    assert parameter_names("geometric") == ()
    assert parameter_names("compliance") == tuple(f"{k}.compliance" for k in range(1, 8))
    assert parameter_names("compliance_ratio")[:2] == ("1.ratio", "2.ratio")
    assert parameter_names("compliance_ratio")[7] == "1.compliance"
    assert [needs_torques(m) for m in JOINT_MODELS] == [False, True, True]
    rho, c = np.arange(7) * 1e-3, np.arange(7) * 1e-5
    for model in JOINT_MODELS:
        x = parameter_vector(model, rho, c)
        assert x.shape == (len(parameter_names(model)),)
        r2, c2 = ratio_and_compliance(model, x)
        assert np.array_equal(r2, rho if model == "compliance_ratio" else np.zeros(7))
        assert np.array_equal(c2, c if model != "geometric" else np.zeros(7))
    with pytest.raises(ValueError, match="joint_model must be one of"):
        parameter_names("elastic")
    with pytest.raises(ValueError, match="has 14 parameters, got 7"):
        ratio_and_compliance("compliance_ratio", c)


def test_effective_angles(nominal, wam):
    q, tau, ratio, compliance, _ = _case(nominal, wam, 0)
    assert np.array_equal(effective_angles(q, None, np.zeros(7), np.zeros(7)), q)
    np.testing.assert_allclose(effective_angles(q, tau, ratio, compliance),
                               q * (1 + ratio) - compliance * tau, rtol=0, atol=1e-15)
    with pytest.raises(ValueError, match="tau1..tau7"):
        effective_angles(q, None, ratio, compliance)


def _params(nominal, joint_model, x):
    return Parameters.from_dh(nominal, [(joint_block(joint_model), x)])


@pytest.mark.parametrize("mode,pairs", [("absolute", "consecutive"), ("relative", "consecutive"),
                                        ("relative", "star")])
@pytest.mark.parametrize("joint_model", ["compliance", "compliance_ratio"])
def test_columns_equal_central_differences(nominal, wam, mode, pairs, joint_model):
    # the joint block's columns of the residual kinds, at a point far from the truth
    q, tau, ratio, compliance, T = _case(nominal, wam, 1)
    x = parameter_vector(joint_model, ratio, compliance)
    rho, c = ratio_and_compliance(joint_model, x)  # the model's own (no ratio in compliance)
    kind, obs = residual_kind(mode, pairs), Observations(q, T, tau)
    e, J_all = kind.errors_and_jacobian(_params(nominal, joint_model, x), obs)
    J = J_all[:, N_PARAMS:]
    assert np.abs(e).max() > 0.05 and J.shape == (e.size, x.size)
    # the errors are those of the DH chain at the effective angles
    e_dh, J_dh = errors_and_jacobian(nominal, effective_angles(q, tau, rho, c), T, mode, pairs)
    np.testing.assert_array_equal(e, e_dh)
    np.testing.assert_allclose(J_all[:, :N_PARAMS], J_dh, rtol=0, atol=1e-15)

    def errors(x_):
        r_, c_ = ratio_and_compliance(joint_model, x_)
        return pose_errors(nominal, effective_angles(q, tau, r_, c_), T, mode, pairs).ravel()

    Jfd = np.zeros_like(J)
    for k, name in enumerate(parameter_names(joint_model)):
        h = 1e-6 if name.endswith("ratio") else 1e-8  # ~1e-5 rad of joint angle either way
        d = np.zeros(x.size)
        d[k] = h
        Jfd[:, k] = -(errors(x + d) - errors(x - d)) / (2 * h)
    scale = np.abs(Jfd).max(axis=0)
    assert np.all(scale > 0)
    assert np.max(np.abs(J - Jfd) / scale) <= 1e-6


def test_columns_are_the_theta_columns_scaled_per_pose_in_absolute_mode(nominal, wam):
    q, tau, ratio, compliance, T = _case(nominal, wam, 2)
    x = parameter_vector("compliance_ratio", ratio, compliance)
    _, J = residual_kind("absolute").errors_and_jacobian(
        _params(nominal, "compliance_ratio", x), Observations(q, T, tau))
    J = J[:, N_PARAMS:]
    _, J_dh = errors_and_jacobian(nominal, effective_angles(q, tau, ratio, compliance), T,
                                  "absolute")
    theta = [4 * k for k in range(1, 8)]
    rows_q = np.repeat(q, 6, axis=0)
    rows_tau = np.repeat(tau, 6, axis=0)
    np.testing.assert_allclose(J[:, :7], J_dh[:, theta] * rows_q, rtol=0, atol=1e-12)
    np.testing.assert_allclose(J[:, 7:], -J_dh[:, theta] * rows_tau, rtol=0, atol=1e-11)


def test_geometric_model_has_no_block(nominal, wam):
    assert joint_block("geometric") is None
    q, tau, _, _, T = _case(nominal, wam, 3)
    e, J = residual_kind("relative").errors_and_jacobian(Parameters.from_dh(nominal),
                                                         Observations(q, T, tau))
    assert J.shape == (e.size, N_PARAMS)
    np.testing.assert_array_equal(e, pose_errors(nominal, q, T).ravel())


def test_compliance_without_torques_is_refused(nominal, wam):
    q, tau, ratio, compliance, T = _case(nominal, wam, 4)
    params = _params(nominal, "compliance", compliance)
    with pytest.raises(ValueError, match="tau1..tau7"):
        residual_kind("absolute").errors_and_jacobian(params, Observations(q, T))


def test_a_joint_without_torque_loses_its_compliance_to_the_rank_rule(nominal, wam):
    # joint 1 of an upright arm holds no gravity torque: its compliance moves no pose, so the
    # structural rank (checked with joint limits) must not demand it
    from rmc.identify import IdentifyOptions, identify, loaded_joints

    q, tau, ratio, compliance, _ = _case(nominal, wam, 5, n=30)
    tau[:, 0] = 0.0
    T = forward_kinematics(nominal, effective_angles(q, tau, ratio, compliance))
    assert loaded_joints(tau).tolist() == [False] + [True] * 6
    assert loaded_joints(None) is None
    ident = identify(nominal, q, T, IdentifyOptions(mode="absolute",
                                                    joint_model="compliance_ratio"),
                     wam.joint_limits_rad, tau)
    assert ident.unidentified == ["n.theta", "n.d", "1.compliance"]
    k = ident.names.index("2.compliance")
    assert abs(ident.error[k] - compliance[1]) < 1e-9
