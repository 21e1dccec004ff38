"""Still periods of a joint-state recording: where the robot stood, and for how long.

Joint states give samples ``(t_i, q_i[, qd_i])`` (s, rad, rad/s) in the robot's joint order.
A sample is still when

* ``velocity``: every ``|qd_ik| < velocity_tol_rad_s`` (used when every message carries
  velocities, ``method=auto``); a still period is a run of still samples lasting at least
  ``settle_s`` (``t_last - t_first``);
* ``position``: it lies in a window ``[t_i, t_j]`` with ``t_j`` the first sample at or after
  ``t_i + settle_s`` over which every joint stays within ``position_tol_rad``
  (``max - min``, computed for all windows at once with a sparse table of running maxima and
  minima); a still period is a run of such samples. It also takes the end of the approach
  that lies within the tolerance, so its mean can be off by a fraction of the tolerance:
  prefer velocities when the driver publishes them.

A period's joint angles are the mean over its samples (the mean of n samples of encoder noise
sigma has sigma/sqrt(n)).

Two checks keep a recording from being read wrong. A velocity period over which a joint's
position moves by more than `VELOCITY_CONTRADICTION` times ``position_tol_rad`` is refused:
the velocities are not the joints' (a driver that publishes zeros) or two sources publish the
same joints (their positions alternate). And a run of still samples shorter than
``settle_s`` (but `MIN_SHORT_S` or longer; for the position method, a run of steady windows of
`MIN_SHORT_S` that no period overlaps) is returned as too short, so that the import lists it
instead of dropping a stop without a word.
"""

from __future__ import annotations

from dataclasses import dataclass, replace

import numpy as np

STILL_METHODS = ("auto", "velocity", "position")
#: A velocity period whose positions spread more than this many ``position_tol_rad`` is no
#: still period (the velocities contradict the positions).
VELOCITY_CONTRADICTION = 10.0
#: Runs of still samples at least this long (s), but shorter than ``settle_s``, are listed.
MIN_SHORT_S = 0.1


@dataclass(frozen=True)
class StillOptions:
    """What counts as standing still.

    Attributes
    ----------
    settle_s : float
        Shortest still period, s.
    velocity_tol_rad_s : float
        Every joint's reported velocity below this, rad/s (``method`` velocity).
    position_tol_rad : float
        Every joint within this range over ``settle_s``, rad (``method`` position).
    method : {'auto', 'velocity', 'position'}
        ``auto``: velocity when every joint-state message carries velocities.
    """

    settle_s: float = 0.5
    velocity_tol_rad_s: float = 0.01
    position_tol_rad: float = 0.002
    method: str = "auto"

    def __post_init__(self) -> None:
        if not (self.settle_s > 0 and self.velocity_tol_rad_s > 0 and self.position_tol_rad > 0):
            raise ValueError("still: settle_s, velocity_tol_rad_s and position_tol_rad must be "
                             "positive")
        if self.method not in STILL_METHODS:
            raise ValueError(f"still.method: expected one of {', '.join(STILL_METHODS)}, "
                             f"got {self.method!r}")


@dataclass(frozen=True)
class JointTrack:
    """Joint states in the robot's order, sorted by time.

    Attributes
    ----------
    t_s : array, shape (n,)
        Stamps, s (as in the bag: header stamps, or receive times).
    q_rad : array, shape (n, 7)
    qd_rad_s : array, shape (n, 7) or None
        Reported velocities, when every message has them.
    """

    t_s: np.ndarray
    q_rad: np.ndarray
    qd_rad_s: np.ndarray | None = None


@dataclass(frozen=True)
class StillPeriod:
    """A stretch of time in which the robot stood still.

    Attributes
    ----------
    start_s, end_s : float
        First and last still sample, s.
    q_rad : array, shape (7,)
        Mean joint angles over the period.
    n_samples : int
    """

    start_s: float
    end_s: float
    q_rad: np.ndarray
    n_samples: int

    @property
    def middle_s(self) -> float:
        return 0.5 * (self.start_s + self.end_s)


