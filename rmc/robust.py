"""View-level outlier test: data snooping with a free 6-vector per view.

The outlier is a *view* (one measured board pose, or one image's corners), not a row or a
pair. The alternative hypothesis for view i frees a 6-vector ``nabla_i`` that displaces its
measurement: ``e = J dx + D E_i nabla_i + D n`` for pose errors (``E_i`` puts the 6-vector on
view i's noise, so a relative error sees it through every pair that uses view i), and the
image motion of a rigid displacement of view i's board for corner rows (``Z_i`` = the corner
rows' derivative with respect to the board twist). In whitened form (``W C_e W^T = I``,
`rmc.weighting`), with ``Z_i = W D E_i``, the cost reduction of freeing ``nabla_i`` is

    T_i = g_i^T N_i^-1 g_i,     nabla_i = N_i^-1 g_i,
    g_i = Z_i^T r_w,            N_i = Z_i^T Z_i - Z_i^T Jw (Jw^T Jw)^-1 Jw^T Z_i,

with ``r_w`` the residual of the weighted least-squares fit of the linearised model. The kinds
compute, without forming ``Z_i``, ``g_i = E_i^T D^T C_e^-1 r``, ``G_i = E_i^T D^T C_e^-1 J``
and ``Z_i^T Z_i = (D^T C_e^-1 D)_ii`` (`rmc.weighting.Whitening.view_information`).

Under the null hypothesis ``T_i ~ s^2 chi^2_6``. The variance factor is estimated robustly:
``s^2 = median(T) / median(chi^2_6)``, refined by a trimmed mean (`robust_variance_factor`)
and floored at 1e-6, so that neither a wrong noise level nor the outliers themselves move the
threshold. A view is an outlier when ``T_i / s^2`` exceeds the ``1 - outlier_p`` quantile of
``chi^2_6``. The identifier removes the worst such view, refits from the nominal model
without it, and tests again, until none remains (`rmc.identify`).
"""

from __future__ import annotations

from dataclasses import dataclass
from functools import lru_cache

import numpy as np

#: Floor of the robust variance factor: the noise is never taken to be below 1e-3 of its
#: stated level (so that residuals at the level of rounding raise no alarm).
VARIANCE_FLOOR = 1e-6
#: Median of chi^2 with 6 degrees of freedom (scipy.stats.chi2.median(6); a constant, so that
#: importing the identifier does not import scipy.stats, 0.45 s).
CHI2_6_MEDIAN = 5.348120627447118


@dataclass(frozen=True)
class OutlierView:
    """A view left out of the identification.

    Attributes
    ----------
    pose_id : int
    normalised_residual : float
        ``sqrt(T_i / s^2)``: the test statistic as a number of standard deviations (compare
        with ``sqrt`` of the chi^2_6 quantile of ``outlier_p``, 4.74 at 1e-3).
    position_mm, orientation_deg : float
        Size of the estimated displacement ``nabla_i`` of the view's measurement.
    chance : float
        How often views that are all clean would give one statistic this large:
        ``1 - (1 - P(chi^2_6 > T_i / s^2))^n`` over the ``n`` views tested. A view at the
        bound among 40 has 4 % (``outlier_p`` 1e-3 per view); a view displaced by millimetres
        has ~0. It tells a view measured wrong from one that is only the worst of the set.
    """

    pose_id: int
    normalised_residual: float
    position_mm: float
    orientation_deg: float
    chance: float = float("nan")

    def as_dict(self) -> dict:
        return {"pose_id": int(self.pose_id),
                "normalised_residual": float(self.normalised_residual),
                "position_mm": float(self.position_mm),
                "orientation_deg": float(self.orientation_deg),
                "chance": float(self.chance)}


@dataclass(frozen=True)
class ViewTerms:
    """What a residual kind gives the view test, per view.

    Attributes
    ----------
    g : array, shape (n_views, 6)
        ``Z_i^T r_w``.
    G : array, shape (n_views, 6, r)
        ``Z_i^T Jw`` (kept columns).
    ZtZ : array, shape (n_views, 6, 6)
        ``Z_i^T Z_i``.
    information : array, shape (r, r)
        ``Jw^T Jw``.
    """

    g: np.ndarray
    G: np.ndarray
    ZtZ: np.ndarray
    information: np.ndarray


@dataclass(frozen=True)
class ViewTest:
    """Result of `view_statistics`.

    Attributes
    ----------
    statistic : array, shape (n_views,)
        ``T_i / s^2``.
    displacement : array, shape (n_views, 6)
        ``nabla_i``: ``[dp (m), dphi (rad)]``.
    variance_factor : float
        The robust ``s^2``.
    threshold : float
        chi^2_6 quantile of ``1 - outlier_p``.
    """

    statistic: np.ndarray
    displacement: np.ndarray
    variance_factor: float
    threshold: float

    def worst(self) -> int | None:
        """Index of the largest statistic beyond the threshold, or None."""
        k = int(np.argmax(self.statistic))
        return k if self.statistic[k] > self.threshold else None


