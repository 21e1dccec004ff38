"""The calibration report: report.md (and report.html) with the paper's Table II side by side,
rank and kappa, before/after error figures, measurement accuracy, rejected views, and PNG
figures (the paper's Figs. 7 and 8, identified vs injected errors, singular values)."""

from __future__ import annotations

import html
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from .calibration import length_scale
from .dataset import atomic_write_text, lens_label
from .dh import COLS, IS_ANGLE, PARAMETER_NAMES, ROWS, DHTable
from .identify import PAPER_CONDITION_NUMBER, Identification, singular_threshold
from .kinematics import board_pose
from .metrics import (
    ErrorFigures,
    HeldOutReprojection,
    SigmaCheck,
    TruthComparison,
    Validation,
    effective_truth,
)
from .parameters import DISPLAY_UNITS
from .pose_errors import Pairing
from .robust import chance_label


@dataclass(frozen=True)
class MeasurementAccuracy:
    """Measured against true board poses (simulation only).

    Attributes
    ----------
    position_error_mm : array, shape (k,)
    orientation_error_deg : array, shape (k,)
    """

    position_error_mm: np.ndarray
    orientation_error_deg: np.ndarray

    def as_dict(self) -> dict:
        p, a = self.position_error_mm, self.orientation_error_deg
        return {"median_position_mm": float(np.median(p)), "max_position_mm": float(p.max()),
                "median_orientation_deg": float(np.median(a)),
                "max_orientation_deg": float(a.max()), "views": int(p.size)}


@dataclass(frozen=True)
class ReportInputs:
    """Everything the report shows; simulation-only parts are None for real data.

    Attributes
    ----------
    identification : Identification
    validation : Validation
        Against the measurements.
    q_cal_rad : array, shape (n, 7)
    T_cal_meas : array, shape (n, 4, 4)
        Identification poses and their measurements (for Figs. 7/8).
    injected : array, shape (36,), optional
        Injected DH errors, m and rad.
    injected_extra : dict of str -> float, optional
        Injected values of parameters beyond the DH table (by name, internal units).
    settings : dict of str -> value
        The run's settings, shown at the top (seed, errors, noise, camera, board, poses, ...).
    warnings : list of str
        Verdicts that make the result doubtful, shown first.
    tau_cal_Nm : array, shape (n, 7), optional
        Joint torques of the identification poses (a joint model's effective angles).
    estimated_camera, dataset_camera : dict, optional
        Intrinsics estimated from the views and the dataset's own (``width, height, K,
        dist``), when the measurement estimated them.
    truth : TruthComparison, optional
    measurement_accuracy : MeasurementAccuracy, optional
    rejections : list of (pose_id, reason)
    corners_left_out : dict, optional
        `rmc.dataset.CornerCounts.summary` of the measured views: the corners detected, used
        and left out by reason, and the views most affected.
    timings_s : dict of str -> float
    title : str
    reference_frame : str
        The frame the chain and the measurements are written in (``camera`` for
        eye-to-hand, ``board`` for eye-in-hand; `rmc.setup`), for the figures' axes.
    reprojection : HeldOutReprojection, optional
        A pixel fit's held-out corners, reprojected by each model.
    sigma : SigmaCheck, optional
        The identified errors against the injected ones in their own sigma (simulations).
    """

    identification: Identification
    validation: Validation
    q_cal_rad: np.ndarray
    T_cal_meas: np.ndarray
    injected: np.ndarray | None = None
    truth: TruthComparison | None = None
    measurement_accuracy: MeasurementAccuracy | None = None
    rejections: list[tuple[int, str]] = field(default_factory=list)
    timings_s: dict[str, float] = field(default_factory=dict)
    title: str = "rmc calibration report"
    injected_extra: dict[str, float] | None = None
    settings: dict[str, object] = field(default_factory=dict)
    warnings: list[str] = field(default_factory=list)
    board_phase: dict | None = None
    estimated_camera: dict | None = None
    dataset_camera: dict | None = None
    tau_cal_Nm: np.ndarray | None = None
    reference_frame: str = "camera"
    corners_left_out: dict | None = None
    reprojection: HeldOutReprojection | None = None
    sigma: SigmaCheck | None = None


