"""The kappa-vs-poses figure (Lu & Hayes Fig. 5) with matplotlib, drawn here or in a child
process that imports matplotlib while the caller plans.

Importing matplotlib's figure machinery takes about a third of a second, as long as a tenth of
the whole ``rmc-plan`` command. `PlotProcess` starts ``python -m rmc.kappa_plot`` first thing:
the child imports matplotlib and draws a throwaway figure (fonts, caches) on the other core,
then waits on its standard input for one JSON request (the PNG's path, the curve, the labels),
draws it and exits. This module imports nothing of rmc but the atomic write, so the child
starts in a few hundredths of a second. Without a child (a sweep job's worker, or a failed
child) the figure is drawn in the caller's process: the same function, the same PNG.
"""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path


def plot_kappa_vs_poses(path: Path | str, curve: dict, *, index: str, mode: str, pairs: str,
                        n_candidates: int, random_draws: int) -> None:
    """kappa against the number of poses, random prefixes vs plans (Lu & Hayes Fig. 5).

    Parameters
    ----------
    path : Path
        The PNG written.
    curve : dict
        ``n_poses``, ``random_median``, ``random_p25``, ``random_p75`` (per N),
        ``planned_n_poses`` and ``planned`` (the planned sizes and their kappa).
    index, mode, pairs : str
        For the labels.
    n_candidates, random_draws : int
        For the labels.
    """
    from io import BytesIO

    from matplotlib.figure import Figure  # not pyplot: no backend or GUI machinery to load
    from matplotlib.ticker import MaxNLocator

    from .dataset import atomic_write_bytes

    c = curve
    fig = Figure(figsize=(6.4, 4.2), dpi=120)
    ax = fig.subplots()
    ax.fill_between(c["n_poses"], c["random_p25"], c["random_p75"], color="tab:gray", alpha=0.3,
                    lw=0, label="random, 25-75 %")
    ax.plot(c["n_poses"], c["random_median"], color="tab:gray", lw=1.5,
            label=f"random: first N of a sequence (median of {random_draws})")
    ax.plot(c["planned_n_poses"], c["planned"], "o-", color="tab:blue", lw=1.5,
            label=f"planned for N ({index})")
    ax.set_yscale("log")
    ax.xaxis.set_major_locator(MaxNLocator(integer=True))
    ax.set_xlabel("number of poses N")
    ax.set_ylabel("κ(J), identifiable columns, pool-scaled")
    ax.set_title(f"{mode} mode" + (f", {pairs} pairs" if mode == "relative" else "")
                 + f", {n_candidates} visible candidates")
    ax.grid(True, which="both", alpha=0.3)
    ax.legend()
    # fixed margins that hold the labels (tight_layout would draw the figure once more)
    fig.subplots_adjust(left=0.12, right=0.98, bottom=0.12, top=0.93)
    png = BytesIO()
    fig.savefig(png, format="png")
    atomic_write_bytes(path, png.getvalue())


def _warm_up() -> None:
    """Import matplotlib's figure machinery and draw a small figure with text (fonts, caches)."""
    from io import BytesIO

    from matplotlib.figure import Figure
    from matplotlib.ticker import MaxNLocator  # noqa: F401  (imported for the real figure)

    fig = Figure(figsize=(1, 1), dpi=20)
    ax = fig.subplots()
    ax.set_yscale("log")
    ax.plot([1, 2], [1, 10], "o-", label="κ")
    ax.legend()
    fig.savefig(BytesIO(), format="png")


class PlotProcess:
    """`plot_kappa_vs_poses` in a child process that is started (and imports matplotlib) at
    construction; a context manager, so that an early error ends the child.

    Parameters
    ----------
    enabled : bool
        False: no child, `plot` draws in this process (a sweep job's worker).
    """

    def __init__(self, enabled: bool = True):
        self._child: subprocess.Popen | None = None
        self._request: tuple | None = None
        if enabled:
            try:   # -P: not the working directory first on the path (it may hold anything)
                self._child = subprocess.Popen([sys.executable, "-P", "-m", __name__],
                                               stdin=subprocess.PIPE,
                                               stdout=subprocess.DEVNULL,
                                               stderr=subprocess.DEVNULL)
            except OSError:
                self._child = None

    def __enter__(self) -> PlotProcess:
        return self

    def __exit__(self, *exc) -> None:
        self.close()

    def submit(self, path: Path | str, curve: dict, **labels) -> None:
        """Hand the figure to the child (returns at once); `wait` until it is written."""
        self._request = (Path(path).resolve(), curve, labels)
        if self._child is None:
            return
        try:
            self._child.stdin.write(json.dumps({"path": str(self._request[0]), "curve": curve,
                                                "labels": labels}).encode())
            self._child.stdin.close()
        except OSError:   # the child is gone: draw here in `wait`
            self.close()

    def wait(self) -> None:
        """The figure is written: by the child, or here when there is none or it failed."""
        path, curve, labels = self._request
        if self._child is not None and self._child.wait() == 0:
            self._child = None
            return
        self.close()
        plot_kappa_vs_poses(path, curve, **labels)

    def close(self) -> None:
        """End the child if it still runs (no request, or an error in the caller)."""
        child, self._child = self._child, None
        if child is None:
            return
        if not child.stdin.closed:
            child.stdin.close()      # end of input: the child exits without drawing
        try:
            child.wait(timeout=10)
        except subprocess.TimeoutExpired:
            child.kill()
            child.wait()


def _child_main() -> int:
    _warm_up()
    data = sys.stdin.buffer.read()
    if not data:                     # the caller closed without a request
        return 0
    request = json.loads(data)
    plot_kappa_vs_poses(request["path"], request["curve"], **request["labels"])
    return 0


__all__ = ["PlotProcess", "plot_kappa_vs_poses"]


if __name__ == "__main__":
    sys.exit(_child_main())