# ----------------------------------------------------------------------------- still periods
def _runs(mask: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """First and last index of every run of True in a boolean array."""
    edges = np.diff(np.concatenate([[0], mask.astype(np.int8), [0]]))
    return np.flatnonzero(edges == 1), np.flatnonzero(edges == -1) - 1


def _window_range(q: np.ndarray, start: np.ndarray, stop: np.ndarray) -> np.ndarray:
    """``max - min`` of ``q[start_i : stop_i + 1]`` per window and column, shape (m, k).

    A sparse table: level ``l`` holds the extremes of the ``2^l`` samples from each index, and
    a window is covered by two overlapping blocks of the largest level that fits.
    """
    length = stop - start + 1
    top = int(np.floor(np.log2(max(int(length.max()), 1))))
    hi, lo = [q], [q]
    for lvl in range(1, top + 1):
        h = 1 << (lvl - 1)
        hi.append(np.maximum(hi[-1][:-h], hi[-1][h:]))
        lo.append(np.minimum(lo[-1][:-h], lo[-1][h:]))
    lvl = np.floor(np.log2(length)).astype(int)
    out = np.empty((start.size, q.shape[1]))
    for level in np.unique(lvl):
        sel = lvl == level
        a, b = start[sel], stop[sel] - (1 << level) + 1
        out[sel] = (np.maximum(hi[level][a], hi[level][b])
                    - np.minimum(lo[level][a], lo[level][b]))
    return out


def still_mask(track: JointTrack, options: StillOptions) -> tuple[np.ndarray, str]:
    """Which samples are still, and the criterion used (``velocity`` or ``position``).

    Returns
    -------
    still : array of bool, shape (n,)
    method : str
    """
    method = options.method
    if method == "auto":
        method = "velocity" if track.qd_rad_s is not None else "position"
    if method == "velocity":
        if track.qd_rad_s is None:
            raise ValueError("still.method=velocity: the joint states carry no velocities")
        return np.all(np.abs(track.qd_rad_s) < options.velocity_tol_rad_s, axis=1), method
    t = track.t_s
    start = np.arange(t.size)
    stop = np.searchsorted(t, t + options.settle_s, side="left")
    ok = stop < t.size                      # windows that end inside the recording
    start, stop = start[ok], stop[ok]
    if start.size == 0:
        return np.zeros(t.size, dtype=bool), method
    steady = np.all(_window_range(track.q_rad, start, stop) <= options.position_tol_rad, axis=1)
    cover = np.zeros(t.size + 1, dtype=np.int64)  # samples inside any steady window
    np.add.at(cover, start[steady], 1)
    np.add.at(cover, stop[steady] + 1, -1)
    return np.cumsum(cover[:-1]) > 0, method


@dataclass(frozen=True)
class StillSearch:
    """What `find_still_periods` found.

    Attributes
    ----------
    periods : list of StillPeriod
        In time order, each at least ``settle_s`` long.
    short : list of StillPeriod
        Runs of still samples of `MIN_SHORT_S` or longer but shorter than ``settle_s``.
    method : str
        ``velocity`` or ``position``.
    """

    periods: list[StillPeriod]
    short: list[StillPeriod]
    method: str


def find_still_periods(track: JointTrack, options: StillOptions) -> StillSearch:
    """The still periods of a joint track and the runs too short to be one (the module
    docstring's criteria and checks).

    Raises
    ------
    ValueError
        ``method=velocity`` without velocities, or a velocity period whose positions move.
    """
    mask, method = still_mask(track, options)
    first, last = _runs(mask)
    t = track.t_s
    length = t[last] - t[first]
    keep = length >= options.settle_s - 1e-9

    def period(a: int, b: int) -> StillPeriod:
        return StillPeriod(float(t[a]), float(t[b]), track.q_rad[a:b + 1].mean(axis=0),
                           int(b - a + 1))

    periods = [period(a, b) for a, b in zip(first[keep], last[keep])]
    if method == "velocity" and periods:
        spread = _window_range(track.q_rad, first[keep], last[keep])   # (periods, 7)
        bad = spread > VELOCITY_CONTRADICTION * options.position_tol_rad
        if bad.any():
            i, j = (int(k) for k in np.argwhere(bad)[0])
            p = periods[i]
            raise ValueError(
                f"joint {j + 1} moves by {spread[i, j]:.4g} rad from {p.start_s:.3f} to "
                f"{p.end_s:.3f} s while every velocity is below "
                f"{options.velocity_tol_rad_s:g} rad/s ({int(bad.any(axis=1).sum())} of "
                f"{len(periods)} such periods): the velocities are not the joints' (all "
                "zero?), or two sources publish these joints; still.method=position uses the "
                "positions alone")
    if method == "velocity":
        short = [period(a, b) for a, b, n in zip(first, last, length)
                 if MIN_SHORT_S <= n < options.settle_s - 1e-9]
    else:  # windows of MIN_SHORT_S: runs of them that no period overlaps
        brief, _ = still_mask(track, replace(options, settle_s=MIN_SHORT_S, method="position"))
        taken = np.zeros(t.size, dtype=bool)
        for a, b in zip(first[keep], last[keep]):
            taken[a:b + 1] = True
        f2, l2 = _runs(brief)
        short = [period(a, b) for a, b in zip(f2, l2)
                 if not taken[a:b + 1].any() and MIN_SHORT_S <= t[b] - t[a] < options.settle_s]
    return StillSearch(periods, short, method)


def still_periods(track: JointTrack, options: StillOptions) -> tuple[list[StillPeriod], str]:
    """``(periods, method)`` of `find_still_periods`."""
    found = find_still_periods(track, options)
    return found.periods, found.method


__all__ = ["MIN_SHORT_S", "STILL_METHODS", "VELOCITY_CONTRADICTION", "StillOptions", "JointTrack",
           "StillPeriod", "StillSearch", "find_still_periods", "still_mask", "still_periods"]