_PNG = {"compress_level": 1}  # fast to write; the figures are small anyway


def _plain_log_axis(axis) -> None:
    """Log-axis labels as plain numbers and no minor ticks: mathtext labels and minor tick
    objects were a third of the report's time."""
    from matplotlib.ticker import FuncFormatter, NullLocator

    axis.set_major_formatter(FuncFormatter(lambda v, _: f"{v:g}"))
    axis.set_minor_locator(NullLocator())


def _display(name: str, value: float) -> float:
    """m -> mm, rad -> deg, for tables and plots."""
    return float(np.rad2deg(value)) if IS_ANGLE[PARAMETER_NAMES.index(name)] else 1e3 * value


def table_ii(inp: ReportInputs) -> str:
    """The paper's Table II, injected vs identified per parameter, as a markdown table."""
    ident = inp.identification
    eff = None if inp.injected is None else effective_truth(inp.injected, ident.identified)
    order = ("theta", "alpha", "a", "d")
    unit = {"theta": "deg", "alpha": "deg", "a": "mm", "d": "mm"}
    head = "| row | " + " | ".join(f"Δ{c} [{unit[c]}]" for c in order) + " |"
    lines = [head, "|---|" + "---|" * len(order)]
    for r in ROWS:
        cells = []
        for c in order:
            name = f"{r}.{c}"
            k = PARAMETER_NAMES.index(name)
            if not ident.identified[k]:
                cell = "N.A."
            else:
                cell = f"{_display(name, ident.error[k]):+.4f} ± {_display(name, ident.std[k]):.4f}"
            if eff is not None:
                cell = f"{_display(name, eff[k]):+.4f} → {cell}"
            cells.append(cell)
        lines.append(f"| {r} | " + " | ".join(cells) + " |")
    return "\n".join(lines)


def _intrinsics_section(est: dict, known: dict | None) -> list[str]:
    """The intrinsics estimated from the views, beside the dataset's, and what an error in
    them does to the measured poses."""
    Ke = np.asarray(est["K"], float)
    lines = ["## Intrinsics estimated from the views", "",
             "The poses were measured with a camera calibrated from the views themselves "
             "(`intrinsics=estimate`).", "",
             "| | fx [px] | fy [px] | cx [px] | cy [px] | dist |", "|---|---|---|---|---|---|",
             f"| estimated | {Ke[0, 0]:.2f} | {Ke[1, 1]:.2f} | {Ke[0, 2]:.2f} | {Ke[1, 2]:.2f} | "
             f"{lens_label(est)} |"]
    if known is not None:
        Kk = np.asarray(known["K"], float)
        lines.append(f"| dataset.yaml | {Kk[0, 0]:.2f} | {Kk[1, 1]:.2f} | {Kk[0, 2]:.2f} | "
                     f"{Kk[1, 2]:.2f} | {lens_label(known)} |")
        df = (Ke[0, 0] - Kk[0, 0]) / Kk[0, 0]
        lines += ["", f"The focal lengths differ by {100 * df:+.3f}%."]
    lines += ["", "A focal length off by a fraction δ scales every measured distance along the "
              "optical axis by about the same fraction (at 2 m, 0.1% is 2 mm in depth), and a "
              "principal point off by Δ px turns the measured poses by about Δ/f rad: absolute "
              "poses carry both, relative motions mostly the scale; the identification absorbs "
              "part of it into the base row and the link lengths.", ""]
    return lines


def _pairing_label(ident: Identification) -> str:
    return "star pairs (every pose against the first)" if ident.pairs == "star" \
        else "consecutive pairs"


def _is_table_ii(inp: ReportInputs) -> bool:
    """Whether the injected errors are the paper's Table II (7.theta about 62 deg)."""
    if inp.injected is None:
        return False
    return abs(np.rad2deg(inp.injected[PARAMETER_NAMES.index("7.theta")]) - 61.9) < 1.0


