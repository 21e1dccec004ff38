"""Accuracy gates: limits on the figures of a finished calibration, for CI.

A gate compares one figure of a run with a limit from the ``gate.*`` config keys (all off,
``null``, by default). The figures are RMS values over the held-out poses (those not used to
identify), relative errors of consecutive (or star) pairs as in docs/method.md §2:

    key                           value                                        passes when
    gate.heldout_position_mm      RMS |Δp|, calibrated model against the       value <= limit
                                  measurements [mm]
    gate.heldout_orientation_deg  the same for the angle of Δφ [deg]           value <= limit
    gate.truth_position_mm        RMS |Δp|, calibrated model against the true  value <= limit
                                  robot at the commanded joints [mm]
    gate.truth_orientation_deg    the same for the angle of Δφ [deg]           value <= limit
    gate.floor_ratio              gate.heldout_position_mm's value over the    value <= limit
                                  noise floor (the true model against the
                                  same measurements)
    gate.max_rejected_share       rejected views / all views                   value <= limit
    gate.rank                     rank of the identification Jacobian          value == limit
    gate.normalised_rms           RMS of the identified errors' distance from  value <= limit
                                  the injected ones in their own sigma
                                  (`rmc.metrics.sigma_check`; 1 when sigma is
                                  honest)

The truth, floor and normalised-RMS gates need a simulation (rmc-calibrate, or a dataset with
truth.yaml). A gate whose figure the run does not have (a truth gate on real data, a held-out
gate when no pose was held out) is *not available*, and that **fails** the gate with the
reason: a gate that was asked for never passes silently. ``gate.junit=FILE`` writes the
verdicts as a JUnit XML file (one ``<testsuite>``, a ``<testcase>`` per gate, a ``<failure>``
for each failed one) that CI servers display.
"""

from __future__ import annotations

import json
import math
import xml.etree.ElementTree as ET
from collections.abc import Mapping
from dataclasses import dataclass, fields
from pathlib import Path
from typing import Any

import numpy as np
import yaml

from .dataset import atomic_write_bytes, atomic_write_text, write_yaml
from .dh import PARAMETER_NAMES
from .exceptions import ConfigError
from .report import replace_report_section
from .settings import Section

PASS, FAIL, NOT_AVAILABLE = "pass", "fail", "not available"


@dataclass(frozen=True)
class GateSpec:
    """The limits of the ``gate.*`` keys; None: that gate is off.

    Attributes
    ----------
    heldout_position_mm, heldout_orientation_deg : float or None
        Upper limits of the held-out relative RMS against the measurements (mm, deg).
    truth_position_mm, truth_orientation_deg : float or None
        Upper limits of the held-out relative RMS against the true robot (mm, deg).
    floor_ratio : float or None
        Upper limit of held-out position RMS / noise floor (dimensionless).
    max_rejected_share : float or None
        Upper limit of rejected views / all views, from 0 to 1.
    rank : int or None
        The expected rank of the identification Jacobian.
    normalised_rms : float or None
        Upper limit of the identified errors' normalised RMS against the injected ones.
    junit : str or None
        Where to write the JUnit XML file (a path; the app makes it absolute).
    """

    heldout_position_mm: float | None = None
    heldout_orientation_deg: float | None = None
    truth_position_mm: float | None = None
    truth_orientation_deg: float | None = None
    floor_ratio: float | None = None
    max_rejected_share: float | None = None
    rank: int | None = None
    normalised_rms: float | None = None
    junit: str | None = None

    def active(self) -> list[str]:
        """The names (without ``gate.``) of the gates that are on, in the table's order."""
        return [f.name for f in fields(self) if f.name != "junit" and
                getattr(self, f.name) is not None]


def gate_spec(mapping: Mapping[str, Any] | None) -> GateSpec:
    """The ``gate`` config group (a plain mapping) -> `GateSpec`.

    Raises
    ------
    ConfigError
        A key that is not a gate, or a limit that is not a positive number (a share from 0
        to 1, a rank an integer from 1 to 36), naming the key.
    """
    g = Section(mapping, "gate")
    known = [f.name for f in fields(GateSpec)]
    for key in g.mapping:
        if key not in known:
            raise ConfigError(f"gate.{key}: not a gate (known: "
                              f"{', '.join('gate.' + k for k in known)})")

    def limit(key: str, **kw) -> float | None:
        return None if g.mapping.get(key) is None else g.float(key, **kw)

    rank = None if g.mapping.get("rank") is None else g.int("rank", min=1)
    if rank is not None and rank > len(PARAMETER_NAMES):
        raise ConfigError(f"gate.rank: expected an integer from 1 to {len(PARAMETER_NAMES)}, "
                          f"got {rank!r}")
    junit = g.mapping.get("junit")
    return GateSpec(
        heldout_position_mm=limit("heldout_position_mm", positive=True),
        heldout_orientation_deg=limit("heldout_orientation_deg", positive=True),
        truth_position_mm=limit("truth_position_mm", positive=True),
        truth_orientation_deg=limit("truth_orientation_deg", positive=True),
        floor_ratio=limit("floor_ratio", positive=True),
        max_rejected_share=limit("max_rejected_share", min=0.0, max=1.0),
        rank=rank, normalised_rms=limit("normalised_rms", positive=True),
        junit=None if junit in (None, "") else str(junit))


