"""The report shows a joint model: its table rows in display units and its figure."""

import numpy as np

from conftest import random_q
from rmc.dh import N_PARAMS, forward_kinematics
from rmc.identify import IdentifyOptions, identify
from rmc.joint_model import effective_angles
from rmc.metrics import validate
from rmc.report import ReportInputs, further_parameters, write_report


def test_joint_block_in_table_and_figure(nominal, wam, tmp_path):
    rng = np.random.default_rng(7)
    q = random_q(wam, 30, rng)
    tau = rng.normal(0.0, 15.0, q.shape)
    tau[:, 0] = 0.0
    rho, c = rng.normal(0.0, 1e-3, 7), np.abs(rng.normal(0.0, 1e-4, 7))
    true = nominal + rng.normal(0, 1e-3, N_PARAMS)
    T = forward_kinematics(true, effective_angles(q, tau, rho, c))
    ident = identify(nominal, q, T, IdentifyOptions(joint_model="compliance_ratio"), None, tau)
    injected = {f"{k + 1}.ratio": float(v) for k, v in enumerate(rho)}
    injected.update({f"{k + 1}.compliance": float(v) for k, v in enumerate(c)})
    inp = ReportInputs(ident, validate(nominal, ident.calibrated_parameters, q, T,
                                       tau_cal=tau), q, T, injected_extra=injected,
                       tau_cal_Nm=tau)
    table = further_parameters(inp)
    k = ident.names.index("2.compliance")
    # injected -> identified in µrad/(N m); noise-free data: identified equals injected
    assert f"| 2.compliance | µrad/(N·m) | {1e6 * c[1]:+.4g} | {1e6 * ident.error[k]:+.4g} ±" \
        in table
    assert abs(ident.error[k] - c[1]) < 1e-9
    assert "| 1.compliance | µrad/(N·m) |" in table and "| N.A. |" in table
    write_report(tmp_path, inp)
    md = (tmp_path / "report.md").read_text()
    assert "![joint model](fig_joint_parameters.png)" in md
    assert (tmp_path / "fig_joint_parameters.png").stat().st_size > 10_000
