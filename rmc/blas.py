"""BLAS on one thread for the core's small, tall dense products.

Identification and planning multiply and factorise matrices of a few dozen columns (the
parameters) and a few hundred to a few ten thousand rows (the poses' errors). A threaded BLAS
spends more on waking and waiting for its threads than it computes at that size: measured on
this project's 2-core machine, 40 poses weighted took 6.06 ms with OpenBLAS's threads and 5.8 ms
on one; at 4000 poses the threads bought 5-10% of wall time at twice the CPU time (a sweep runs
one job per core, where that CPU is another job's), and on a loaded machine the planner's search
ran ten times slower with them. `one_blas_thread` limits BLAS to one thread for a block of code
and restores it after; the controller that finds the loaded BLAS libraries (threadpoolctl) is
made once per process, so entering the block costs microseconds, not the 0.6 ms of a fresh
`threadpoolctl.threadpool_limits`.
"""

from __future__ import annotations

_controller = None


def one_blas_thread():
    """A context manager in which BLAS runs on one thread (threadpoolctl)."""
    global _controller
    if _controller is None:
        from threadpoolctl import ThreadpoolController

        _controller = ThreadpoolController()
    return _controller.limit(limits=1, user_api="blas")


__all__ = ["one_blas_thread"]