def further_parameters(inp: ReportInputs) -> str:
    """The blocks beyond the DH table (a joint model, ...), as a markdown table; '' if none."""
    ident = inp.identification
    p = ident.nominal_parameters
    if p is None or len(p.blocks) == 1:
        return ""
    n_dh = len(p.blocks[0])
    fixed = dict(ident.joint_terms_fixed)
    lines = ["| parameter | unit | " + ("injected | " if inp.injected_extra is not None else "")
             + "identified ± σ |", "|---|---|" + ("---|" if inp.injected_extra is not None
                                                  else "") + "---|"]
    for k in range(n_dh, p.size):
        scale, unit = DISPLAY_UNITS[p.units[k]]
        cell = "N.A." if not ident.identified[k] else \
            f"{scale * ident.error[k]:+.4g} ± {scale * ident.std[k]:.3g}"
        if p.names[k] in fixed:  # not N.A.: the data could see it, the test found no support
            cell = f"0 (fixed by the test, \\|x\\|/σ = {fixed[p.names[k]]:.2f})"
        inj = "" if inp.injected_extra is None else \
            f"{scale * inp.injected_extra.get(p.names[k], 0.0):+.4g} | "
        lines.append(f"| {p.names[k]} | {unit} | {inj}{cell} |")
    return "\n".join(lines)


def _figures_row(label: str, f: ErrorFigures | None) -> str:
    if f is None:
        return f"| {label} | – | – | – | – |"
    return (f"| {label} | {f.relative_position_mm:.4f} | {f.relative_orientation_deg:.5f} | "
            f"{f.absolute_position_mm:.4f} | {f.absolute_orientation_deg:.5f} |")


def figure_relative_positions(path: Path, nominal: DHTable, calibrated,
                              q_rad: np.ndarray, T_meas: np.ndarray,
                              tau_Nm: np.ndarray | None = None,
                              reference_frame: str = "camera") -> None:
    """The paper's Figs. 7 and 8: measured and model relative positions, before and after.

    The board's motion between consecutive identification poses as measured (dots, seen along
    the camera's z-axis: x right, y down as in the image) with the model's error as arrows, each
    panel at the magnification that makes its largest error 15% of the motion span (stated in
    the legend), and the error per pair on a log scale. Every pair is drawn. ``calibrated``
    is a DH table or the whole calibrated parameter set (a joint model needs ``tau_Nm``).
    """
    from matplotlib.figure import Figure

    ij = Pairing("consecutive").pairs(len(q_rad))
    meas = (T_meas[ij[:, 1], :3, 3] - T_meas[ij[:, 0], :3, 3]) * 1e3
    fig = Figure(figsize=(14, 4.6))
    axes = fig.subplots(1, 3, gridspec_kw={"width_ratios": [1, 1, 1.3]})
    models = []
    for model in (nominal, calibrated):
        T = board_pose(model, q_rad, tau_Nm)
        models.append((T[ij[:, 1], :3, 3] - T[ij[:, 0], :3, 3]) * 1e3)
    errs = [np.linalg.norm(meas - m, axis=1) for m in models]
    span = float(np.ptp(meas[:, :2], axis=0).max()) or 1.0
    for ax, model, err, title, colour in (
            (axes[0], models[0], errs[0], "before calibration (nominal model)", "tab:red"),
            (axes[1], models[1], errs[1], "after calibration", "tab:blue")):
        # a power of ten that makes the largest arrow about 15% of the span
        gain = 10.0 ** np.floor(np.log10(0.15 * span / max(err.max(), 1e-12)))
        ax.scatter(meas[:, 0], meas[:, 1], c="k", s=10, label="measured", zorder=3)
        d = (model[:, :2] - meas[:, :2]) * gain
        ax.quiver(meas[:, 0], meas[:, 1], d[:, 0], d[:, 1], color=colour, angles="xy",
                  scale_units="xy", scale=1.0, width=0.005,
                  label=f"model − measured, magnified ×{gain:g}")
        ax.set_title(f"{title}\nRMS {np.sqrt(np.mean(err**2)):.3f} mm over all {len(ij)} "
                     "consecutive pairs", fontsize=10)
        ax.set_xlabel(f"Δx [mm] ({reference_frame} frame)")
        ax.set_ylabel("Δy [mm]")
        ax.invert_yaxis()
        ax.set_aspect("equal", adjustable="datalim")
        ax.legend(fontsize=8, loc="best")
        ax.grid(alpha=0.3)
    ax = axes[2]
    k = np.arange(len(errs[0]))
    width = min(4.0, 130.0 / len(k))  # points: bars as thick lines, cheap to draw
    ax.vlines(k - 0.2, 1e-4, errs[0], color="tab:red", lw=width, label="before")
    ax.vlines(k + 0.2, 1e-4, errs[1], color="tab:blue", lw=width, label="after")
    ax.set_ylim(min(errs[1].min(), errs[0].min()) / 2, max(errs[0].max(), errs[1].max()) * 2)
    ax.set_yscale("log")
    _plain_log_axis(ax.yaxis)
    ax.set_xlabel("pair (i, i+1) of the identification poses")
    ax.set_ylabel("relative position error vs measurements [mm]")
    ax.set_title("error per consecutive pair", fontsize=10)
    ax.legend(fontsize=8)
    fig.subplots_adjust(left=0.06, right=0.98, bottom=0.12, top=0.88, wspace=0.28)
    fig.savefig(path, dpi=90, pil_kwargs=_PNG)


