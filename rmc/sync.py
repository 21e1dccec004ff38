"""The camera's clock against the joints': the time offset between a bag's images and its joint
states, from when the images change.

An image stamp and a joint-state stamp come from different clocks when the camera stamps its
frames itself (a hardware clock) or another computer records it. An import takes, for each
still period of the joint states, the image nearest its middle; with the image stamps off by
``delta``, that image was taken at ``middle + delta`` of the joints' clock. As long as this lies
inside the still period it shows the robot standing where the joint angles say, so an offset of
less than about half the shortest still period does no harm. A larger one gives an image taken
while the arm moved, or at the neighbouring stop: a pose measured for the wrong joint angles,
which no test downstream can tell from a bad calibration.

The images themselves tell when the arm moved. With ``g_i`` frame ``i`` in grey, reduced
4x by area, and ``d = g_i - g_(i-1)``, the change of frame ``i`` is
``c_i = mean |d - median(d)|`` (the median takes out a change of exposure that brightens the
whole view), at the middle of the two stamps; it is at the noise level while everything stands
still and large while the arm (or, eye-in-hand, the camera) moves. A pair *moves*,
``x_i = 1``, when ``c_i`` exceeds ``max(3 c_10, 0.5)`` grey levels (``c_10`` the 10th
percentile: the noise of still frames); with ``y_i(delta)`` = 1 where the joint states move at
``t_i + delta`` (outside every still period), 0 where they stand, the estimate is the ``delta``
of the largest correlation ``rho(delta)`` of ``x`` and ``y`` over a grid of a quarter of the
image interval within ``+-max_offset_s`` (the middle of a plateau of equal correlation).
It is trusted when it rests on at least `MIN_PAIRS` frame pairs, lies inside the searched
range (not at its edge, beyond which the correlation may rise further), and its correlation
is at least `MIN_CORRELATION` and beats ``rho(0)`` by `MIN_GAIN` (or it is 0 anyway).
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, field

import numpy as np

#: the correlation between image change and joint motion that an estimate must reach
MIN_CORRELATION = 0.5
#: by how much the estimate's correlation must beat that of no offset to be taken
MIN_GAIN = 0.1
#: the frame pairs an estimate needs (the correlation of fewer scatters too much)
MIN_PAIRS = 20
#: frames are reduced by this factor (area) before they are compared
REDUCE = 4


def reduced_grey(img: np.ndarray) -> np.ndarray:
    """A frame as grey float32, reduced `REDUCE` x by area (for `frame_change`)."""
    import cv2

    g = img if img.ndim == 2 else cv2.cvtColor(img, cv2.COLOR_BGR2GRAY)
    h, w = g.shape[:2]
    size = (max(w // REDUCE, 1), max(h // REDUCE, 1))
    return cv2.resize(g, size, interpolation=cv2.INTER_AREA).astype(np.float32)


def reduced_grey_compressed(data: bytes) -> np.ndarray | None:
    """A compressed frame (JPEG, PNG) as `reduced_grey` would give it, decoded at the reduced
    size by the codec itself (fast); None when it does not decode."""
    import cv2

    flag = {2: cv2.IMREAD_REDUCED_GRAYSCALE_2, 4: cv2.IMREAD_REDUCED_GRAYSCALE_4,
            8: cv2.IMREAD_REDUCED_GRAYSCALE_8}[REDUCE]
    g = cv2.imdecode(np.frombuffer(bytes(data), np.uint8), flag)
    return None if g is None else g.astype(np.float32)


def frame_change(previous: np.ndarray | None, current: np.ndarray) -> float:
    """``mean |d - median(d)|``, ``d = current - previous``, of two `reduced_grey` frames,
    grey levels; NaN without a previous frame or for frames of different sizes."""
    if previous is None or previous.shape != current.shape:
        return float("nan")
    d = current - previous
    return float(np.mean(np.abs(d - np.median(d))))


@dataclass(frozen=True)
class OffsetEstimate:
    """The camera clock's offset (module docstring): ``t_joints = t_image + offset_s``.

    Attributes
    ----------
    offset_s : float
        The estimate, s (0 when it cannot be made).
    correlation : float
        ``rho`` at the estimate.
    correlation_at_zero : float
        ``rho(0)``.
    trusted : bool
        Whether the estimate is trusted (module docstring).
    grid_s, correlations : array, shape (k,)
        The offsets searched, s, and ``rho`` at each (empty when there is no estimate).
    """

    offset_s: float
    correlation: float
    correlation_at_zero: float
    trusted: bool
    grid_s: np.ndarray = field(default_factory=lambda: np.zeros(0), repr=False)
    correlations: np.ndarray = field(default_factory=lambda: np.zeros(0), repr=False)

    def correlation_at(self, offset_s: float) -> float:
        """``rho`` at the searched offset nearest ``offset_s`` (NaN without an estimate or
        beyond the range searched)."""
        if self.grid_s.size == 0 or not self.grid_s[0] <= offset_s <= self.grid_s[-1]:
            return float("nan")
        return float(self.correlations[int(np.argmin(np.abs(self.grid_s - offset_s)))])


def estimate_offset(t_image_s: np.ndarray, change: np.ndarray,
                    still: Sequence[tuple[float, float]], max_offset_s: float
                    ) -> OffsetEstimate:
    """Estimate the images' clock offset from when they change (module docstring).

    Parameters
    ----------
    t_image_s : array, shape (n,)
        Image stamps in bag order, s (the image clock).
    change : array, shape (n,)
        `frame_change` of each image against the previous one (NaN for the first).
    still : sequence of (start_s, end_s)
        The joint states' still periods, s (the joint clock).
    max_offset_s : float
        Largest offset searched, s.

    Returns
    -------
    OffsetEstimate
    """
    t = np.asarray(t_image_s, dtype=float)
    c = np.asarray(change, dtype=float)
    ok = np.isfinite(c)
    if ok.sum() < 3 or len(still) == 0:
        return OffsetEstimate(0.0, float("nan"), float("nan"), False)
    t_mid = 0.5 * (t[1:] + t[:-1])[ok[1:]]
    c = c[1:][ok[1:]]
    x = (c > max(3.0 * float(np.quantile(c, 0.1)), 0.5)).astype(float)
    if np.ptp(x) == 0:
        return OffsetEstimate(0.0, float("nan"), float("nan"), False)
    starts, ends = (np.array([p[k] for p in still]) for k in (0, 1))
    step = max(0.25 * float(np.median(np.diff(np.sort(t)))), 1e-3)
    n = int(np.ceil(max_offset_s / step))
    deltas = step * np.arange(-n, n + 1)
    xc = x - x.mean()
    rho = np.empty(deltas.size)
    for a in range(0, deltas.size, 64):  # 64 offsets at a time: memory of 64 x n_pairs
        tt = t_mid[None, :] + deltas[a:a + 64, None]             # (offsets, pairs)
        k = np.searchsorted(starts, tt, side="right") - 1        # the period starting before
        inside = (k >= 0) & (tt <= ends[np.clip(k, 0, None)])
        yc = (~inside).astype(float)                             # 1: the joints move
        yc -= yc.mean(axis=1, keepdims=True)
        denom = np.sqrt((xc ** 2).sum() * (yc ** 2).sum(axis=1))
        rho[a:a + 64] = np.where(denom > 0, (yc @ xc) / np.where(denom > 0, denom, 1.0),
                                 -np.inf)
    best = int(np.argmax(rho))
    rho0 = float(rho[n])
    if not np.isfinite(rho[best]):
        return OffsetEstimate(0.0, float("nan"), rho0, False, deltas, rho)
    # the middle of the plateau of best correlation (a change seen at the edges of a move fits
    # a range of offsets equally well)
    lo = hi = best
    while lo > 0 and rho[lo - 1] >= rho[best] - 1e-9:
        lo -= 1
    while hi < len(rho) - 1 and rho[hi + 1] >= rho[best] - 1e-9:
        hi += 1
    best = (lo + hi) // 2
    offset = float(deltas[best])
    trusted = bool(len(x) >= MIN_PAIRS and lo > 0 and hi < len(rho) - 1 and
                   rho[best] >= MIN_CORRELATION and
                   (rho[best] - rho0 >= MIN_GAIN or abs(offset) <= step))
    return OffsetEstimate(offset, float(rho[best]), rho0, trusted, deltas, rho)


__all__ = ["MIN_CORRELATION", "MIN_GAIN", "MIN_PAIRS", "OffsetEstimate", "estimate_offset",
           "frame_change", "reduced_grey", "reduced_grey_compressed"]
