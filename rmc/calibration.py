"""calibration.yaml (the README's "Outputs") and the short summary the apps print."""

from __future__ import annotations

from collections.abc import Mapping
from pathlib import Path

from .dataset import write_yaml
from .dh import N_PARAMS
from .identify import PAPER_CONDITION_NUMBER, Identification
from .length_scale import LengthScale, arm_length_scale
from .metrics import ErrorFigures, Validation, effective_truth, error_figures, validate
from .robust import chance_label


def length_scale(ident: Identification, injected=None) -> LengthScale | None:
    """The calibrated arm lengths' common factor over the nominal ones (`rmc.length_scale`);
    with a simulation's ``injected`` DH errors (36,) the true robot's too."""
    true = None if injected is None else effective_truth(injected, ident.identified[:N_PARAMS])
    return arm_length_scale(ident.nominal_parameters, ident.error, ident.covariance,
                            ident.identified, true)


def calibration_record(ident: Identification, validation: Validation | None = None,
                       extra: dict | None = None) -> dict:
    """The calibration.yaml mapping."""
    params = {}
    p = ident.nominal_parameters
    for k, (name, unit) in enumerate(zip(p.names, p.units)):
        ok = bool(ident.identified[k])
        params[name] = {"nominal": float(p.values[k]), "error": float(ident.error[k]),
                        "std": float(ident.std[k]) if ok else None, "identified": ok}
        if k >= len(p.blocks[0]):  # beyond the DH table: say the unit
            params[name]["unit"] = unit
    rec = {
        "mode": ident.mode,
        "pairs": ident.pairs,
        "rank": int(ident.rank),
        "condition_number": float(ident.condition_number),
        "condition_number_scaled": float(ident.condition_number_scaled),
        "condition_number_mm_deg": float(ident.condition_number_mm_deg),
        "condition_number_paper": PAPER_CONDITION_NUMBER,
        "residual": ident.residual,
        "weighting": ident.weighting,
        "variance_factor": float(ident.variance_factor),
        "measurement_scale": float(ident.measurement_scale),
        "joint_sigma_rad": float(ident.joint_sigma_rad),
        "view_sigma_px": float(ident.view_sigma_px),
        "outlier_views": [o.as_dict() for o in ident.outlier_views],
        # pixels: corners the corner test left out, per view (rmc.pixels.screen_corners)
        "outlier_corners": [o.as_dict() for o in ident.outlier_corners],
        "iterations": int(ident.iterations),
        "converged": bool(ident.converged),
        "stop_reason": ident.stop_reason,
        "unidentified": ident.unidentified,
        # what board.square_m decides and no residual shows (rmc.length_scale)
        "arm_length_scale": None if (ls := length_scale(ident)) is None else ls.as_dict(),
        "n_equations": int(ident.n_rows),
        "sigma_hat": float(ident.sigma_hat),
        "sigma_position_m": float(ident.sigma_position_m),
        "sigma_orientation_rad": float(ident.sigma_orientation_rad),
        "residual_rms_before": {"position_mm": ident.rms_before[0],
                                "orientation_deg": ident.rms_before[1]},
        "residual_rms_after": {"position_mm": ident.rms_after[0],
                               "orientation_deg": ident.rms_after[1]},
        # pixels: the corners' reprojection RMS with the nominal and the calibrated model
        "reprojection_rms_px": None if ident.reprojection_rms_px is None else {
            "before": ident.reprojection_rms_px[0], "after": ident.reprojection_rms_px[1],
            "corners": int(ident.reprojection_corners)},
        "singular_values": [float(s) for s in ident.singular_values],
        "parameters": params,
        "calibrated_dh": ident.calibrated.to_list(),
        **({"joint_model": {n: float(v) for n, v in zip(
            ident.calibrated_parameters.blocks[1].names,
            ident.calibrated_parameters.block("joint"))}}
           if ident.calibrated_parameters.has("joint") else {}),
        # joint terms the significance test (identify.joint_model_p) fixed at 0, with |x|/sigma
        **({"joint_terms_fixed": {n: float(z) for n, z in ident.joint_terms_fixed}}
           if ident.joint_terms_fixed else {}),
        "validation": None if validation is None else validation.as_dict(),
    }
    rec.update(extra or {})
    return rec