def figure_parameters(path: Path, ident: Identification, injected: np.ndarray | None) -> None:
    """Identified errors with 1-sigma bars, against the injected ones."""
    from matplotlib.figure import Figure

    fig = Figure(figsize=(12, 6.5))
    axes = fig.subplots(2, 1)
    eff = None if injected is None else effective_truth(injected, ident.identified)
    for ax, angles, unit in ((axes[0], True, "deg"), (axes[1], False, "mm")):
        idx = [k for k in range(len(PARAMETER_NAMES)) if IS_ANGLE[k] == angles]
        names = [PARAMETER_NAMES[k] for k in idx]
        x = np.arange(len(idx))
        est = np.array([_display(n, ident.error[k]) for n, k in zip(names, idx)])
        sd = np.array([_display(n, ident.std[k]) if ident.identified[k] else 0.0
                       for n, k in zip(names, idx)])
        ok = ident.identified[idx]
        ax.errorbar(x[ok] + 0.15, est[ok], yerr=sd[ok], fmt="o", color="tab:blue", ms=4,
                    capsize=3, label="identified ± σ")
        if eff is not None:
            tru = np.array([_display(n, eff[k]) for n, k in zip(names, idx)])
            ax.plot(x - 0.15, tru, "x", color="k", ms=6, label="injected")
        for xi in x[~ok]:
            ax.axvspan(xi - 0.45, xi + 0.45, color="0.9")
            ax.text(xi, 0, "N.A.", ha="center", va="center", fontsize=7, rotation=90)
        ax.axhline(0, color="0.6", lw=0.6)
        ax.set_xticks(x)
        ax.set_xticklabels(names, rotation=60, fontsize=8)
        ax.set_ylabel(f"error [{unit}]")
        ax.legend(fontsize=8, loc="best")
    axes[0].set_title("identified vs injected parameter errors (grey: not identifiable)")
    fig.subplots_adjust(left=0.07, right=0.99, bottom=0.12, top=0.95, hspace=0.55)
    fig.savefig(path, dpi=90, pil_kwargs=_PNG)


def figure_joint_parameters(path: Path, ident: Identification,
                            injected: dict[str, float] | None) -> bool:
    """The joint block's identified values with 1-sigma bars against the injected ones: ratio
    errors [ppm] and compliances [µrad/(N·m)], one panel each. False (nothing written) when
    the model has no joint block."""
    from matplotlib.figure import Figure

    p = ident.nominal_parameters
    if p is None or not p.has("joint"):
        return False
    s = p.slice("joint")
    names = p.names[s]
    kinds = [k for k in ("ratio", "compliance") if any(n.endswith(k) for n in names)]
    fig = Figure(figsize=(8, 2.8 * len(kinds)))
    axes = np.atleast_1d(fig.subplots(len(kinds), 1))
    for ax, kind in zip(axes, kinds):
        idx = [s.start + j for j, n in enumerate(names) if n.endswith(kind)]
        scale, unit = DISPLAY_UNITS[p.units[idx[0]]]
        x = np.arange(len(idx))
        ok = ident.identified[idx]
        ax.errorbar(x[ok] + 0.1, scale * ident.error[idx][ok], yerr=scale * ident.std[idx][ok],
                    fmt="o", color="tab:blue", ms=4, capsize=3, label="identified ± σ")
        if injected is not None:
            ax.plot(x - 0.1, [scale * injected.get(p.names[k], 0.0) for k in idx], "x",
                    color="k", ms=6, label="injected")
        for xi in x[~ok]:
            ax.axvspan(xi - 0.45, xi + 0.45, color="0.9")
            ax.text(xi, 0, "N.A.", ha="center", va="center", fontsize=7, rotation=90)
        ax.axhline(0, color="0.6", lw=0.6)
        ax.set_xticks(x)
        ax.set_xticklabels([p.names[k] for k in idx], fontsize=8)
        ax.set_ylabel(f"{kind} [{unit}]")
        ax.legend(fontsize=8, loc="best")
    axes[0].set_title("joint model: identified vs injected (grey: not identifiable)")
    fig.subplots_adjust(left=0.12, right=0.98, bottom=0.1, top=0.9, hspace=0.45)
    fig.savefig(path, dpi=90, pil_kwargs=_PNG)
    return True


