"""What the report and the printed summary say: the pairing, the settings, the warnings, the
paper comparison in true words, rendered HTML."""

import numpy as np
import pytest

from conftest import random_q
from rmc.calibration import summary
from rmc.dh import N_PARAMS, PARAMETER_NAMES, forward_kinematics
from rmc.geometry import pose_from_vector
from rmc.identify import IdentifyOptions, identify
from rmc.metrics import validate
from rmc.pipeline import verdicts
from rmc.report import ReportInputs, write_report


def _fit(nominal, wam, mode, pairs, n=24, seed=3, n_cal=16):
    rng = np.random.default_rng(seed)
    q = random_q(wam, n, rng)
    true = nominal + rng.normal(0, 1e-3, N_PARAMS)
    T = forward_kinematics(true, q) @ pose_from_vector(rng.normal(0, 5e-5, (n, 6)))
    c = slice(0, n_cal)
    ident = identify(nominal, q[c], T[c], IdentifyOptions(mode=mode, pairs=pairs,
                                                          outlier_p=0.0))
    val = validate(nominal, ident.calibrated, q[c], T[c], q[n_cal:], T[n_cal:], pairs)
    return ident, val, q[c], T[c], true - nominal


@pytest.mark.parametrize("mode,pairs,label", [
    ("relative", "consecutive", "mode relative (consecutive pairs)"),
    ("relative", "star", "mode relative (star pairs)"),
    ("absolute", "consecutive", "mode absolute,")])
def test_summary_names_the_pairing_only_where_there_is_one(nominal, wam, mode, pairs, label):
    ident, val, *_ = _fit(nominal, wam, mode, pairs)
    text = summary(ident, val)
    assert label in text
    if mode == "absolute":
        assert "pairs" not in text.splitlines()[0]


def test_report_states_settings_warnings_and_renders(nominal, wam, tmp_path):
    ident, val, q, T, injected = _fit(nominal, wam, "relative", "star", n_cal=10)
    warn = verdicts(ident, val)
    assert any("fewer than twice as many" in w for w in warn)  # 54 rows for 31 unknowns
    write_report(tmp_path, ReportInputs(ident, val, q, T, injected=injected,
                                        settings={"seed": 3, "noise": "joint_sigma_rad=1e-4"},
                                        warnings=warn))
    md = (tmp_path / "report.md").read_text()
    assert md.index("## Warnings") < md.index("## Identification")
    assert "| seed | 3 |" in md and "| noise | joint_sigma_rad=1e-4 |" in md
    assert "star pairs (every pose against the first)" in md and "consecutive pairs)" not in md
    assert "against the measurements" in md
    assert "*identified* Table II" not in md  # random errors: no Table II wording
    html = (tmp_path / "report.html").read_text()
    assert "**" not in html and "<strong>" in html and "<table>" in html


def test_table_ii_errors_are_worded_as_the_papers_identified_values(nominal, wam, tmp_path):
    ident, val, q, T, injected = _fit(nominal, wam, "relative", "consecutive")
    injected = np.array(injected)
    injected[PARAMETER_NAMES.index("7.theta")] = 1.080340  # the paper's 61.9 deg
    write_report(tmp_path, ReportInputs(ident, val, q, T, injected=injected))
    assert "the paper's *identified* Table II values" in (tmp_path / "report.md").read_text()


def test_verdicts_name_each_doubtful_result(nominal, wam):
    from dataclasses import replace

    from rmc.metrics import ErrorFigures

    ident, val, *_ = _fit(nominal, wam, "relative", "consecutive")
    assert verdicts(ident, val) == []  # 90 equations, converged, held-out error down
    stopped = replace(ident, stop_reason="max_iterations", converged=False)
    assert "stopped on max_iterations" in verdicts(stopped, val)[0]
    worse = replace(val, validation_after=ErrorFigures(
        val.validation_before.relative_position_mm * 2, 1.0, 1.0, 1.0))
    (w,) = verdicts(ident, worse)
    assert "held-out relative error rose" in w
    # a fit far off its measurements (rows shifted against their poses: 828 mm on
    # tests/data/wam_small, where it converged and nothing else said so)
    off = replace(ident, rms_after=(828.3, 101.6))
    (w,) = verdicts(off, val)
    assert w.startswith("after calibration the measurements still disagree with the model by "
                        "828.3 mm, 101.6 deg RMS, far beyond a camera's noise")
    assert verdicts(replace(ident, rms_after=(9.9, 0.99)), val) == []
