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
import tempfile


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
    ctx.set_forkserver_preload([*_app_module(), preload])
    if not in_worker():
        _start_forkserver()
    return ctx


def _start_forkserver() -> None:
    """Start the fork server now (no-op when it runs) with nothing of the working folder on
    its sys.path.

    The server starts as ``python -c`` and keeps the '' that puts the working folder first on
    sys.path (its own ``sys_path`` argument is not applied before the preloads): from the
    folder that holds a clone named rmc/, ``import rmc`` found the clone as a namespace package
    (and rmc.setup its setup.py), and every pool died. Safe-path mode (Python >= 3.11) leaves
    the '' out; before 3.11 the server starts from the temporary folder instead. Both only for
    the server's start: this process's environment and folder are as they were after it, and
    the children get the parent's sys.path and folder from spawn's preparation data."""
    from multiprocessing import forkserver

    saved, cwd = os.environ.get("PYTHONSAFEPATH"), os.getcwd()
    os.environ["PYTHONSAFEPATH"] = "1"
    try:
        if sys.version_info < (3, 11):
            os.chdir(tempfile.gettempdir())
        forkserver.ensure_running()
    finally:
        os.chdir(cwd)
        if saved is None:
            del os.environ["PYTHONSAFEPATH"]
        else:
            os.environ["PYTHONSAFEPATH"] = saved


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
    pool_context(preload)     # starts the server where there is one (not inside a worker)


def in_worker() -> bool:
    """Whether this process is itself a pool's worker (a sweep job): then no nested pool."""
    return multiprocessing.current_process().name != "MainProcess"


__all__ = ["pool_context", "in_worker", "start_server"]