@dataclass(frozen=True)
class GateFigures:
    """The figures of one run that the gates read; None: the run does not have it.

    Attributes
    ----------
    heldout_position_mm, heldout_orientation_deg : float or None
        Held-out relative RMS, calibrated model against the measurements.
    truth_position_mm, truth_orientation_deg : float or None
        Held-out relative RMS, calibrated model against the true robot (simulations).
    noise_floor_position_mm : float or None
        Held-out relative position RMS of the true model against the measurements.
    n_rejected, n_views : int
        Views without a measurement, and all views.
    rank : int or None
    normalised_rms : float or None
        The identified errors against the injected ones in their own sigma (simulations).
    """

    heldout_position_mm: float | None
    heldout_orientation_deg: float | None
    truth_position_mm: float | None
    truth_orientation_deg: float | None
    noise_floor_position_mm: float | None
    n_rejected: int
    n_views: int
    rank: int | None
    normalised_rms: float | None = None


def figures_from_metrics(metrics: Mapping[str, Any]) -> GateFigures:
    """`GateFigures` from a metrics.json mapping (the layout rmc-calibrate writes)."""
    def rel(block: Mapping | None, name: str) -> tuple[float | None, float | None]:
        f = (block or {}).get(name)
        if f is None:
            return None, None
        return f["relative_position_mm"], f["relative_orientation_deg"]

    hp, ho = rel(metrics.get("validation"), "validation_after")
    tp, to = rel(metrics.get("validation_against_truth"), "calibrated_vs_truth")
    fp, _ = rel(metrics.get("validation_against_truth"), "true_model_vs_measurements")
    n_rej = int(metrics.get("n_rejected") or 0)
    n_views = int(metrics.get("n_calibration") or 0) + int(metrics.get("n_validation") or 0) \
        + n_rej
    rank = metrics.get("rank")
    sigma = metrics.get("sigma_check") or {}
    return GateFigures(hp, ho, tp, to, fp, n_rej, n_views, None if rank is None else int(rank),
                       sigma.get("normalised_rms"))


@dataclass(frozen=True)
class GateResult:
    """One gate's verdict.

    Attributes
    ----------
    name : str
        The config key, e.g. ``gate.truth_position_mm``.
    limit : float or int
    value : float or int or None
        None when not available.
    verdict : {'pass', 'fail', 'not available'}
    unit : str
        ``mm``, ``deg`` or empty.
    reason : str
        Why the value is not available (empty otherwise).
    """

    name: str
    limit: float | int
    value: float | int | None
    verdict: str
    unit: str = ""
    reason: str = ""

    @property
    def passed(self) -> bool:
        return self.verdict == PASS

    def message(self) -> str:
        """One line: the gate, both numbers and the verdict."""
        u = f" {self.unit}" if self.unit else ""
        if self.verdict == NOT_AVAILABLE:
            return f"{self.name}: not available ({self.reason}; limit {_num(self.limit)}{u})"
        if self.name == "gate.rank":
            op = "=" if self.passed else "!="
            return f"{self.name}: rank {self.value} {op} expected {self.limit}"
        op = "<=" if self.passed else ">"
        return f"{self.name}: {_num(self.value)}{u} {op} limit {_num(self.limit)}{u}"

    def as_dict(self) -> dict:
        out = {"name": self.name, "limit": self.limit, "value": self.value,
               "verdict": self.verdict, "unit": self.unit}
        if self.reason:
            out["reason"] = self.reason
        return out


def _num(v: float | int | None) -> str:
    if isinstance(v, (int, np.integer)):
        return str(int(v))
    return "n/a" if v is None else f"{float(v):.4g}"


_NO_TRUTH = "no truth: not a simulated dataset"
_NO_HELDOUT = "no held-out poses"


def _value(name: str, f: GateFigures) -> tuple[float | int | None, str, str]:
    """(value, unit, reason when not available) of the gate ``name``."""
    if name == "heldout_position_mm":
        return f.heldout_position_mm, "mm", _NO_HELDOUT
    if name == "heldout_orientation_deg":
        return f.heldout_orientation_deg, "deg", _NO_HELDOUT
    if name == "truth_position_mm":
        return f.truth_position_mm, "mm", _NO_TRUTH
    if name == "truth_orientation_deg":
        return f.truth_orientation_deg, "deg", _NO_TRUTH
    if name == "floor_ratio":
        if f.heldout_position_mm is None:
            return None, "", _NO_HELDOUT
        if f.noise_floor_position_mm is None:
            return None, "", "no noise floor: it needs the truth (a simulated dataset)"
        if f.noise_floor_position_mm <= 0:
            return None, "", "the noise floor is zero (no measurement noise)"
        return f.heldout_position_mm / f.noise_floor_position_mm, "", ""
    if name == "max_rejected_share":
        if f.n_views == 0:
            return None, "", "no views"
        return f.n_rejected / f.n_views, "", ""
    if name == "rank":
        return f.rank, "", "no identification"
    if name == "normalised_rms":
        return f.normalised_rms, "", _NO_TRUTH
    raise KeyError(name)