def view_statistics(terms: ViewTerms, outlier_p: float) -> ViewTest:
    """Data-snooping statistic of every view (module docstring).

    A view whose 6-vector is not estimable from the others (``N_i`` singular, e.g. a pose
    that alone fixes a parameter) gets statistic 0: it cannot be tested.
    """
    from scipy.linalg.lapack import dtrtri  # here: scipy.linalg costs 0.15 s to import

    try:                       # the kept columns have full rank: Cholesky is enough
        L_inv, info = dtrtri(np.linalg.cholesky(terms.information), lower=1)
        if info != 0:
            raise np.linalg.LinAlgError("singular Cholesky factor")
        inv_info = L_inv.T @ L_inv
    except np.linalg.LinAlgError:
        inv_info = np.linalg.pinv(terms.information)
    N = terms.ZtZ - terms.G @ inv_info @ np.swapaxes(terms.G, 1, 2)
    N = 0.5 * (N + np.swapaxes(N, 1, 2))
    w, V = np.linalg.eigh(N)
    scale = np.maximum(w.max(axis=1, keepdims=True), 1e-300)
    ok = w > 1e-9 * scale
    w_inv = np.where(ok, 1.0 / np.where(ok, w, 1.0), 0.0)
    c = np.einsum("nji,nj->ni", V, terms.g)
    T = np.sum(w_inv * c**2, axis=1)
    nabla = np.einsum("nij,nj->ni", V, w_inv * c)
    threshold = _chi2_6_isf(outlier_p)
    return ViewTest(T / (s2 := robust_variance_factor(T, threshold)), nabla, s2, threshold)


@lru_cache(maxsize=16)
def _chi2_6_isf(p: float) -> float:
    from scipy.special import chdtri  # the inverse survival function of chi^2

    return float(chdtri(6, p))


def robust_variance_factor(T: np.ndarray, threshold: float, iterations: int = 10) -> float:
    """``s^2`` of statistics ``T ~ s^2 chi^2_6`` contaminated by outliers.

    Starts from the median, ``median(T) / median(chi^2_6)``, then refines it as the mean of
    the statistics below the threshold over the mean of a chi^2_6 truncated there,
    ``E[X | X < c] = 6 F_8(c) / F_6(c)`` (a trimmed mean: far less scattered than the median
    with 40 views). Floored at `VARIANCE_FLOOR`.
    """
    s2 = max(float(np.median(T)) / CHI2_6_MEDIAN, VARIANCE_FLOOR)
    # E[X | X < c] for X ~ chi^2_6; the CDFs of even degrees are closed forms:
    # F_6(c) = 1 - exp(-c/2) (1 + c/2 + c^2/8), F_8(c) = F_6(c) - exp(-c/2) c^3/48
    h = threshold / 2.0
    f6 = 1.0 - np.exp(-h) * (1.0 + h + h * h / 2.0)
    truncated_mean = 6.0 * (f6 - np.exp(-h) * h**3 / 6.0) / f6
    for _ in range(iterations):
        inside = T <= threshold * s2
        if not inside.any():
            break
        s2_new = max(float(np.mean(T[inside])) / truncated_mean, VARIANCE_FLOOR)
        if abs(s2_new - s2) <= 1e-6 * s2:
            return s2_new
        s2 = s2_new
    return s2


def chance_label(p: float) -> str:
    """`OutlierView.chance` for people: ``1.2%``, ``<0.001%``, ``n/a``."""
    return "n/a" if not np.isfinite(p) else "<0.001%" if p < 1e-5 else f"{100 * p:.2g}%"


def outlier_view(pose_id: int, test: ViewTest, k: int) -> OutlierView:
    from scipy.special import chdtrc  # chi^2 survival function

    d = test.displacement[k]
    p = float(chdtrc(6, test.statistic[k]))
    chance = -np.expm1(test.statistic.size * np.log1p(-p)) if p < 1 else 1.0
    return OutlierView(int(pose_id), float(np.sqrt(test.statistic[k])),
                       float(np.linalg.norm(d[:3]) * 1e3),
                       float(np.rad2deg(np.linalg.norm(d[3:]))), float(chance))


__all__ = ["OutlierView", "ViewTerms", "ViewTest", "view_statistics", "outlier_view",
           "chance_label", "CHI2_6_MEDIAN", "robust_variance_factor"]