def figure_singular_values(path: Path, ident: Identification, sv_floor: float = 1e-10) -> None:
    from matplotlib.figure import Figure

    s = np.asarray(ident.singular_values)
    fig = Figure(figsize=(7, 4))
    ax = fig.subplots()
    k = np.arange(1, s.size + 1)
    tiny = np.finfo(float).tiny
    thr = singular_threshold(s.size, sv_floor) * s[0]
    ax.semilogy(k, np.maximum(s, tiny), "o-", ms=4)
    _plain_log_axis(ax.yaxis)
    ax.axhline(thr, color="tab:red", ls="--",
               label=f"zero below max(n·ε, floor)·σ1 = {thr:.1e} (Eq. 13)")
    ax.set_xlabel("index")
    ax.set_ylabel("singular value of J")
    ax.set_title(f"{ident.mode}: rank {ident.rank} of {s.size}, κ = "
                 f"{ident.condition_number:.1f} (scaled {ident.condition_number_scaled:.1f})")
    ax.set_ylim(max(s[s > 0].min() / 10, 1e-20) if np.any(s > 0) else 1e-20, s[0] * 5)
    ax.legend()
    fig.subplots_adjust(left=0.13, right=0.97, bottom=0.13, top=0.9)
    fig.savefig(path, dpi=90, pil_kwargs=_PNG)