def evaluate_gates(spec: GateSpec, figures: GateFigures) -> list[GateResult]:
    """The verdict of every gate that is on, in the order of `GateSpec`'s fields."""
    out = []
    for name in spec.active():
        limit = getattr(spec, name)
        value, unit, why = _value(name, figures)
        if value is None or (isinstance(value, float) and not math.isfinite(value)):
            out.append(GateResult(f"gate.{name}", limit, None, NOT_AVAILABLE, unit,
                                  why if value is None else "the figure is not finite"))
            continue
        ok = value == limit if name == "rank" else value <= limit
        out.append(GateResult(f"gate.{name}", limit, value if name == "rank" else float(value),
                              PASS if ok else FAIL, unit))
    return out


def failure_line(results: list[GateResult]) -> str | None:
    """The last line a run prints when a gate failed (None when all passed)."""
    bad = [r for r in results if not r.passed]
    if not bad:
        return None
    head = "gate failed" if len(bad) == 1 else f"{len(bad)} of {len(results)} gates failed"
    return f"{head}: " + "; ".join(r.message() for r in bad)


def gates_markdown(results: list[GateResult]) -> list[str]:
    """The report's section: one row per gate (limit, value, verdict)."""
    lines = ["## Gates", "",
             "Limits set with gate.* keys; a figure the run does not have fails its gate.", "",
             "| gate | limit | value | verdict |", "|---|---|---|---|"]
    for r in results:
        u = f" {r.unit}" if r.unit else ""
        op = "=" if r.name == "gate.rank" else "≤"
        verdict = r.verdict if not r.reason else f"{r.verdict}: {r.reason}"
        value = "–" if r.value is None else f"{_num(r.value)}{u}"
        lines.append(f"| {r.name} | {op} {_num(r.limit)}{u} | {value} | {verdict} |")
    return lines


def junit_xml(results: list[GateResult], suite: str, run_dir: str | None = None) -> bytes:
    """A JUnit XML document: one testsuite named ``suite``, a testcase per gate, a
    ``<failure>`` with the gate's message for each one that did not pass."""
    failures = sum(not r.passed for r in results)
    root = ET.Element("testsuites", name=suite, tests=str(len(results)),
                      failures=str(failures), errors="0")
    ts = ET.SubElement(root, "testsuite", name=suite, tests=str(len(results)),
                       failures=str(failures), errors="0", skipped="0", time="0")
    if run_dir is not None:
        props = ET.SubElement(ts, "properties")
        ET.SubElement(props, "property", name="run_dir", value=run_dir)
    for r in results:
        tc = ET.SubElement(ts, "testcase", classname="rmc.gates", name=r.name, time="0")
        if r.passed:
            ET.SubElement(tc, "system-out").text = r.message()
        else:
            ET.SubElement(tc, "failure", message=r.message(),
                          type="not-available" if r.verdict == NOT_AVAILABLE else
                          "gate-failed").text = r.message()
    ET.indent(root)
    return ET.tostring(root, encoding="utf-8", xml_declaration=True) + b"\n"


def write_junit(path: Path | str, results: list[GateResult], suite: str,
                run_dir: str | None = None) -> None:
    atomic_write_bytes(path, junit_xml(results, suite, run_dir))


def record_gates(out_dir: Path | str, results: list[GateResult],
                 metrics: Mapping[str, Any] | None = None) -> None:
    """Add ``gates`` to calibration.yaml, a section to the report and ``gates`` to
    metrics.json in the run folder ``out_dir`` (each file that exists; every write atomic,
    metrics.json last). ``metrics``: what metrics.json is to hold (else the file's own)."""
    out = Path(out_dir)
    entries = [r.as_dict() for r in results]
    if (out / "calibration.yaml").is_file():
        rec = yaml.safe_load((out / "calibration.yaml").read_text()) or {}
        rec["gates"] = entries
        write_yaml(out / "calibration.yaml", rec)
    if results and (out / "report.md").is_file():
        replace_report_section(out, "## Gates", gates_markdown(results))
    if metrics is None and (out / "metrics.json").is_file():
        metrics = json.loads((out / "metrics.json").read_text())
    if metrics is not None:
        atomic_write_text(out / "metrics.json",
                          json.dumps({**metrics, "gates": entries}, indent=2) + "\n")


__all__ = ["GateSpec", "GateFigures", "GateResult", "gate_spec", "figures_from_metrics",
           "evaluate_gates", "failure_line", "gates_markdown",
           "junit_xml", "write_junit", "record_gates", "PASS", "FAIL", "NOT_AVAILABLE"]
