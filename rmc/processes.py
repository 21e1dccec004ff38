"""Worker processes for the stages that use every core (measurement, rendering).

A pool is started from a fork server (or spawned where there is none), never forked: neither
OpenCV's thread pool nor an EGL context survives a fork. The server imports the caller's
module once, so the pool's children start in about 0.1 s instead of importing it each.
"""

from __future__ import annotations

import multiprocessing


def pool_context(preload: str) -> multiprocessing.context.BaseContext:
    """The start context for a `ProcessPoolExecutor` whose workers run module ``preload``.

    Parameters
    ----------
    preload : str
        The module the fork server imports once (the caller's ``__name__``).
    """
    if "forkserver" not in multiprocessing.get_all_start_methods():
        return multiprocessing.get_context("spawn")
    ctx = multiprocessing.get_context("forkserver")
    ctx.set_forkserver_preload([preload])
    return ctx


def in_worker() -> bool:
    """Whether this process is itself a pool's worker (a sweep job): then no nested pool."""
    return multiprocessing.current_process().name != "MainProcess"


__all__ = ["pool_context", "in_worker"]