def write_report(folder: Path | str, inp: ReportInputs, sv_floor: float = 1e-10) -> Path:
    """Write report.md, report.html and the figures into ``folder``; return report.md."""
    folder = Path(folder)
    folder.mkdir(parents=True, exist_ok=True)
    ident, val = inp.identification, inp.validation
    fixed = dict(ident.joint_terms_fixed)  # by the joint-model significance test
    calibrated = ident.calibrated_parameters or ident.calibrated  # with its joint model
    figure_relative_positions(folder / "fig_relative_positions.png", ident.nominal,
                              calibrated, inp.q_cal_rad, inp.T_cal_meas, inp.tau_cal_Nm,
                              inp.reference_frame)
    joint_fig = figure_joint_parameters(folder / "fig_joint_parameters.png", ident,
                                        inp.injected_extra)
    figure_parameters(folder / "fig_parameters.png", ident, inp.injected)
    figure_singular_values(folder / "fig_singular_values.png", ident, sv_floor)
    md = [f"# {inp.title}", ""]
    if inp.warnings:
        md += ["## Warnings", ""] + [f"- **warning:** {w}" for w in inp.warnings] + [""]
    if inp.settings:
        md += ["| setting | value |", "|---|---|"]
        md += [f"| {k} | {v} |" for k, v in inp.settings.items()] + [""]
    vb, va = val.validation_before, val.validation_after
    if vb is not None:
        md += [f"**Held-out relative error against the measurements: "
               f"{vb.relative_position_mm:.3f} mm, {vb.relative_orientation_deg:.4f}° → "
               f"{va.relative_position_mm:.3f} mm, {va.relative_orientation_deg:.4f}°** "
               f"(RMS over the {_pairing_label(ident)} of {val.n_validation} poses not used to "
               "identify; nominal → calibrated model).", "",
               "For orientation only: Lu & Hayes report ±3.150 mm, ±0.329° → ±1.055 mm, "
               "±0.200° on the real WAM (40 poses, their nominal model and camera). A "
               "simulation's before-figure depends on the injected errors alone and its "
               "after-figure on the simulated noise, so neither is the paper's."
               + (" Here the injected errors are the paper's *identified* Table II values "
                  "applied to this project's nominal table; their 62° in 7.theta and −83 mm in "
                  "n.a mostly restate the board mount, so the nominal error is far larger than "
                  "the paper's before-figure." if _is_table_ii(inp) else ""), ""]
    md += [
        "## Identification", "",
        f"- mode **{ident.mode}**"
        + ("" if ident.mode == "absolute" else f" ({_pairing_label(ident)})")
        + f", {ident.n_rows} equations from {val.n_calibration} poses",
        f"- rank **{ident.rank}** of {len(ident.names)}; κ(J) = "
        f"{ident.condition_number:.2f} (m, rad columns), "
        f"{ident.condition_number_scaled:.2f} with unit-norm columns, "
        f"{ident.condition_number_mm_deg:.2f} in mm and degrees on errors and parameters alike "
        f"(the paper's κ = {PAPER_CONDITION_NUMBER}, units not stated; its tables use mm and "
        "degrees)",
        f"- residual **{ident.residual}**, weighting **{ident.weighting}**"
        + (f", variance factor {ident.variance_factor:.3f}"
           if np.isfinite(ident.variance_factor) else ""),
        "- not identifiable: "
        + (", ".join(n for n in ident.unidentified if n not in fixed) or "none"),
        *([f"- {ls.sentence()} (docs/method.md §5.2)"]
          if (ls := length_scale(ident, inp.injected)) is not None else []),
        *([f"- fixed at 0, not supported by the data at identify.joint_model_p "
           f"(|x|/σ below the test's quantile): {', '.join(fixed)}"] if fixed else []),
        f"- {ident.stop_reason} after {ident.iterations} iterations; residual RMS "
        f"{ident.rms_before[0]:.3f} mm, {ident.rms_before[1]:.4f}° → {ident.rms_after[0]:.4f} mm,"
        f" {ident.rms_after[1]:.5f}°" + (" (absolute pose errors against the measured poses)"
                                         if ident.residual == "pixels" else ""),
        *([f"- reprojection RMS {ident.reprojection_rms_px[0]:.3f} px → "
           f"{ident.reprojection_rms_px[1]:.4f} px over the {ident.reprojection_corners} corners"
           " the fit used"] if ident.reprojection_rms_px is not None else []),
        (f"- corner noise estimated from the residual: {ident.sigma_hat:.4f} px"
         if ident.residual == "pixels" else
         f"- measurement noise estimated from the residual: {ident.sigma_position_m * 1e3:.4f} mm,"
         f" {np.rad2deg(ident.sigma_orientation_rad):.5f}° per pose"), "",
        "### Parameter errors (the paper's Table II)", "",
        ("Each cell: injected → identified ± σ. " if inp.injected is not None else
         "Each cell: identified ± σ. ") + "N.A.: not identifiable in this mode"
        + ("; for a removed duplicate (n.theta, n.d) its injected error is added to its partner"
           " (7.theta, 7.d)." if inp.injected is not None else "."), "",
        table_ii(inp), "",
        *([further_parameters(inp), ""] if further_parameters(inp) else []),
        *([f"σ with {len(fixed)} joint terms fixed by the significance test is that of the "
           "same fit with them free: the terms the data could not rule out are in it "
           "(docs/nongeometric.md).", ""] if fixed else []),
        *(["![joint model](fig_joint_parameters.png)", ""] if joint_fig else []),
        "![parameters](fig_parameters.png)", "",
        "![singular values](fig_singular_values.png)", "",
        "## Accuracy before and after", "",
        "RMS of the error norm, against the measurements; relative: "
        f"{_pairing_label(ident)}.", "",
        "| model, poses | rel. position [mm] | rel. orientation [deg] | abs. position [mm] | "
        "abs. orientation [deg] |",
        "|---|---|---|---|---|",
        _figures_row("nominal, identification poses", val.calibration_before),
        _figures_row("calibrated, identification poses", val.calibration_after),
        _figures_row("nominal, held-out poses", vb),
        _figures_row("calibrated, held-out poses", va),
    ]
    if inp.truth is not None:
        t = inp.truth
        md += [_figures_row("true model vs measurements, held-out (noise floor)",
                            t.true_model_vs_measurements), "",
               "Against the true robot at the commanded joints (held-out poses; only a "
               "simulation can tell):", "",
               "| model | rel. position [mm] | rel. orientation [deg] | abs. position [mm] | "
               "abs. orientation [deg] |", "|---|---|---|---|---|",
               _figures_row("nominal", t.nominal_vs_truth),
               _figures_row("calibrated", t.calibrated_vs_truth)]
        if ident.mode == "relative":
            md += ["", "Absolute figures after a relative calibration keep the base translation"
                       " error (b.a, b.d, 1.d are not identifiable from relative measurements)."]
    if inp.reprojection is not None:
        md += ["", reprojection_sentence(inp.reprojection)]
    if inp.sigma is not None:
        md += ["", sigma_sentence(inp.sigma)]
    md += ["", "![relative positions](fig_relative_positions.png)", ""]
    if inp.measurement_accuracy is not None:
        a = inp.measurement_accuracy.as_dict()
        md += ["## Measurement accuracy", "",
               f"Measured against true board poses over {a['views']} views: position median "
               f"{a['median_position_mm']:.3f} mm (max {a['max_position_mm']:.3f}), orientation "
               f"median {a['median_orientation_deg']:.4f}° (max {a['max_orientation_deg']:.4f}).",
               ""]
    if inp.board_phase is not None:
        v = inp.board_phase
        md += ["## Board phase", "",
               f"The chessboard was ordered with a **{v['origin_square']}** square diagonally "
               f"outside corner 0 ({v['source']}; views whose nominal prediction was clear "
               f"voted {v['votes']['white']} white, {v['votes']['black']} black).", ""]
    if inp.estimated_camera is not None:
        md += _intrinsics_section(inp.estimated_camera, inp.dataset_camera)
    md += ["## Outlier views", "",
           "Views left out by the view-level outlier test (identify.outlier_p): the "
           "normalised residual is the test statistic in standard deviations, the position and "
           "orientation the estimated displacement of the view's measurement, the chance how "
           "often clean views alone would give one this far out (a few per cent: the worst "
           "view of a clean set; ~0: a view measured wrong).", ""]
    if ident.outlier_views:
        md += ["| pose_id | normalised residual | position [mm] | orientation [deg] | "
               "chance among clean views |", "|---|---|---|---|---|"]
        md += [f"| {o.pose_id} | {o.normalised_residual:.1f} | {o.position_mm:.3f} | "
               f"{o.orientation_deg:.4f} | {chance_label(o.chance)} |" for o in ident.outlier_views]
    else:
        md += ["None."]
    if ident.outlier_corners:
        md += ["", "## Outlier corners", "",
               "Corners left out by the corner test (pixels; identify.outlier_p per view): each "
               "corner against its view's joint motions fitted to the others, in the view's own "
               "corner noise; the normalised residual in standard deviations (chi^2, 2 dof).", "",
               "| pose_id | left out / corners | view noise [px] | largest normalised residual "
               "| corner ids |", "|---|---|---|---|---|"]
        md += [f"| {o.pose_id} | {len(o.corner_ids)} / {o.corners_in_view} | "
               f"{o.view_sigma_px:.4f} | {o.normalised_residuals[0]:.1f} | "
               f"{', '.join(str(i) for i in o.corner_ids)} |" for o in ident.outlier_corners]
    md += ["", "## Rejected views", ""]
    if inp.rejections:
        md += ["| pose_id | reason |", "|---|---|"]
        md += [f"| {pid} | {reason} |" for pid, reason in inp.rejections]
    else:
        md += ["None."]
    if inp.corners_left_out is not None:
        md += ["", *_corners_left_out_section(inp.corners_left_out)]
    if inp.timings_s:
        md += ["", "## Timings", "", "| stage | s |", "|---|---|"]
        md += [f"| {k} | {v:.2f} |" for k, v in inp.timings_s.items()]
    text = "\n".join(md) + "\n"
    atomic_write_text(folder / "report.md", text)
    atomic_write_text(folder / "report.html", markdown_to_html(text, inp.title))
    return folder / "report.md"


