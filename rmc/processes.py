"""Worker processes for the stages that use every core (measurement, rendering).

A pool is started from a fork server (or spawned where there is none), never forked: neither
OpenCV's thread pool nor an EGL context survives a fork. The server imports the caller's
module once, so the pool's children start in about 0.1 s instead of importing it each. Every
child also runs the main script again (as ``__mp_main__``; the server's own ``__main__``
preload does not work on Python 3.11: it looks for a key spawn no longer sends), and an rmc
console script's main imports its whole app (Hydra, ...: 0.15 s a child), so the server
imports that app's module too.
"""

from __future__ import annotations

import multiprocessing
import os
import sys


def pool_context(preload: str) -> multiprocessing.context.BaseContext:
    """The start context for a `ProcessPoolExecutor` whose workers run module ``preload``.

    Parameters
    ----------
    preload : str
        The module the fork server imports once (the caller's ``__name__``).
    """
    if "forkserver" not in multiprocessing.get_all_start_methods():
        return multiprocessing.get_context("spawn")
    # The server starts as ``python -c`` and (Python 3.11) keeps the '' that puts the working
    # folder first on sys.path: from the folder that holds a clone named rmc/, ``import rmc``
    # found the clone as a namespace package (and rmc.setup its setup.py). Safe-path mode
    # leaves it out; the children get the parent's sys.path from spawn's preparation data.
    os.environ.setdefault("PYTHONSAFEPATH", "1")
    ctx = multiprocessing.get_context("forkserver")
    ctx.set_forkserver_preload([*_app_module(), preload])
    return ctx


def _app_module() -> list[str]:
    """The module of the running console script's ``main`` when it is an rmc app (the
    script's one import), else nothing."""
    entry = getattr(sys.modules.get("__main__"), "main", None)
    module = getattr(entry, "__module__", None) or ""
    return [module] if module.startswith("rmc.apps.") else []


def start_server(preload: str) -> None:
    """Start now the fork server that pools of `pool_context` ``(preload)`` use: it imports
    ``preload`` while this process goes on (no-op without fork server, inside a worker, or
    when it runs already). Its children are forked only when a pool starts."""
    ctx = pool_context(preload)
    if ctx.get_start_method() == "forkserver" and not in_worker():
        from multiprocessing import forkserver

        forkserver.ensure_running()


def in_worker() -> bool:
    """Whether this process is itself a pool's worker (a sweep job): then no nested pool."""
    return multiprocessing.current_process().name != "MainProcess"


__all__ = ["pool_context", "in_worker", "start_server"]
