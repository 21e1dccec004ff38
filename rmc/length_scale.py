"""The arm's length scale against its nominal model: the one thing the board's size decides.

A camera measures lengths in units of its target. PnP on a pattern printed ``s`` times the
size the dataset states (``board.square_m``; a printer that scaled the page) finds every board
pose with its orientation right and its position ``1/s`` of the true one, since
``R (s X) + t = s (R X + t / s)`` projects as ``R X + t / s`` does. A DH chain with every
length (the ``d`` and ``a`` of every row) multiplied by ``lam`` has the same rotations and
every position multiplied by ``lam``, so the model with the true lengths over ``s`` explains
such measurements as the true model explains correct ones: the same rotation residuals,
position residuals (and their σ) ``1/s`` as large. No figure of the fit can show it
(docs/method.md §5.2); the identified lengths are simply ``1/s`` of the true ones (a 0.5 %
print error: 2.7 mm on the WAM's 0.55 m upper arm).

What can show it is the nominal model, where the arm's own length errors are smaller than
the print error. `arm_length_scale` gives the common factor ``lam`` of the calibrated arm
lengths over the nominal ones, by least squares over the rows between the first and the last
joint (``2.d, 2.a .. 7.d, 7.a`` whose nominal length is at least `MIN_LENGTH_M`; rows b, 1
and n hold the rough placement of the camera, the base and the mount, whose nominal lengths
are known no better than a tape measure):

    lam - 1 = sum_i L_i x_i / sum_i L_i^2,    var = w^T C w,  w_i = L_i / sum_i L_i^2

with ``L_i`` the nominal lengths, ``x_i`` their identified errors and ``C`` their covariance.
The robot's own length errors enter it too (the paper's Table II errors give -3.6 %), so it
is reported, and only beyond 5 % warned of (`rmc.pipeline.verdicts`): a figure near
``1/s - 1`` for a plausible print scale says to measure the printed squares.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .parameters import Parameters

#: Nominal lengths below this (m) carry no scale worth fitting (zero offsets, mm-sized ones).
MIN_LENGTH_M = 0.01
#: The rows between the first and the last joint: their lengths are the manufacturer's.
ARM_ROWS = ("2", "3", "4", "5", "6", "7")


@dataclass(frozen=True)
class LengthScale:
    """The common factor of the calibrated arm lengths over the nominal ones.

    Attributes
    ----------
    ppm : float
        ``(lam - 1) * 1e6``: +1000 ppm when the calibrated lengths are 0.1 % longer.
    std_ppm : float
        Its standard deviation from the identification's covariance, ppm.
    names : tuple of str
        The length parameters it is fitted over (identified, nominal >= `MIN_LENGTH_M`).
    true_ppm : float or None
        A simulation's: the same factor of the true robot (its errors as the identification
        sees them, `rmc.metrics.effective_truth`); None on real data.
    """

    ppm: float
    std_ppm: float
    names: tuple[str, ...]
    true_ppm: float | None = None

    def as_dict(self) -> dict:
        return {"ppm": float(self.ppm), "std_ppm": float(self.std_ppm),
                "parameters": list(self.names),
                **({} if self.true_ppm is None else {"true_ppm": float(self.true_ppm)})}

    @classmethod
    def from_dict(cls, d: dict) -> LengthScale:
        """Of `as_dict`'s mapping (metrics.json, calibration.yaml)."""
        t = d.get("true_ppm")
        return cls(float(d["ppm"]), float(d["std_ppm"]), tuple(d["parameters"]),
                   None if t is None else float(t))

    def sentence(self) -> str:
        """One line for the printout and the report."""
        true = "" if self.true_ppm is None else f" (true robot {self.true_ppm / 1e4:+.3f} %)"
        return (f"arm lengths against nominal: {self.ppm / 1e4:+.3f} % ± {self.std_ppm / 1e4:.3f} %"
                f"{true} over {', '.join(self.names)}; the camera measures lengths in the "
                "board's squares: a board printed x % larger than board.square_m makes this "
                "x % lower")


def arm_length_scale(nominal: Parameters, error: np.ndarray, covariance: np.ndarray,
                     identified: np.ndarray, true_error: np.ndarray | None = None
                     ) -> LengthScale | None:
    """The arm's length scale (module docstring); None without an identified arm length.

    Parameters
    ----------
    nominal : Parameters
        The nominal parameters (DH block first, names ``FRAME.NAME``).
    error : array, shape (n_params,)
        Identified errors (m for lengths).
    covariance : array, shape (n_params, n_params)
        Their covariance.
    identified : array of bool, shape (n_params,)
    true_error : array, shape (>= the DH block's size,), optional
        A simulation's true errors as the identification sees them: gives ``true_ppm``.
    """
    names = nominal.names
    values = np.asarray(nominal.values, dtype=float)
    cols = [k for k, name in enumerate(names)
            if name.split(".")[0] in ARM_ROWS and name.split(".")[-1] in ("d", "a")
            and identified[k] and abs(values[k]) >= MIN_LENGTH_M]
    if not cols:
        return None
    L = values[cols]
    w = L / float(L @ L)
    C = np.asarray(covariance, dtype=float)[np.ix_(cols, cols)]
    true = None if true_error is None else float(w @ np.asarray(true_error, float)[cols]) * 1e6
    return LengthScale(float(w @ np.asarray(error, dtype=float)[cols]) * 1e6,
                       float(np.sqrt(max(w @ C @ w, 0.0))) * 1e6,
                       tuple(names[k] for k in cols), true)


__all__ = ["ARM_ROWS", "LengthScale", "MIN_LENGTH_M", "arm_length_scale"]