def _corners_left_out_section(c: dict) -> list[str]:
    """Corners the measured views' detectors found but their poses did not use, by reason
    (`rmc.dataset.LEFT_OUT_REASONS`), and the views most affected."""
    out = c["corners_left_out"]
    total = sum(out.values())
    md = ["## Corners left out", "",
          f"Of the {c['corners_detected']} corners found in the measured views, "
          f"{c['corners_used']} entered their poses and {total} "
          f"{'was' if total == 1 else 'were'} left out "
          "(foreign_pixels: the arm, glare or the plate's edge touched both of a ChArUco "
          "corner's fits; off_plane: its fit lay off the view's plane; off_pose: off the "
          "robust PnP refit).", "",
          "| reason | corners |", "|---|---|", *[f"| {r} | {v} |" for r, v in out.items()]]
    if c["corners_left_out_views"]:
        md += ["", "Views with the largest share left out:", "",
               "| pose_id | detected | used | left out |", "|---|---|---|---|"]
        md += [f"| {v['pose_id']} | {v['detected']} | {v['used']} | "
               + ", ".join(f"{r} {n}" for r, n in v["left_out"].items()) + " |"
               for v in c["corners_left_out_views"]]
    return md


def replace_report_section(folder: Path | str, heading: str, lines: list[str]) -> Path:
    """Put a section (``heading`` and its ``lines``, the heading first) into an existing
    report.md before its first ``## `` section, replacing one of the same heading, and
    rewrite report.html; for results known only after the report (the gates)."""
    folder = Path(folder)
    old = (folder / "report.md").read_text().splitlines()
    start = next((k for k, line in enumerate(old) if line == heading), None)
    if start is not None:
        end = next((k for k in range(start + 1, len(old)) if old[k].startswith("## ")),
                   len(old))
        old = old[:start] + old[end:]
    at = next((k for k, line in enumerate(old) if line.startswith("## ")), len(old))
    md = old[:at] + lines + [""] + old[at:]
    text = "\n".join(md) + "\n"
    title = old[0][2:] if old and old[0].startswith("# ") else "rmc report"
    atomic_write_text(folder / "report.md", text)
    atomic_write_text(folder / "report.html", markdown_to_html(text, title))
    return folder / "report.md"


