"""rmc.gates: limits from the gate.* keys, verdicts, the JUnit file, the record in a run folder."""

import json
import xml.etree.ElementTree as ET

import numpy as np
import pytest
import yaml

from conftest import random_q
from rmc.dh import DHTable, forward_kinematics
from rmc.exceptions import ConfigError
from rmc.gates import (
    FAIL,
    NOT_AVAILABLE,
    PASS,
    GateFigures,
    evaluate_gates,
    failure_line,
    figures_from_metrics,
    gate_spec,
    junit_xml,
    record_gates,
)
from rmc.metrics import truth_comparison
from rmc.report import markdown_to_html

SIM = GateFigures(heldout_position_mm=0.266, heldout_orientation_deg=0.060,
                  truth_position_mm=0.179, truth_orientation_deg=0.042,
                  noise_floor_position_mm=0.227, n_rejected=2, n_views=25, rank=31)
REAL = GateFigures(0.266, 0.060, None, None, None, 0, 23, 31)


def test_all_gates_off_by_default():
    spec = gate_spec(yaml.safe_load(open("configs/gate/default.yaml")))
    assert spec.active() == [] and spec.junit is None
    assert evaluate_gates(spec, SIM) == [] and failure_line([]) is None


@pytest.mark.parametrize("mapping, message", [
    ({"truth_positon_mm": 1}, "gate.truth_positon_mm: not a gate"),
    ({"heldout_position_mm": -1}, "gate.heldout_position_mm: expected a positive number"),
    ({"max_rejected_share": 1.5}, "gate.max_rejected_share: expected a number from 0 to 1"),
    ({"rank": 30.5}, "gate.rank: expected an integer"),
    ({"rank": 40}, "gate.rank: expected an integer from 1 to 36"),
    ({"floor_ratio": "abc"}, "gate.floor_ratio: expected a number, got 'abc'"),
])
def test_bad_limits_are_one_line_naming_the_key(mapping, message):
    with pytest.raises(ConfigError, match="^" + message.replace("(", r"\(")):
        gate_spec(mapping)


def test_verdicts_values_and_comparisons():
    spec = gate_spec({"heldout_position_mm": 0.3, "heldout_orientation_deg": 0.05,
                      "truth_position_mm": 0.179, "truth_orientation_deg": 1,
                      "floor_ratio": 1.1, "max_rejected_share": 0.05, "rank": 31})
    got = {r.name: r for r in evaluate_gates(spec, SIM)}
    assert list(got) == ["gate.heldout_position_mm", "gate.heldout_orientation_deg",
                         "gate.truth_position_mm", "gate.truth_orientation_deg",
                         "gate.floor_ratio", "gate.max_rejected_share", "gate.rank"]
    assert got["gate.heldout_position_mm"].verdict == PASS
    assert got["gate.heldout_orientation_deg"].verdict == FAIL  # 0.060 > 0.05
    assert got["gate.truth_position_mm"].verdict == PASS  # equal to the limit passes
    assert got["gate.floor_ratio"].value == pytest.approx(0.266 / 0.227)
    assert got["gate.floor_ratio"].verdict == FAIL  # 1.17 > 1.1
    assert got["gate.max_rejected_share"].value == pytest.approx(2 / 25)
    assert got["gate.max_rejected_share"].verdict == FAIL
    assert got["gate.rank"].verdict == PASS
    assert evaluate_gates(gate_spec({"rank": 34}), SIM)[0].verdict == FAIL  # equality
    line = failure_line(list(got.values()))
    assert line.startswith("3 of 7 gates failed: gate.heldout_orientation_deg: 0.06 deg > "
                           "limit 0.05 deg; gate.floor_ratio: 1.172 > limit 1.1; ")


def test_truth_gates_on_real_data_fail_as_not_available():
    spec = gate_spec({"truth_position_mm": 1.0, "floor_ratio": 2, "heldout_position_mm": 1})
    r = evaluate_gates(spec, REAL)
    assert [x.verdict for x in r] == [PASS, NOT_AVAILABLE, NOT_AVAILABLE]
    assert not r[1].passed and "not a simulated dataset" in r[1].reason
    assert failure_line(r).startswith("2 of 3 gates failed: gate.truth_position_mm: not "
                                      "available (no truth")
    none_held = GateFigures(None, None, None, None, None, 0, 30, 31)
    assert evaluate_gates(spec, none_held)[2].reason == "no held-out poses"


def test_junit_file_has_a_testcase_per_gate_and_a_failure_for_each_failed_one():
    spec = gate_spec({"truth_position_mm": 0.01, "rank": 31, "floor_ratio": 2})
    results = evaluate_gates(spec, REAL)
    root = ET.fromstring(junit_xml(results, "rmc-calibrate gates", "/runs/1"))
    suite = root.find("testsuite")
    assert suite.get("tests") == "3" and suite.get("failures") == "2"
    cases = suite.findall("testcase")
    assert [c.get("name") for c in cases] == ["gate.truth_position_mm", "gate.floor_ratio",
                                              "gate.rank"]
    assert [c.find("failure") is not None for c in cases] == [True, True, False]
    assert "not available" in cases[0].find("failure").get("message")