def write_calibration(path: Path | str, ident: Identification,
                      validation: Validation | None = None, extra: dict | None = None) -> None:
    write_yaml(path, calibration_record(ident, validation, extra))


def _mode_label(ident: Identification) -> str:
    return ident.mode if ident.mode == "absolute" else f"{ident.mode} ({ident.pairs} pairs)"


def _outlier_corners_line(ident: Identification) -> str:
    out = ident.outlier_corners
    if not out:
        return "outlier corners left out: none"
    n = sum(len(o.corner_ids) for o in out)
    of = sum(o.corners_in_view for o in out)
    return (f"outlier corners left out: {n} in {len(out)} views ({of} corners), off their view's "
            "joint motions beyond the view's own noise (identify.outlier_p per view)")


def summary(ident: Identification, validation: Validation | None = None) -> str:
    """A few readable lines: rank, kappa, unidentified parameters, RMS before/after (and a pixel
    fit's reprojection RMS on its views)."""
    lines = [
        f"mode {_mode_label(ident)}, {ident.n_rows} equations: rank "
        f"{ident.rank} of {len(ident.names)}, kappa {ident.condition_number:.4g} "
        f"(scaled {ident.condition_number_scaled:.4g})",
        f"kappa in mm and deg {ident.condition_number_mm_deg:.4g} (the paper: "
        f"{PAPER_CONDITION_NUMBER}); weighting {ident.weighting}",
        f"unidentified: {', '.join(ident.unidentified) or 'none'}",
        "outlier views left out: " + (", ".join(
            f"{o.pose_id} ({o.normalised_residual:.1f} sigma, {o.position_mm:.3f} mm, "
            f"{o.orientation_deg:.4f} deg, chance among clean views {chance_label(o.chance)})"
            for o in ident.outlier_views) or "none"),
        *([_outlier_corners_line(ident)] if ident.residual == "pixels" else []),
        f"stopped: {ident.stop_reason} after {ident.iterations} iterations",
        f"residual RMS ({ident.mode}): {ident.rms_before[0]:.4g} mm, {ident.rms_before[1]:.4g} deg"
        f" -> {ident.rms_after[0]:.4g} mm, {ident.rms_after[1]:.4g} deg",
    ]
    if ident.reprojection_rms_px is not None:
        lines.append(f"reprojection RMS ({ident.reprojection_corners} corners): "
                     f"{ident.reprojection_rms_px[0]:.4g} px -> "
                     f"{ident.reprojection_rms_px[1]:.4g} px")
    if validation is not None and validation.validation_before is not None:
        b, a = validation.validation_before, validation.validation_after
        lines.append(f"held-out relative RMS ({validation.n_validation} poses): "
                     f"{b.relative_position_mm:.4g} mm, {b.relative_orientation_deg:.4g} deg -> "
                     f"{a.relative_position_mm:.4g} mm, {a.relative_orientation_deg:.4g} deg")
    return "\n".join(lines)


def truth_lines(metrics: Mapping) -> list[str]:
    """The printout's lines of what a run's metrics.json adds where it has them: a simulation's
    `sigma_check`, the arm's length scale and a pixel fit's ``held_out_reprojection_rms_px``."""
    lines = []
    sc = metrics.get("sigma_check")
    if sc is not None:
        lines.append(f"identified vs injected errors: normalised RMS {sc['normalised_rms']:.2f} "
                     f"over {sc['parameters']} parameters, {100 * sc['within_3sigma']:.1f}% "
                     "within 3 sigma")
    if metrics.get("arm_length_scale") is not None:
        lines.append(LengthScale.from_dict(metrics["arm_length_scale"]).sentence())
    r = metrics.get("held_out_reprojection_rms_px")
    if r is not None:
        floor = "" if r["true_model"] is None else f" (true model {r['true_model']:.4g} px)"
        lines.append(f"held-out reprojection RMS ({r['corners']} corners): "
                     f"{r['nominal']:.4g} px -> {r['calibrated']:.4g} px{floor}")
    return lines


__all__ = ["ErrorFigures", "Validation", "validate", "error_figures", "calibration_record",
           "write_calibration", "summary", "truth_lines"]