_CSS = ("body{font-family:sans-serif;max-width:1100px;margin:auto}"
        "table{border-collapse:collapse}td,th{border:1px solid #bbb;padding:2px 6px;"
        "font-size:13px}img{max-width:100%}.warning{background:#fff3cd;padding:4px 8px}")


def markdown_to_html(md: str, title: str) -> str:
    """The report's markdown as a standalone HTML page (Python-Markdown, with tables)."""
    import markdown

    body = markdown.markdown(md, extensions=["tables"], output_format="html")
    return (f"<!doctype html><html><head><meta charset='utf-8'><title>{html.escape(title)}"
            f"</title><style>{_CSS}</style></head><body>\n{body}\n</body></html>\n")


def sigma_sentence(c: SigmaCheck) -> str:
    """One line on whether sigma is honest against the injected errors."""
    return (f"Identified against injected errors in their own σ: normalised RMS "
            f"{c.normalised_rms:.2f} over {c.n} parameters (1 when σ is honest), "
            f"{100 * c.within_3sigma:.1f} % within 3σ, the largest {c.worst_name} at "
            f"{c.worst_z:+.2f}σ.")


def reprojection_sentence(r: HeldOutReprojection) -> str:
    """One line on where each model puts the held-out views' corners."""
    floor = "" if r.true_model_px is None else \
        f" (the true model: {r.true_model_px:.4f} px, the noise floor)"
    return (f"Held-out reprojection RMS over the {r.corners} corners of the held-out views: "
            f"{r.nominal_px:.3f} px with the nominal model, {r.calibrated_px:.4f} px "
            f"calibrated{floor}.")


__all__ = ["ReportInputs", "reprojection_sentence", "sigma_sentence", "MeasurementAccuracy",
           "TruthComparison", "write_report", "replace_report_section", "table_ii",
           "effective_truth", "COLS"]