def test_figures_from_metrics_reads_the_metrics_json_layout():
    fig = lambda p, o: {"relative_position_mm": p, "relative_orientation_deg": o,  # noqa: E731
                        "absolute_position_mm": 9.0, "absolute_orientation_deg": 9.0}
    m = {"rank": 31, "n_calibration": 15, "n_validation": 8, "n_rejected": 2,
         "validation": {"validation_after": fig(0.27, 0.06), "validation_before": fig(5, 1)},
         "validation_against_truth": {"calibrated_vs_truth": fig(0.18, 0.04),
                                      "nominal_vs_truth": fig(5, 1),
                                      "true_model_vs_measurements": fig(0.23, 0.03)}}
    assert figures_from_metrics(m) == GateFigures(0.27, 0.06, 0.18, 0.04, 0.23, 2, 25, 31)
    real = figures_from_metrics({**m, "validation_against_truth": None})
    assert real.truth_position_mm is None and real.noise_floor_position_mm is None


def test_truth_comparison_matches_a_direct_computation(wam, nominal):
    rng = np.random.default_rng(3)
    true_dh = DHTable(nominal.values + rng.normal(0, 1e-3, nominal.values.shape))
    calibrated = DHTable(true_dh.values + rng.normal(0, 1e-4, nominal.values.shape))
    q = random_q(wam, 6, rng)
    T_meas = forward_kinematics(true_dh, q)
    T_meas[:, :3, 3] += rng.normal(0, 2e-4, (6, 3))
    t = truth_comparison(nominal, calibrated, q, forward_kinematics(true_dh, q), T_meas)
    # independently: consecutive pairs, Δp = (p_j - p_i)_reference - (p_j - p_i)_model

    def rel_rms_mm(T_ref, T_model):
        dp = np.diff(T_ref[:, :3, 3], axis=0) - np.diff(T_model[:, :3, 3], axis=0)
        return np.sqrt(np.mean(np.sum(dp ** 2, axis=1))) * 1e3

    Tc, Tt = forward_kinematics(calibrated, q), forward_kinematics(true_dh, q)
    assert t.calibrated_vs_truth.relative_position_mm == pytest.approx(rel_rms_mm(Tt, Tc))
    assert t.true_model_vs_measurements.relative_position_mm == pytest.approx(
        rel_rms_mm(T_meas, Tt))
    assert t.nominal_vs_truth.relative_position_mm == pytest.approx(
        rel_rms_mm(Tt, forward_kinematics(nominal, q)))
    assert truth_comparison(nominal, calibrated, q[:1], forward_kinematics(true_dh, q[:1]),
                            T_meas[:1]) is None


def test_record_gates_writes_metrics_calibration_and_report(tmp_path):
    (tmp_path / "metrics.json").write_text(json.dumps({"rank": 31}))
    (tmp_path / "calibration.yaml").write_text(yaml.safe_dump({"mode": "relative"}))
    md = "# title\n\nheadline\n\n## Identification\n\n- rank 31\n"
    (tmp_path / "report.md").write_text(md)
    (tmp_path / "report.html").write_text(markdown_to_html(md, "title"))
    results = evaluate_gates(gate_spec({"rank": 31, "truth_position_mm": 1}), REAL)
    for _ in range(2):  # a second record replaces the section, it does not add one
        record_gates(tmp_path, results)
    m = json.loads((tmp_path / "metrics.json").read_text())
    assert m["rank"] == 31 and [g["verdict"] for g in m["gates"]] == [NOT_AVAILABLE, PASS]
    assert yaml.safe_load((tmp_path / "calibration.yaml").read_text())["gates"][1] == {
        "name": "gate.rank", "limit": 31, "value": 31, "verdict": "pass", "unit": ""}
    report = (tmp_path / "report.md").read_text()
    assert report.count("## Gates") == 1
    assert report.index("## Gates") < report.index("## Identification")
    assert "| gate.rank | = 31 | 31 | pass |" in report
    assert "<h2>Gates</h2>" in (tmp_path / "report.html").read_text()


def test_the_normalised_rms_gate_reads_the_sigma_check_and_needs_the_truth():
    spec = gate_spec({"normalised_rms": 1.25})
    m = {"rank": 31, "n_calibration": 40, "n_validation": 20, "n_rejected": 0,
         "sigma_check": {"normalised_rms": 1.38, "within_3sigma": 0.935, "parameters": 31}}
    (r,) = evaluate_gates(spec, figures_from_metrics(m))
    assert (r.name, r.value, r.verdict) == ("gate.normalised_rms", 1.38, FAIL)
    assert r.message() == "gate.normalised_rms: 1.38 > limit 1.25"
    m["sigma_check"]["normalised_rms"] = 0.97
    assert evaluate_gates(spec, figures_from_metrics(m))[0].verdict == PASS
    (real,) = evaluate_gates(spec, REAL)
    assert real.verdict == NOT_AVAILABLE and "not a simulated dataset" in real.reason
